#include "mapping/tvr_filter.h"

#include <algorithm>
#include <cmath>

#include "core/error.h"

namespace dg::mapping {

namespace {

// The primal-dual iterations (mapping/tvr_filter.h) over the padded arrays [begin, end). Pointers
// do not alias.
struct Fields {
  const float* __restrict f;
  const float* __restrict mx;
  const float* __restrict my;
  float* __restrict u;
  float* __restrict ub;
  float* __restrict wx;
  float* __restrict wy;
  float* __restrict wxb;
  float* __restrict wyb;
  float* __restrict px;
  float* __restrict py;
  float* __restrict qxx;
  float* __restrict qyy;
  float* __restrict qxy;
};

void Iterate(const Fields& F, std::size_t begin, std::size_t end, std::size_t c, float a1, float a0,
             int iterations) {
  const float step = static_cast<float>(1.0 / std::sqrt(12.0));  // τ = σ, τσ‖K‖² ≤ 1
  const float tau = step, sig = step;
  const float* __restrict f = F.f;
  const float* __restrict mx = F.mx;
  const float* __restrict my = F.my;
  float* __restrict uu = F.u;
  float* __restrict ub = F.ub;
  float* __restrict wx = F.wx;
  float* __restrict wy = F.wy;
  float* __restrict wxb = F.wxb;
  float* __restrict wyb = F.wyb;
  float* __restrict px = F.px;
  float* __restrict py = F.py;
  float* __restrict qxx = F.qxx;
  float* __restrict qyy = F.qyy;
  float* __restrict qxy = F.qxy;
  for (int it = 0; it < iterations; ++it) {
    // Dual ascent and projection: p on |p| ≤ α1 (∇u - w), q on |q|_F ≤ α0 (ε(w), backward diffs).
    for (std::size_t i = begin; i < end; ++i) {
      float gx = mx[i] * (ub[i + 1] - ub[i] - wxb[i]);
      float gy = my[i] * (ub[i + c] - ub[i] - wyb[i]);
      float ppx = px[i] + sig * gx, ppy = py[i] + sig * gy;
      const float np2 = ppx * ppx + ppy * ppy;
      const float sp = np2 > a1 * a1 ? a1 / std::sqrt(np2) : 1.0f;  // projection onto |p| <= a1
      px[i] = ppx * sp;
      py[i] = ppy * sp;
      const float ml = mx[i - 1], mu = my[i - c];
      const float exx = ml * (wxb[i] - wxb[i - 1]);
      const float eyy = mu * (wyb[i] - wyb[i - c]);
      const float exy = 0.5f * (mu * (wxb[i] - wxb[i - c]) + ml * (wyb[i] - wyb[i - 1]));
      const float a = qxx[i] + sig * exx, b = qyy[i] + sig * eyy, d = qxy[i] + sig * exy;
      const float nq2 = a * a + b * b + 2.0f * d * d;
      const float sq = nq2 > a0 * a0 ? a0 / std::sqrt(nq2) : 1.0f;
      qxx[i] = a * sq;
      qyy[i] = b * sq;
      qxy[i] = d * sq;
    }
    // Primal descent, proximal step of the data term, over-relaxation.
    for (std::size_t i = begin; i < end; ++i) {
      const float div_p = px[i] - px[i - 1] + py[i] - py[i - c];  // -∇ᵀp (p is 0 where cut)
      const float u_old = uu[i];
      const float u_new = (u_old + tau * div_p + tau * f[i]) / (1.0f + tau);
      uu[i] = u_new;
      ub[i] = 2.0f * u_new - u_old;
      // Eᵀq: qxx, qyy vanish where cut; qxy mixes both masks.
      const float etq_x = (qxx[i] - qxx[i + 1]) + (my[i - c] * qxy[i] - my[i] * qxy[i + c]);
      const float etq_y = (qyy[i] - qyy[i + c]) + (mx[i - 1] * qxy[i] - mx[i] * qxy[i + 1]);
      const float wx_old = wx[i], wy_old = wy[i];
      wx[i] = wx_old + tau * (px[i] - etq_x);
      wy[i] = wy_old + tau * (py[i] - etq_y);
      wxb[i] = 2.0f * wx[i] - wx_old;
      wyb[i] = 2.0f * wy[i] - wy_old;
    }
  }
}

}  // namespace

void TvrOptions::Check() const {
  auto fail = [](const char* key, const char* why) {
    throw InputError(ErrorContext{"", 0, key}, why);
  };
  if (!(tv_weight >= 0.0) || !std::isfinite(tv_weight)) fail("tvr.tv_weight", "must be >= 0");
  if (!(tgv_weight > 0.0) || !std::isfinite(tgv_weight)) fail("tvr.tgv_weight", "must be > 0");
  if (iterations < 0) fail("tvr.iterations", "must be >= 0");
  if (!(inverse_depth_sigma_per_m >= 0.0) || !std::isfinite(inverse_depth_sigma_per_m)) {
    fail("tvr.inverse_depth_sigma_per_m", "must be >= 0 (0 = estimate)");
  }
  if (!(jump_noise_sigmas > 0.0)) fail("tvr.jump_noise_sigmas", "must be positive");
  if (!(jump_relative > 0.0)) fail("tvr.jump_relative", "must be positive");
}

TvrDenoiser::TvrDenoiser(const TvrOptions& options) : options_(options) { options_.Check(); }

TvrResult TvrDenoiser::Denoise(cv::Mat* depth_m) {
  cv::Mat& depth = *depth_m;
  CV_Assert(depth.type() == CV_32FC1);
  const int rows = depth.rows, cols = depth.cols;
  TvrResult result;
  // Padded layout: index pad + v * cols + u, with pad = cols + 1 zeros on both sides, so that the
  // neighbours x ± 1 and x ± cols are always in memory; the masks are 0 across the image border.
  const std::size_t n = static_cast<std::size_t>(rows) * cols, pad = cols + 1, size = n + 2 * pad;
  for (auto* a : {&f_, &u_, &ubar_, &wx_, &wy_, &wxbar_, &wybar_, &px_, &py_, &qxx_, &qyy_, &qxy_,
                  &mx_, &my_}) {
    a->assign(size, 0.0f);
  }
  std::vector<float>& rho = ubar_;  // scratch before the solve: ρ = 1/z, 0 at invalid pixels
  std::vector<unsigned char> valid(size, 0);
  for (int v = 0; v < rows; ++v) {
    const float* z = depth.ptr<float>(v);
    for (int u = 0; u < cols; ++u) {
      if (z[u] > 0.0f && std::isfinite(z[u])) {
        rho[pad + v * cols + u] = 1.0f / z[u];
        valid[pad + v * cols + u] = 1;
        ++result.pixels;
      }
    }
  }
  if (result.pixels == 0) return result;

  // Couplings: valid pairs whose step is below max(k σ, rel · mean ρ); border pairs stay 0.
  auto build_masks = [&](double sigma) {
    const float ks = static_cast<float>(options_.jump_noise_sigmas * sigma);
    const float rel = static_cast<float>(0.5 * options_.jump_relative);
    auto coupled = [&](std::size_t a, std::size_t b) {
      return valid[a] && valid[b] &&
             std::abs(rho[a] - rho[b]) <= std::max(ks, rel * (rho[a] + rho[b]));
    };
    for (int v = 0; v < rows; ++v) {
      for (int u = 0; u < cols; ++u) {
        const std::size_t i = pad + v * cols + u;
        mx_[i] = u + 1 < cols && coupled(i, i + 1) ? 1.0f : 0.0f;
        my_[i] = v + 1 < rows && coupled(i, i + cols) ? 1.0f : 0.0f;
      }
    }
  };
  // σ_ρ = sqrt(π/2) mean|Δ²ρ| / √6 over coupled triples along x and y (Gaussian noise).
  auto estimate_sigma = [&]() {
    double sum = 0.0;
    std::size_t count = 0;
    for (std::size_t i = pad; i < pad + n; ++i) {
      if (mx_[i - 1] > 0.0f && mx_[i] > 0.0f) {
        sum += std::abs(rho[i - 1] - 2.0f * rho[i] + rho[i + 1]);
        ++count;
      }
      if (my_[i - cols] > 0.0f && my_[i] > 0.0f) {
        sum += std::abs(rho[i - cols] - 2.0f * rho[i] + rho[i + cols]);
        ++count;
      }
    }
    return count ? std::sqrt(M_PI / 2.0) * sum / count / std::sqrt(6.0) : 0.0;
  };
  double sigma = options_.inverse_depth_sigma_per_m;
  if (sigma > 0.0) {
    build_masks(sigma);
  } else {
    build_masks(0.0);  // relative test only, then once more with the first estimate
    build_masks(estimate_sigma());
    sigma = estimate_sigma();
  }
  result.sigma_per_m = sigma;
  for (std::size_t i = pad; i < pad + n; ++i) {
    if (!valid[i]) continue;
    const int u = static_cast<int>((i - pad) % cols), v = static_cast<int>((i - pad) / cols);
    result.cut_edges += u + 1 < cols && valid[i + 1] && mx_[i] == 0.0f;
    result.cut_edges += v + 1 < rows && valid[i + cols] && my_[i] == 0.0f;
  }
  if (!(sigma > 0.0) || options_.tv_weight == 0.0 || options_.iterations == 0) return result;

  const float inv_sigma = static_cast<float>(1.0 / sigma);
  for (std::size_t i = 0; i < size; ++i) f_[i] = rho[i] * inv_sigma;
  u_ = f_;
  ubar_ = f_;
  // w starts at ∇f (where a pair is cut, the neighbour's value carries over), so that an affine
  // f, a plane, is the fixed point from the first iteration: ∇u - w = 0 and ε(w) = 0.
  for (std::size_t i = pad; i < pad + n; ++i) {
    wx_[i] = mx_[i] > 0.0f ? f_[i + 1] - f_[i] : mx_[i - 1] * wx_[i - 1];
    wy_[i] = my_[i] > 0.0f ? f_[i + cols] - f_[i] : my_[i - cols] * wy_[i - cols];
  }
  wxbar_ = wx_;
  wybar_ = wy_;
  const Fields fields{f_.data(),  mx_.data(),  my_.data(),    u_.data(),     ubar_.data(),
                      wx_.data(), wy_.data(),  wxbar_.data(), wybar_.data(), px_.data(),
                      py_.data(), qxx_.data(), qyy_.data(),   qxy_.data()};
  Iterate(fields, pad, pad + n, static_cast<std::size_t>(cols),
          static_cast<float>(options_.tv_weight), static_cast<float>(options_.tgv_weight),
          options_.iterations);
  for (int v = 0; v < rows; ++v) {
    float* z = depth.ptr<float>(v);
    for (int u = 0; u < cols; ++u) {
      const std::size_t i = pad + v * cols + u;
      if (!valid[i]) continue;
      const float r = u_[i] * static_cast<float>(sigma);
      if (r > 0.0f) z[u] = 1.0f / r;
    }
  }
  return result;
}

}  // namespace dg::mapping
