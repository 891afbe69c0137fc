#include "core/pose.h"

#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <sstream>

#include "core/error.h"

namespace dg {

bool IsRotation(const Eigen::Matrix3d& R, double tolerance) {
  if (!R.allFinite()) return false;
  const Eigen::Matrix3d E = R.transpose() * R - Eigen::Matrix3d::Identity();
  return E.cwiseAbs().maxCoeff() <= tolerance && std::abs(R.determinant() - 1.0) <= tolerance;
}

namespace {

Eigen::Matrix3d NearestRotation(const Eigen::Matrix3d& R) {
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(R, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d result = svd.matrixU() * svd.matrixV().transpose();
  if (result.determinant() < 0) {
    Eigen::Matrix3d U = svd.matrixU();
    U.col(2) *= -1.0;
    result = U * svd.matrixV().transpose();
  }
  return result;
}

}  // namespace

Pose PoseFrom3x4(const double* m, const std::string& file, int line, double tolerance) {
  Eigen::Matrix3d R;
  Eigen::Vector3d t;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) R(r, c) = m[r * 4 + c];
    t(r) = m[r * 4 + 3];
  }
  if (!R.allFinite() || !t.allFinite()) {
    throw InputError(file, line, "pose contains NaN or inf");
  }
  if (!IsRotation(R, tolerance)) {
    const double err = (R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
    std::ostringstream os;
    os << "rotation is not orthonormal (max |R^T R - I| = " << err << ", det = " << R.determinant()
       << ", tolerance " << tolerance << ")";
    throw InputError(file, line, os.str());
  }
  Pose T = Pose::Identity();
  T.linear() = NearestRotation(R);
  T.translation() = t;
  return T;
}

Pose PoseFromTranslationQuaternion(const Eigen::Vector3d& t, double qx, double qy, double qz,
                                   double qw, const std::string& file, int line, double tolerance) {
  Eigen::Quaterniond q(qw, qx, qy, qz);
  if (!t.allFinite() || !q.coeffs().allFinite()) {
    throw InputError(file, line, "pose contains NaN or inf");
  }
  if (std::abs(q.norm() - 1.0) > tolerance) {
    std::ostringstream os;
    os << "quaternion is not unit length (|q| = " << q.norm() << ", tolerance " << tolerance << ")";
    throw InputError(file, line, os.str());
  }
  Pose T = Pose::Identity();
  T.linear() = q.normalized().toRotationMatrix();
  T.translation() = t;
  return T;
}

double RotationAngleRad(const Pose& T) {
  // theta = atan2(sin, cos) with 2 sin(theta) = |vee(R - R^T)| and 2 cos(theta) = tr(R) - 1.
  // acos((tr R - 1) / 2) alone loses all precision below ~1e-8 rad (cos rounds to 1).
  const Eigen::Matrix3d R = T.linear();
  const Eigen::Vector3d axis_times_sin(R(2, 1) - R(1, 2), R(0, 2) - R(2, 0), R(1, 0) - R(0, 1));
  return std::atan2(0.5 * axis_times_sin.norm(), 0.5 * (R.trace() - 1.0));
}

}  // namespace dg
