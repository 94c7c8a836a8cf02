#include "tomofluid/recon/metrics.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <exception>
#include <limits>
#include <stdexcept>
#include <string>

#include <fmt/format.h>
#include <omp.h>

namespace tomofluid::recon {
namespace {

constexpr int kTaps = 2 * kSsimRadius + 1;
constexpr double kC1 = kSsimK1 * kSsimK1;  // (K1 * L)^2 with L = 1 after normalisation
constexpr double kC2 = kSsimK2 * kSsimK2;

void CheckDataRange(const char* fn, double data_range) {
  if (!(data_range > 0.0) || !std::isfinite(data_range))
    throw std::invalid_argument(
        fmt::format("{}: data_range = {}, expected a finite value > 0", fn, data_range));
}

std::string Dims(const Grid& g) { return fmt::format("{}x{}x{}", g.nx, g.ny, g.nz); }

void CheckVolume(const char* fn, const char* what, const Grid& g, size_t data_size,
                 size_t per_voxel) {
  if (g.nx <= 0 || g.ny <= 0 || g.nz <= 0 || data_size != per_voxel * g.size())
    throw std::invalid_argument(fmt::format("{}: {} has grid {} but {} values (expected {})", fn,
                                            what, Dims(g), data_size, per_voxel * g.size()));
}

void CheckSameDims(const char* fn, const Grid& estimate, const Grid& truth) {
  if (estimate.nx != truth.nx || estimate.ny != truth.ny || estimate.nz != truth.nz)
    throw std::invalid_argument(fmt::format("{}: estimate is {} but truth is {} (expected equal "
                                            "sizes)",
                                            fn, Dims(estimate), Dims(truth)));
}

void CheckImages(const char* fn, const cv::Mat& estimate, const cv::Mat& truth) {
  if (estimate.type() != CV_32FC1 || truth.type() != CV_32FC1)
    throw std::invalid_argument(fmt::format("{}: images must be single-channel CV_32F", fn));
  if (estimate.size() != truth.size())
    throw std::invalid_argument(fmt::format("{}: estimate is {}x{} but truth is {}x{} (expected "
                                            "equal sizes)",
                                            fn, estimate.cols, estimate.rows, truth.cols,
                                            truth.rows));
  if (estimate.empty()) throw std::invalid_argument(fmt::format("{}: empty images", fn));
}

void CheckWindowFits(const char* fn, int nx, int ny, int nz) {
  if (nx < kTaps || ny < kTaps || nz < kTaps)
    throw std::invalid_argument(
        fmt::format("{}: size {}x{}x{} is smaller than the {}-sample Gaussian window in some "
                    "axis (SSIM is averaged over the windows that fit)",
                    fn, nx, ny, nz, kTaps));
}

// scipy.ndimage's Gaussian kernel: exp(-x^2 / (2 sigma^2)) at x = -r..r, normalised to sum 1.
std::array<double, kTaps> GaussianWeights() {
  std::array<double, kTaps> w{};
  double sum = 0.0;
  for (int k = 0; k < kTaps; ++k) {
    const double x = k - kSsimRadius;
    w[k] = std::exp(-0.5 * x * x / (kSsimSigma * kSsimSigma));
    sum += w[k];
  }
  for (double& v : w) v /= sum;
  return w;
}

// SSIM at one point from the Gaussian-weighted moments E[x], E[y], E[x^2], E[y^2], E[xy].
inline double SsimFromMoments(double mx, double my, double mxx, double myy, double mxy) {
  const double vx = mxx - mx * mx;
  const double vy = myy - my * my;
  const double vxy = mxy - mx * my;
  return ((2.0 * mx * my + kC1) * (2.0 * vxy + kC2)) /
         ((mx * mx + my * my + kC1) * (vx + vy + kC2));
}

// The five moment maps of one plane, 'valid' region only: ox = nx - 2r by oy = ny - 2r, each
// row-major (x fastest). Index m: 0 E[x], 1 E[y], 2 E[x^2], 3 E[y^2], 4 E[xy].
struct PlaneMoments {
  int ox = 0, oy = 0;
  std::array<std::vector<double>, 5> m;
  void Resize(int ox_, int oy_) {
    ox = ox_;
    oy = oy_;
    for (auto& v : m) v.assign(size_t(ox) * oy, 0.0);
  }
};

// Scratch for FilterPlane (the x-filtered rows), reused across planes.
struct PlaneScratch {
  std::array<std::vector<double>, 5> rows;  // ox by ny
  std::vector<double> a, b;                 // one scaled input row each
};

// Gaussian-filters the products of one plane of a and b (rows `stride` floats apart, nx by ny)
// along x and then y, keeping the valid region.
void FilterPlane(const float* a, const float* b, size_t stride, int nx, int ny, double scale,
                 const std::array<double, kTaps>& w, PlaneScratch* s, PlaneMoments* out) {
  const int ox = nx - 2 * kSsimRadius;
  const int oy = ny - 2 * kSsimRadius;
  for (auto& v : s->rows) v.resize(size_t(ox) * ny);
  s->a.resize(nx);
  s->b.resize(nx);
  if (out->ox != ox || out->oy != oy) out->Resize(ox, oy);
  for (int y = 0; y < ny; ++y) {
    const float* ra = a + size_t(y) * stride;
    const float* rb = b + size_t(y) * stride;
    for (int x = 0; x < nx; ++x) {
      s->a[x] = double(ra[x]) * scale;
      s->b[x] = double(rb[x]) * scale;
    }
    double* r0 = s->rows[0].data() + size_t(y) * ox;
    double* r1 = s->rows[1].data() + size_t(y) * ox;
    double* r2 = s->rows[2].data() + size_t(y) * ox;
    double* r3 = s->rows[3].data() + size_t(y) * ox;
    double* r4 = s->rows[4].data() + size_t(y) * ox;
    for (int x = 0; x < ox; ++x) {
      double sx = 0, sy = 0, sxx = 0, syy = 0, sxy = 0;
      for (int k = 0; k < kTaps; ++k) {
        const double va = s->a[x + k], vb = s->b[x + k], wk = w[k];
        sx += wk * va;
        sy += wk * vb;
        sxx += wk * va * va;
        syy += wk * vb * vb;
        sxy += wk * va * vb;
      }
      r0[x] = sx;
      r1[x] = sy;
      r2[x] = sxx;
      r3[x] = syy;
      r4[x] = sxy;
    }
  }
  for (int m = 0; m < 5; ++m) {
    const double* in = s->rows[m].data();
    double* o = out->m[m].data();
    for (int y = 0; y < oy; ++y) {
      double* orow = o + size_t(y) * ox;
      std::fill(orow, orow + ox, 0.0);
      for (int k = 0; k < kTaps; ++k) {
        const double wk = w[k];
        const double* irow = in + size_t(y + k) * ox;
        for (int x = 0; x < ox; ++x) orow[x] += wk * irow[x];
      }
    }
  }
}

}  // namespace

double Psnr(const float* estimate, const float* truth, size_t n, double data_range) {
  CheckDataRange("Psnr", data_range);
  if (n == 0) throw std::invalid_argument("Psnr: no values");
  const double inv = 1.0 / data_range;
  double sum = 0.0;
#pragma omp parallel for reduction(+ : sum) schedule(static) if (n > 65536)
  for (std::ptrdiff_t i = 0; i < std::ptrdiff_t(n); ++i) {
    const double d = (double(estimate[i]) - double(truth[i])) * inv;
    sum += d * d;
  }
  const double mse = sum / double(n);
  if (mse == 0.0) return std::numeric_limits<double>::infinity();
  return -10.0 * std::log10(mse);
}

double PsnrImage(const cv::Mat& estimate, const cv::Mat& truth, double data_range) {
  CheckImages("PsnrImage", estimate, truth);
  if (estimate.isContinuous() && truth.isContinuous())
    return Psnr(estimate.ptr<float>(), truth.ptr<float>(), estimate.total(), data_range);
  return PsnrImage(estimate.clone(), truth.clone(), data_range);
}

double SsimImage(const cv::Mat& estimate, const cv::Mat& truth, double data_range) {
  CheckImages("SsimImage", estimate, truth);
  CheckDataRange("SsimImage", data_range);
  CheckWindowFits("SsimImage", estimate.cols, estimate.rows, kTaps);
  // One row stride for both: copy a non-continuous image (an ROI) once.
  const cv::Mat e = estimate.isContinuous() ? estimate : estimate.clone();
  const cv::Mat t = truth.isContinuous() ? truth : truth.clone();
  const auto w = GaussianWeights();
  PlaneScratch scratch;
  PlaneMoments mom;
  FilterPlane(e.ptr<float>(), t.ptr<float>(), size_t(e.cols), e.cols, e.rows, 1.0 / data_range,
              w, &scratch, &mom);
  double sum = 0.0;
  const size_t n = size_t(mom.ox) * mom.oy;
  for (size_t i = 0; i < n; ++i)
    sum += SsimFromMoments(mom.m[0][i], mom.m[1][i], mom.m[2][i], mom.m[3][i], mom.m[4][i]);
  return sum / double(n);
}

double PsnrVolume(const Volume& estimate, const Volume& truth, double data_range) {
  CheckVolume("PsnrVolume", "estimate", estimate.grid, estimate.data.size(), 1);
  CheckVolume("PsnrVolume", "truth", truth.grid, truth.data.size(), 1);
  CheckSameDims("PsnrVolume", estimate.grid, truth.grid);
  return Psnr(estimate.data.data(), truth.data.data(), truth.data.size(), data_range);
}

double SsimVolume(const Volume& estimate, const Volume& truth, double data_range) {
  CheckVolume("SsimVolume", "estimate", estimate.grid, estimate.data.size(), 1);
  CheckVolume("SsimVolume", "truth", truth.grid, truth.data.size(), 1);
  CheckSameDims("SsimVolume", estimate.grid, truth.grid);
  CheckDataRange("SsimVolume", data_range);
  const Grid& g = truth.grid;
  CheckWindowFits("SsimVolume", g.nx, g.ny, g.nz);
  const int ox = g.nx - 2 * kSsimRadius, oy = g.ny - 2 * kSsimRadius;
  const int oz_count = g.nz - 2 * kSsimRadius;
  const size_t plane_out = size_t(ox) * oy;
  const size_t plane_in = size_t(g.nx) * g.ny;
  const double scale = 1.0 / data_range;
  const auto w = GaussianWeights();

  // Work splits into slabs of output z; each slab filters its planes in xy into a ring of
  // kTaps planes and combines them along z. A slab re-filters the 2r planes it shares with the
  // next one, so there are as few slabs as threads — but no more than fit in ~1 GiB of rings.
  const size_t slab_bytes = (size_t(kTaps) * 5 * plane_out + 5 * size_t(ox) * g.ny) * 8;
  const size_t max_by_memory = std::max<size_t>(1, (size_t(1) << 30) / slab_bytes);
  const int slabs = int(std::max<size_t>(
      1, std::min({size_t(omp_get_max_threads()), size_t(oz_count), max_by_memory})));
  // Per output slice sums, added in order at the end: the result does not depend on the
  // number of threads.
  std::vector<double> slice_sum(oz_count, 0.0);
  std::exception_ptr error;

#pragma omp parallel for schedule(dynamic, 1) num_threads(slabs)
  for (int slab = 0; slab < slabs; ++slab) {
    try {
      const int oz0 = int(int64_t(oz_count) * slab / slabs);
      const int oz1 = int(int64_t(oz_count) * (slab + 1) / slabs);
      std::vector<PlaneMoments> ring(kTaps);
      PlaneScratch scratch;
      for (int z = oz0; z < oz1 + 2 * kSsimRadius; ++z) {
        FilterPlane(estimate.data.data() + size_t(z) * plane_in,
                    truth.data.data() + size_t(z) * plane_in, size_t(g.nx), g.nx, g.ny, scale, w,
                    &scratch, &ring[z % kTaps]);
        const int oz = z - 2 * kSsimRadius;
        if (oz < oz0) continue;
        std::array<const PlaneMoments*, kTaps> planes;
        for (int k = 0; k < kTaps; ++k) planes[k] = &ring[(oz + k) % kTaps];
        double sum = 0.0;
        for (size_t i = 0; i < plane_out; ++i) {
          double m[5] = {0, 0, 0, 0, 0};
          for (int k = 0; k < kTaps; ++k) {
            const double wk = w[k];
            for (int c = 0; c < 5; ++c) m[c] += wk * planes[k]->m[c][i];
          }
          sum += SsimFromMoments(m[0], m[1], m[2], m[3], m[4]);
        }
        slice_sum[oz] = sum;
      }
    } catch (...) {
      // No exception may leave an OpenMP region; hand the first one to the caller.
#pragma omp critical(tomofluid_ssim_volume_error)
      if (!error) error = std::current_exception();
    }
  }
  if (error) std::rethrow_exception(error);
  double total = 0.0;
  for (double s : slice_sum) total += s;
  return total / (double(plane_out) * oz_count);
}

std::vector<uint8_t> SupportMask(const Volume& truth, double data_range,
                                 double threshold_fraction, int dilate_voxels) {
  CheckVolume("SupportMask", "truth", truth.grid, truth.data.size(), 1);
  CheckDataRange("SupportMask", data_range);
  if (!(threshold_fraction >= 0.0) || !std::isfinite(threshold_fraction))
    throw std::invalid_argument(fmt::format(
        "SupportMask: threshold_fraction = {}, expected a finite value >= 0", threshold_fraction));
  if (dilate_voxels < 0)
    throw std::invalid_argument(
        fmt::format("SupportMask: dilate_voxels = {}, expected >= 0", dilate_voxels));
  const Grid& g = truth.grid;
  const double threshold = threshold_fraction * data_range;
  std::vector<uint8_t> mask(g.size());
  for (size_t i = 0; i < mask.size(); ++i) mask[i] = double(truth.data[i]) > threshold ? 1 : 0;
  if (dilate_voxels == 0) return mask;

  // A cube is separable: dilate along x, then y, then z, each a running max over +-d.
  const int d = dilate_voxels;
  std::vector<uint8_t> tmp(mask.size());
  const int dims[3] = {g.nx, g.ny, g.nz};
  const size_t strides[3] = {1, size_t(g.nx), size_t(g.nx) * g.ny};
  for (int axis = 0; axis < 3; ++axis) {
    const int n = dims[axis];
    const size_t stride = strides[axis];
    // Lines along `axis`: line l starts at (l % stride) + (l / stride) * stride * n.
    const std::ptrdiff_t lines = std::ptrdiff_t(mask.size() / size_t(n));
#pragma omp parallel for schedule(static)
    for (std::ptrdiff_t l = 0; l < lines; ++l) {
      const size_t start = size_t(l) % stride + size_t(l) / stride * stride * size_t(n);
      for (int i = 0; i < n; ++i) {
        uint8_t on = 0;
        for (int j = std::max(0, i - d); j <= std::min(n - 1, i + d) && !on; ++j)
          on = mask[start + size_t(j) * stride];
        tmp[start + size_t(i) * stride] = on;
      }
    }
    mask.swap(tmp);
  }
  return mask;
}

double PsnrVolumeMasked(const Volume& estimate, const Volume& truth,
                        const std::vector<uint8_t>& mask, double data_range) {
  CheckVolume("PsnrVolumeMasked", "estimate", estimate.grid, estimate.data.size(), 1);
  CheckVolume("PsnrVolumeMasked", "truth", truth.grid, truth.data.size(), 1);
  CheckSameDims("PsnrVolumeMasked", estimate.grid, truth.grid);
  CheckDataRange("PsnrVolumeMasked", data_range);
  if (mask.size() != truth.data.size())
    throw std::invalid_argument(fmt::format("PsnrVolumeMasked: mask has {} values but the "
                                            "volumes {} (expected one per voxel)",
                                            mask.size(), Dims(truth.grid)));
  const double inv = 1.0 / data_range;
  double sum = 0.0;
  int64_t count = 0;
  const std::ptrdiff_t n = std::ptrdiff_t(mask.size());
#pragma omp parallel for reduction(+ : sum, count) schedule(static) if (n > 65536)
  for (std::ptrdiff_t i = 0; i < n; ++i) {
    if (!mask[i]) continue;
    const double d = (double(estimate.data[i]) - double(truth.data[i])) * inv;
    sum += d * d;
    ++count;
  }
  if (count == 0) return std::numeric_limits<double>::quiet_NaN();
  const double mse = sum / double(count);
  if (mse == 0.0) return std::numeric_limits<double>::infinity();
  return -10.0 * std::log10(mse);
}

double PsnrVolumeInSupport(const Volume& estimate, const Volume& truth, double data_range) {
  return PsnrVolumeMasked(estimate, truth, SupportMask(truth, data_range), data_range);
}

double EndpointError(const VectorVolume& estimate, const VectorVolume& truth,
                     const std::vector<uint8_t>* mask) {
  CheckVolume("EndpointError", "estimate", estimate.grid, estimate.data.size(), 3);
  CheckVolume("EndpointError", "truth", truth.grid, truth.data.size(), 3);
  CheckSameDims("EndpointError", estimate.grid, truth.grid);
  const std::ptrdiff_t n = std::ptrdiff_t(truth.grid.size());
  if (mask && mask->size() != size_t(n))
    throw std::invalid_argument(fmt::format("EndpointError: mask has {} values but the volumes "
                                            "{} (expected one per voxel)",
                                            mask->size(), Dims(truth.grid)));
  double sum = 0.0;
  int64_t count = 0;
#pragma omp parallel for reduction(+ : sum, count) schedule(static) if (n > 65536)
  for (std::ptrdiff_t i = 0; i < n; ++i) {
    if (mask && !(*mask)[i]) continue;
    double s = 0.0;
    for (int c = 0; c < 3; ++c) {
      const double d = double(estimate.data[3 * i + c]) - double(truth.data[3 * i + c]);
      s += d * d;
    }
    sum += std::sqrt(s);
    ++count;
  }
  if (count == 0) return std::numeric_limits<double>::quiet_NaN();
  return sum / double(count);
}

}  // namespace tomofluid::recon
