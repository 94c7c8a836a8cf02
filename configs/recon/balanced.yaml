# Balanced reconstruction preset (TomoFluid): a split-Bregman TV solve of every frame inside the
# visual hull (its TV weight fixed, or a quarter of it where held-back pixels near the noise
# clearly favour that), then up to two rounds of the 4-D solve (flow u-step, PSART-TV x-step with the
# density-consistency prior), as many as held-back pixels favour,
# with 2 or 10 sweeps a round as they favour,
# and each frame averaged with its neighbours where they favour it (photon-starved views);
# one sample per voxel along rays.
# Every key is optional: a config given to `tomofluid recon --config` keeps the value shown here
# for every key it leaves out (this file is built in: recon without --config runs it).
preset: balanced
solver:
  method: split_bregman_tv   # first per-frame solve: sart (ordered by view) | sirt (simultaneous, the plain baseline)
                             # | psart_tv (SART + total variation, Chambolle-Pock) | split_bregman_tv (the same TV energy by split Bregman)
                             # | mart (multiplicative ART, the tomographic-PIV classic; noise-free views)
  iterations: auto           # sweeps over all views at most (split_bregman_tv: Bregman iterations); auto (TV methods): chosen from the
                             # data up to weight_choice.max_iterations, early stopping by held-back pixels near the noise floor
                             # (docs/reconstruction.md, "When to stop": +1.2 dB at 300 photo-electrons, 30 on noise-free views)
  relaxation: 1.0            # in (0, 2), SART sweeps (also the 4-D x-step's); lower is more stable on noisy, sparse views
  min_relative_change: 1.0e-4  # stop when ||x_k - x_{k-1}|| / ||x_k|| falls below (0: never)
  nonnegative: true          # clamp density >= 0 after each view update
  plane_by_plane: true       # orthographic ring with rows on voxel rows: solve each y plane in cache (same result, faster)
  tv_weight: 0.002           # psart_tv, split_bregman_tv, temporal: TV weight (alpha), fraction of density scale x column sum (docs/reconstruction.md);
                             # auto: chosen from the data (weight_choice: below; a config's auto keeps the base's number as the fallback)
  tv_weight_two_views: 0.008 # a rig of two orthographic cameras: tv_weight is this (with auto, the fallback; 0: tv_weight as it is); with
                             # iterations auto and a fixed tv_weight (here) only where the held-back residual at tv_weight is beyond
                             # weight_choice.weight_within_noise x the noise floor (dense smoke: +0.14 to +0.31 dB Avg. Vol.; the
                             # photon-limited plumes sit within it and keep tv_weight; docs/reconstruction.md, "Two views");
                             # with both fixed, always; perspective cameras keep tv_weight (their rays fan: -0.03 to -0.29 dB there)
  tv_softness: 0.0           # psart_tv: > 0 softens the row weights to 1/(ray length + this fraction of the mean); 0: SART's
  bregman_penalty: 0.01      # split_bregman_tv: splitting penalty, times the mean column sum (sets the speed, not the result)
  bregman_cg_iterations: 3   # split_bregman_tv: CG steps per Bregman iteration
  warm_start: false          # start each frame from the previous frame's volume
weight_choice:               # solver.tv_weight / solver.iterations: auto: cross-validation on held-back pixels (docs/reconstruction.md, "Weights the data chooses")
  candidates: [0.0005, 0.001, 0.002, 0.004, 0.008, 0.016]  # TV weights tried (a log grid), each a per-frame solve without the held-back pixels
  holdout_fraction: 0.1      # of each captured view's pixels whose rays meet the hull: held back, the candidates scored by their residual there
  block_px: 4                # held back in tiles of this many pixels per side (1: lone pixels, which their fitted neighbours predict whatever the prior)
  frames: 3                  # frames solved per candidate, spread evenly over the run (all of a shorter run; 1: the middle one); the rounds: this many consecutive (>= 2) at the middle
  refine: true               # then one grid step past an edge winner and the geometric midpoints beside the winner (at most 3 solves more; not beyond weight_within_noise at or below the fallback)
  max_iterations: 30         # solver.iterations: auto: the count is chosen in [1, this] (0: solver.iterations' number)
  max_rounds: 2              # temporal.outer_iterations: auto: the rounds are chosen in [0, this] (0 rounds: the 4-D solve off; 0 here: outer_iterations' number)
  average_candidates: [0.25, 0.5, 1.0]  # temporal.frame_average: auto: the neighbour weights tried (and 0, off)
  sweeps_candidates: [2, 10] # temporal.sweeps: auto: the sweeps per round tried; the first (the fewest: the least fitted, the cheapest)
                             # is kept unless another beats it by more than the standard error
  consistency_candidates: [0.001]  # temporal.consistency_weight: auto: the weights tried against 0 (the term off), at the sweeps chosen with it off
  holdout_by_frame: false    # the rounds' and average's choice: true holds back other tiles in each frame (overstates the 4-D solve's gain: docs/reconstruction.md)
  patience: 3                # solver.iterations: auto: the least held-back score up to this many iterations past it without a lower one,
  stop_within_noise: 4.0     # that score within this factor of the held-back noise floor (else the full count; 0: any minimum)
  weight_within_noise: 4.0   # solver.tv_weight: auto: the weight of least held-back score only where that score is within this factor
                             # of the noise floor (else solver.tv_weight's number; 0: always the least score); iterations auto alone on
                             # two orthographic cameras: solver.tv_weight_two_views only beyond it (0: never)
  larger_beyond_noise: true  # beyond weight_within_noise, a least-score weight larger than solver.tv_weight's number is still taken
                             # where it beats that number beyond the standard error (the model's error there favours smaller weights)
  smaller_within_noise: 0.25 # solver.tv_weight fixed (here): within weight_within_noise, this times the weight is solved too and taken where
                             # it beats it beyond the standard error (dense smoke at 10^3 photo-electrons; docs/reconstruction.md; 0: off)
  one_standard_error: false  # solver.tv_weight: auto: true takes the largest weight within one standard error of the least score
projector:
  step_voxels: 1.0           # ray sampling step, voxels
  supersample: 1             # sub-rays per pixel side
  simd: true                 # SIMD kernels (AVX-512/AVX2/SSE4, picked at run time); false: the scalar reference
  pixel_binning: 0           # pixels per side of the blocks one ray stands for (images averaged over b x b blocks);
                             # 0: per camera from the geometry (rays <= 1 voxel apart in the volume; 1 on one-pixel-per-voxel rigs), 1: every pixel
  compare_coarse: false      # true (best): held-back pixels decide between this projector and one ray per pixel at one-voxel steps (with
                             # solver.iterations or tv_weight auto); the finer one only where it predicts them better by more than the standard error
visual_hull:
  enabled: true              # carve voxels that some view sees as background
  threshold_fraction: 0.02   # silhouette: pixel > this fraction of the view's maximum
  dilate_px: 1               # grow silhouettes by this many pixels before carving
  noise_sigmas: 3.0          # views with a noise model (intensity recordings): silhouettes cut from each view smoothed by
                             # 1 px, where above this many sigmas of its noise (docs/reconstruction.md, "The hull on noisy views")
novel_views:                 # projections at angles no camera captured (orthographic rings only)
  enabled: false             # off: on our simulated plume they lowered Avg. Vol. PSNR (docs/BENCHMARKS.md)
  count: 12                  # targets k * 180 / count degrees, captured angles skipped
  weight: 1.0                # times the confidence omega_j = exp(-(d / sigma)^2); 0: their silhouettes only (not in the fit)
  confidence_sigma_deg: 20   # d: angular distance to the nearest captured (or mirrored) view
  carve_hull: true           # the novel views' silhouettes carve the visual hull too
  reprojection_hull: false   # paper 3.1.4: before the 4-D solve, carve each frame's hull with its first volume's renders at the
                             # novel angles, intersected with the interpolated silhouettes (weight 0: masks only; docs/reconstruction.md)
  flow_levels: 8             # optical-flow pyramid levels between neighbouring views
velocity:                    # 3-D TV-L1 flow between consecutive frames (the u-problem; also the temporal u-step)
  enabled: false             # writes velocity/frame_XXXXXX.npy in m/s (needs two frames or more)
  lambda: 30.0               # density consistency against the flow's total variation
  zeta: 0.0                  # divergence penalty; > 0 only for incompressible flows
  still_below: 0.1           # velocity 0 where both frames' density is below this fraction of their peak (0: off)
  project_divergence_free: false  # or: project the flow onto divergence-free fields (one Poisson solve)
  levels: 4                  # pyramid levels (coarse to fine, for motions of several voxels)
  warps: 2                   # re-linearisations per level
  iterations: 20             # TV-L1 iterations per warp
temporal:                    # the 4-D solve over all frames: alternating u-step (flow, the velocity: settings) and x-step
  enabled: true              # needs two frames or more (one frame: off, with a log line)
  method: tomofluid          # tomofluid (PSART-TV + density consistency) | warp_and_project (the Zang et al. baseline: SART + warped neighbours)
  outer_iterations: auto     # u-step + x-step rounds at most; auto: chosen by held-back pixels up to weight_choice.max_rounds (0 switches the 4-D solve off)
  sweeps: auto               # x-step iterations per frame and round; auto: chosen with the rounds by held-back pixels from
                             # weight_choice.sweeps_candidates (photon-limited: 2; noise-free and dense smoke: 10, beyond 2.5 standard errors)
  consistency_weight: 0.001  # delta: L1 pull toward the neighbours warped by the flow, fraction of the density scale (0: off);
                             # auto: chosen with the rounds by held-back pixels from 0 and weight_choice.consistency_candidates, on only
                             # where it beats 0 by more than the standard error (on the family -0.08 to +0.01 dB from this fixed 0.001: docs/reconstruction.md)
  smoothness_weight: 0.0     # beta: L2 pull toward the unwarped neighbours (blurs moving fluid; measured worse, at 300 photo-electrons too, 0: off)
  warp_blend: 0.2            # start each x-step from this much of the warped neighbours' mean
  flow_level: 1              # the u-step's flow solved on the grid halved this many times, then upsampled (0: the full grid; the
                             # written velocity always is): 1 leaves Table 1 within 0.01 dB at a fifth of the flow's time (docs/BENCHMARKS.md)
  order: jacobi              # jacobi (every frame from the last round) | gauss_seidel (frame t-1 as just updated; better on a turning cloud)
  min_relative_change: 1.0e-3  # stop the rounds when the volumes change less than this
  window_frames: 0           # long recordings: solve in windows of this many frames (0: the whole sequence if it fits memory_budget_mb, else the most that fit)
  halo_frames: -1            # frames solved on either side of a window but not kept (-1: outer_iterations + 1, + 1 with frame_average; exact in jacobi order)
  joint_energy: true         # evaluate eq. 11's energy each half-step for report.yaml (a tenth to a quarter of the 4-D solve's time)
  frame_average: auto        # after the rounds, each frame averaged with its neighbours at this weight each (x_t + w x_t-1 + w x_t+1) / (1 + 2w):
                             # the noise of photon-starved frames down, moving fluid blurred; auto: chosen with the rounds by held-back pixels
                             # from 0 and weight_choice.average_candidates (300 photo-electrons: 0.5, +0.29 dB; noise-free: 0); 0: off
memory_budget_mb: 0           # refuse up front above this estimate (MB; 0: what the system has available)
input:                       # only for recordings of quantity `intensity` (transmitted light): tau = -ln((I - D) / (F - D)) per pixel
  dark_level: 0.0            # D, counts with no light (when dark_frame is empty)
  flat_level: 0.0            # F, counts with light and no fluid (required for intensity when flat_field is empty)
  flat_field: ""             # per-pixel F: an image per camera, {camera} = its name, relative to the recording folder (tomofluid synth writes flat_field/{camera}.tiff),
                             # or a recording of flat frames (their mean; their variance gives the noise model: the photon transfer)
  dark_frame: ""             # per-pixel D, likewise (dark_frame/{camera}.tiff, or a recording of dark frames)
  flat_frames: []            # or F from frames of this recording: [first, last], not reconstructed (docs/formats.md)
  dark_frames: []            # D likewise
  min_transmission: 1.0e-4   # floor of (I - D) / (F - D), keeps -ln finite (tau <= 9.2)
  max_transmission: 1.0      # its ceiling (1: tau >= 0; noisy recordings: 1.5, so empty pixels' noise is not clipped into a positive bias)
  saturation_level: 0        # counts at or above which a pixel is saturated (0: the recording's full scale, 2^bit_depth - 1)
  mask_bad_pixels: true      # find saturated, hot (dark frame) and dead (flat field) pixels; never use their values; report them (report.yaml: bad_pixels)
  fill_bad_pixels: true      # true: fit the median of their good neighbours in their place (no free ray for SART to streak along); false: weight 0
  weighting: auto            # data term weighted by 1 / var(tau) per pixel: auto (on for intensity) | on | off
  gain_counts_per_e: 0.0     # noise model var(I - D) = read_noise_counts^2 + gain * (I - D); 0: from recorded flat frames (photon transfer), else estimated from the images
  read_noise_counts: 0.0     # read noise, rms counts (with gain_counts_per_e > 0)
output:
  npy: true                  # density/frame_XXXXXX.npy, float32 (nz, ny, nx)
  vdb: true                  # density/frame_XXXXXX.vdb, grid "density"
  png: true                  # png/ slices and measured-vs-reprojected views
  inputs: false              # inputs/CAMERA/frame_XXXXXX.npy (the optical depth solved on) and inputs/hull/ (the visual hull): for peers on identical input
sequence:                    # how the frames are shared out (docs/reconstruction.md, "Long recordings")
  concurrent_frames: 0       # per-frame solves at once, each on threads/this many threads (0: from the grid size and the threads; 1: one after another)
  unit_frames: 16            # without the 4-D solve: frames committed together (progress/, --resume) and dealt out to MPI ranks
# volume:                    # overrides the rig file's volume
#   min_m: [-0.05, -0.075, -0.05]
#   max_m: [0.05, 0.075, 0.05]
#   voxel_size_m: 0.001
