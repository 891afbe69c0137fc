#include "core/camera.h"

#include <cmath>
#include <limits>

#include "core/error.h"

namespace dg {

namespace {
void RequirePositive(double value, const std::string& context, const char* key) {
  if (!std::isfinite(value) || value <= 0.0) {
    throw InputError(ErrorContext{context, 0, key},
                     "must be a finite positive number, got " + std::to_string(value));
  }
}
void RequireFinite(double value, const std::string& context, const char* key) {
  if (!std::isfinite(value)) {
    throw InputError(ErrorContext{context, 0, key}, "must be finite");
  }
}
}  // namespace

void Camera::Check(const std::string& context) const {
  RequirePositive(fx, context, "fx");
  RequirePositive(fy, context, "fy");
  RequireFinite(cx, context, "cx");
  RequireFinite(cy, context, "cy");
  if (width <= 0) throw InputError(ErrorContext{context, 0, "width"}, "must be positive");
  if (height <= 0) throw InputError(ErrorContext{context, 0, "height"}, "must be positive");
}

Eigen::Matrix3d Camera::K() const {
  Eigen::Matrix3d K = Eigen::Matrix3d::Identity();
  K(0, 0) = fx;
  K(1, 1) = fy;
  K(0, 2) = cx;
  K(1, 2) = cy;
  return K;
}

void StereoRig::Check(const std::string& context) const {
  left.Check(context + " (left camera)");
  right.Check(context + " (right camera)");
  RequirePositive(baseline_m, context, "baseline_m");
}

double StereoRig::DisparityToDepth(double disparity_px) const {
  if (!(disparity_px > 0.0)) return std::numeric_limits<double>::quiet_NaN();
  return left.fx * baseline_m / disparity_px;
}

}  // namespace dg
