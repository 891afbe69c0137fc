#pragma once
// Pose aliases and checks. A transform T_a_b maps points from frame b to frame a:
// p_a = T_a_b * p_b. T_w_c is camera-to-world (docs/frames.md).

#include <Eigen/Geometry>
#include <string>

namespace dg {

using Pose = Eigen::Isometry3d;

/// Default tolerance on |R^T R - I| (max abs entry) and |det R - 1| for poses read from files.
/// KITTI files print 6-9 digits and pass 1e-4; 7-Scenes poses deviate by up to 3.3e-4, so the
/// dataset readers use kDatasetRotationTolerance (io/dataset_reader.h, 1e-3).
constexpr double kRotationTolerance = 1e-4;

/// True when every entry of R^T R - I and det(R) - 1 is within `tolerance` and all entries finite.
bool IsRotation(const Eigen::Matrix3d& R, double tolerance = kRotationTolerance);

/// Builds a pose from a row-major 3x4 matrix [R | t]. Throws InputError(context) when an entry is
/// not finite or R is not a rotation within `tolerance`; R is re-orthonormalised (nearest
/// rotation by SVD) so that downstream code gets an exact rotation.
Pose PoseFrom3x4(const double* row_major_12, const std::string& file, int line,
                 double tolerance = kRotationTolerance);

/// Pose from translation and unit quaternion (qx qy qz qw, TUM order). Throws when not finite or
/// |q| differs from 1 by more than `tolerance` (q is normalised otherwise).
Pose PoseFromTranslationQuaternion(const Eigen::Vector3d& t, double qx, double qy, double qz,
                                   double qw, const std::string& file, int line,
                                   double tolerance = 1e-3);

/// Rotation angle of a pose in radians, in [0, pi].
double RotationAngleRad(const Pose& T);

}  // namespace dg
