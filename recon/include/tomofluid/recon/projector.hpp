// The forward projector (line integrals of density along pixel rays) and its exact adjoint.
//
// The density is the trilinear interpolant of the voxel-centre values, taken as zero outside
// the grid, so it is defined on the whole box [origin, origin + h * (nx, ny, nz)]. Each ray is
// clipped to that box and sampled at the midpoints of n equal steps of length <= step_voxels * h;
// a pixel's value is the mean, over its supersample^2 sub-rays, of sum_k f(p_k) * dt_m. Units:
// density in 1/m (optical depth per metre) gives pixels in optical depth.
//
// Forward and Backward use the same samples and weights, so Backward is the exact transpose of
// Forward (the adjoint identity <A x, y> = <x, A^T y> holds to float rounding). Both run in
// parallel with OpenMP over rays; Backward accumulates into one buffer per thread and sums them,
// so results are deterministic for a fixed thread count.
//
// The kernels are SIMD across rays (Google Highway, dispatched at run time to the best
// instruction set the CPU has: AVX-512, AVX2, SSE4, ...): the rays are packed in bundles of 16,
// whose lanes march together; the forward projection interpolates 16 samples at once (its
// trilinear rays, e.g. a perspective camera's, on AVX2 and SSE4 in groups of 4 lanes, the
// stencils of 8 consecutive samples computed first, then their loads: docs/BENCHMARKS.md,
// "SIMD kernels"), the back-projection computes 16 samples' stencils at once and adds them in
// with scalar read-modify-writes (a SIMD scatter would lose the sums of lanes that hit one
// voxel). The lanes of a bundle are rays far apart in the image, so their additions do not
// wait on each other.
// On plane-separable views (an orthographic ring about y) the whole-view forward projection
// runs instead on stacks of 8 rays of one image column on 8 consecutive planes, which sample
// the same (x, z) positions: one stencil per sample for 8 lanes (RayStack).
// ProjectorOptions::simd = false runs the scalar reference kernels instead (the same samples).
//
// Thread safety: a Projector is immutable after construction; concurrent calls are fine if each
// writes its own output.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "tomofluid/calib/camera.hpp"
#include "tomofluid/recon/volume.hpp"

namespace tomofluid::recon {

struct ProjectorOptions {
  // Sampling step along a ray, in voxels. 1 is the usual reconstruction setting; the
  // ground-truth renderer uses a smaller step (e.g. 0.25) so tests avoid the inverse crime.
  double step_voxels = 1.0;
  // Sub-rays per pixel side (1: one ray through the pixel centre). The renderer uses > 1.
  int supersample = 1;
  // false: the scalar reference kernels (for benchmarks and tests). Results agree with the SIMD
  // kernels to float rounding (the same samples, summed in another order).
  bool simd = true;
  // Read by `tomofluid recon`, not by Projector: the pixels per side of the blocks that one ray
  // stands for (pixel_binning.hpp: the images are averaged over b x b blocks and the cameras
  // binned to match). 0: chosen per camera from the geometry (AutoPixelBinning: the largest
  // block whose rays stay at most one voxel apart in the volume; 1 on one-pixel-per-voxel rigs);
  // 1: one ray per pixel.
  int pixel_binning = 0;
  // Read by `tomofluid recon`, not by Projector: with the per-frame choice (solver.tv_weight or
  // solver.iterations auto), the held-back pixels also decide between this projector and one ray
  // per pixel at one-voxel steps; the finer one is kept only where it predicts them better by more
  // than the standard error of the paired difference (docs/reconstruction.md, "A finer projector
  // only where it predicts better").
  bool compare_coarse = false;
  std::string Check() const;
};

class Projector {
 public:
  // Precomputes and clips every ray of every camera against grid (memory: 32 bytes per ray).
  Projector(const Grid& grid, const std::vector<calib::CameraModel>& cameras,
            const ProjectorOptions& options = {});

  const Grid& grid() const { return grid_; }
  int num_views() const { return int(views_.size()); }
  int width(int view) const { return views_[view].width; }
  int height(int view) const { return views_[view].height; }
  const ProjectorOptions& options() const { return options_; }

  // image (height x width, CV_32F) = A_view * volume.
  cv::Mat Forward(const Volume& volume, int view) const;
  // Raw form on a padded volume (see PaddedVolume), image row-major width*height floats.
  void ForwardPadded(const std::vector<float>& padded, int view, float* image) const;
  // volume (+)= A_view^T * image. If accumulate is false the volume is overwritten.
  void Backward(const cv::Mat& image, int view, Volume* volume, bool accumulate = false) const;
  // Raw form: adds A_view^T image into padded (which must have PaddedSize() entries).
  void BackwardPadded(const float* image, int view, std::vector<float>* padded) const;

  // Geometry of the padded layout used internally: one layer of zeros around the grid, so the
  // trilinear stencil never needs a bounds check.
  std::size_t PaddedSize() const { return std::size_t(nx_p_) * ny_p_ * nz_p_; }
  void Pad(const Volume& volume, std::vector<float>* padded) const;
  void Unpad(const std::vector<float>& padded, Volume* volume) const;

  // A copy whose rays skip their leading and trailing samples whose stencils touch no voxel with
  // free_padded != 0 (padded layout, PaddedSize() entries). For a solver that keeps the
  // other voxels at zero and discards their back-projection (a visual hull), it computes the
  // same A x and masked A^T y (to float rounding: the new first sample is start + k step) at
  // the cost of the samples that can matter only; empty space around the hull costs nothing.
  Projector TrimmedTo(const std::vector<float>& free_padded) const;

  // Number of ray samples per Forward/Backward call of view (for throughput figures).
  int64_t SamplesPerView(int view) const { return views_[view].total_samples; }

  // Plane-separable geometry: every ray of every pixel of every view lies on one plane of
  // voxel centres y = const (an orthographic ring about y whose image rows fall on voxel rows,
  // one ray per pixel). Then A splits exactly into independent 2-D systems, one per plane,
  // and a solver may run them plane by plane, each plane's unknowns staying in cache.
  bool plane_separable() const { return plane_separable_; }
  // The padded plane py (1..ny) is the contiguous range [py * PlaneSize(), (py+1) * PlaneSize())
  // of the padded layout.
  std::size_t PlaneSize() const { return std::size_t(nx_p_) * nz_p_; }
  // Pixels (v * width + u) of view whose rays lie on padded plane py, ascending; only when
  // plane_separable(). Pixels whose rays all miss the box belong to no plane.
  struct PixelList {
    const int32_t* begin;
    const int32_t* end;
  };
  PixelList PlanePixels(int view, int py) const;
  // ForwardPadded restricted to the pixels of PlanePixels(view, py): sets image[p] for those p
  // only (image has width*height entries). And its adjoint: padded += A_plane^T image over the
  // same pixels. Only when plane_separable(); single-threaded (a solver runs planes in parallel).
  void ForwardPlane(const float* padded, int view, int py, float* image) const;
  void BackwardPlane(const float* image, int view, int py, float* padded) const;

  // The name of the SIMD instruction set the kernels run with ("AVX3", "AVX2", ...; "scalar
  // reference" when options().simd is false).
  std::string KernelName() const;
  // The share of the SIMD lanes' sample steps that do work in view's bundles (1: every lane
  // of every bundle runs as long as the bundle's longest ray).
  double LaneUtilization(int view) const;
  // Whether ForwardPadded of view runs on stacks of rays (RayStack: plane-separable views with
  // one ray per pixel whose image columns share their geometry across planes, on AVX2 or SSE4)
  // rather than on the bundles.
  bool UsesStacks(int view) const;

 private:
  struct RayRecord {
    float start[3];  // first sample, padded grid coordinates (voxel-centre units)
    float step[3];   // increment between samples, padded grid coordinates
    float dt_m;      // sample weight: step length in metres, divided by the sub-ray count
    int32_t n;       // number of samples (0: the ray misses the box)
  };

 public:
  // 16 rays in structure-of-arrays form for the SIMD kernels (projector_simd.cpp). Unused lanes
  // have n = 0 and pixel = -1; planar: every used lane is a planar ray (see IsPlanar).
  static constexpr int kBundleLanes = 16;
  struct alignas(64) RayBundle {
    float sx[kBundleLanes], sy[kBundleLanes], sz[kBundleLanes];
    float dx[kBundleLanes], dy[kBundleLanes], dz[kBundleLanes];
    float dt[kBundleLanes];
    int32_t n[kBundleLanes], pixel[kBundleLanes];
    int32_t max_n, planar;
  };
  // Up to 8 planar rays of one view on consecutive planes py0, py0 + 1, ... that share their
  // x/z geometry bit for bit (start x and z, step, n, dt): one image column of an orthographic
  // ring about y. They sample the same (x, z) positions, so the whole-view forward projection
  // of a plane-separable projector computes each sample's bilinear weights once for all 8 lanes
  // (projector_simd.cpp ForwardStacks). Lanes >= count have pixel -1.
  static constexpr int kStackLanes = 8;
  struct alignas(64) RayStack {
    float sx, sz, dx, dz, dt;
    int32_t n, py0, count;
    int32_t pixel[kStackLanes];
  };

 private:
  struct View {
    int width = 0, height = 0, supersample = 1;
    std::vector<RayRecord> rays;  // (v * width + u) * supersample^2 + sub-ray
    int64_t total_samples = 0;
    // Pixels by padded plane (CSR: plane_pixels[plane_offsets[py] .. plane_offsets[py + 1]]),
    // filled when the projector is plane-separable.
    std::vector<int32_t> plane_offsets, plane_pixels;
    // The SIMD layout: the rays that meet the box, in bundles grouped by chunk (CSR:
    // bundles[chunk_offsets[c] .. chunk_offsets[c + 1]]). A chunk is a plane (padded index py)
    // when the projector is plane-separable, else a run of whole pixels of about 1024 rays.
    // chunk_lo/hi: the padded index range the chunk's stencils touch; chunk_samples: its samples.
    std::vector<RayBundle> bundles;
    std::vector<int32_t> chunk_offsets;
    std::vector<std::size_t> chunk_lo, chunk_hi;
    std::vector<int64_t> chunk_samples;
    // The stacks of a plane-separable view with one ray per pixel, by group of planes then by
    // pixel; empty where they would use fewer lanes than the bundles (a trimmed projector's
    // rays differ from plane to plane).
    std::vector<RayStack> stacks;
  };
  // Sorts the pixels of every view by plane; returns false (and sorts nothing) unless every
  // pixel's rays lie on one plane.
  bool BuildPlaneLists();
  // Packs the rays of every view into bundles by chunk, and into stacks where they fit (after
  // BuildPlaneLists).
  void BuildBundles();
  void BuildStacks(View* vw) const;
  // The scalar reference of BackwardPadded.
  void BackwardPaddedScalar(const View& vw, const float* image, std::vector<float>* padded) const;

  Grid grid_;
  ProjectorOptions options_;
  int nx_p_ = 0, ny_p_ = 0, nz_p_ = 0;
  std::vector<View> views_;
  bool plane_separable_ = false;
};

}  // namespace tomofluid::recon
