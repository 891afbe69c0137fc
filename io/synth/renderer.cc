#include "io/synth/renderer.h"

#include <cmath>
#include <limits>
#include <opencv2/imgproc.hpp>

namespace dg::synth {

RenderedView Render(const Scene& scene, const Camera& camera, const Pose& T_w_c,
                    const RenderOptions& options) {
  RenderedView view;
  const int w = camera.width;
  const int h = camera.height;
  view.depth.create(h, w, CV_32FC1);
  view.cos_incidence.create(h, w, CV_32FC1);
  view.primitive.create(h, w, CV_32SC1);
  if (options.render_color) view.color.create(h, w, CV_8UC3);
  const Eigen::Matrix3d R = T_w_c.linear();
  const Eigen::Vector3d origin = T_w_c.translation();
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const double inv_fx = 1.0 / camera.fx;
  const double inv_fy = 1.0 / camera.fy;

  for (int v = 0; v < h; ++v) {
    float* depth_row = view.depth.ptr<float>(v);
    float* cos_row = view.cos_incidence.ptr<float>(v);
    int* prim_row = view.primitive.ptr<int>(v);
    cv::Vec3b* color_row = options.render_color ? view.color.ptr<cv::Vec3b>(v) : nullptr;
    const double y = (v - camera.cy) * inv_fy;
    for (int u = 0; u < w; ++u) {
      const Eigen::Vector3d d_c((u - camera.cx) * inv_fx, y, 1.0);
      const double d_norm = d_c.norm();
      const Eigen::Vector3d d_w = R * (d_c / d_norm);
      const Ray ray(origin, d_w);
      // Depth z = t / |d_c| (d_c has z = 1), so the range limit in t is max_depth * |d_c|.
      const Hit hit = scene.Cast(ray, 1e-6, options.max_depth_m * d_norm);
      prim_row[u] = hit.primitive;
      if (hit.primitive < 0) {
        depth_row[u] = nan;
        cos_row[u] = 0.0f;
        if (color_row) color_row[u] = cv::Vec3b(0, 0, 0);
        continue;
      }
      const double z = hit.t / d_norm;
      depth_row[u] = static_cast<float>(z);
      const double cos_inc = std::abs(hit.normal_w.dot(d_w));
      cos_row[u] = static_cast<float>(cos_inc);
      if (color_row) {
        const Eigen::Vector3d p_w = origin + hit.t * d_w;
        const double footprint = z * inv_fx / std::max(cos_inc, 0.1);
        const Eigen::Vector3d albedo = Shade(scene.material_of(hit.primitive), p_w, footprint);
        const double lambert = std::max(0.0, hit.normal_w.dot(options.light_dir_w));
        // Surfaces facing away from the light still get a view-dependent term so they are lit.
        const double shade =
            options.ambient + (1.0 - options.ambient) * (0.5 * lambert + 0.5 * cos_inc);
        const Eigen::Vector3d rgb = (albedo * shade * 255.0).cwiseMin(255.0);
        color_row[u] = cv::Vec3b(static_cast<uchar>(rgb.z()), static_cast<uchar>(rgb.y()),
                                 static_cast<uchar>(rgb.x()));
      }
    }
  }
  return view;
}

cv::Mat ToGray(const cv::Mat& bgr) {
  cv::Mat gray;
  cv::cvtColor(bgr, gray, cv::COLOR_BGR2GRAY);
  return gray;
}

}  // namespace dg::synth
