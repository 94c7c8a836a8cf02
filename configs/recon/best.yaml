# Best preset: the full TomoFluid solve with a finer projector (half-voxel ray steps and 2x2
# sub-rays per pixel) where held-back pixels say its volume predicts them better (both volumes
# through the finer projector, each after the rounds chosen with it), up to three rounds of the
# 4-D solve of 15 or 2 sweeps each (as the held-back pixels favour, as in balanced) and the
# finer flow. Keys not set here keep the values of balanced.yaml. Up to 30 split-Bregman
# iterations, chosen from the data as in balanced (50 had lost volume accuracy, measured before
# split Bregman converged; docs/BENCHMARKS.md, the presets): at 300 photo-electrons it stops at
# 5, +1.33 / +0.72 dB Avg. Proj. / Avg. Vol. over a fixed 30 (docs/BENCHMARKS.md, "When to stop,
# near the noise floor").
preset: best
solver:
  method: split_bregman_tv
  iterations: auto
  relaxation: 1.0
  min_relative_change: 1.0e-5
  tv_weight: auto            # chosen by held-back pixels where their score is near the noise (weight_choice.weight_within_noise); else 0.002
                             # (two cameras: 0.008, below), or a larger weight that beats it there beyond the standard error
                             # (weight_choice.larger_beyond_noise)
  tv_weight_two_views: 0.008 # a rig of two orthographic cameras: the fallback above (the fewer the views, the more the prior must fill: dense smoke,
                             # two views, the truth's best 0.008-0.016, where the held-back tiles keep the fallback; docs/reconstruction.md)
weight_choice:
  max_rounds: 3              # temporal.outer_iterations: auto chooses 0 to 3 rounds
  sweeps_candidates: [15, 2] # temporal.sweeps: auto: 15 sweeps a round unless 2 beat them by more than the standard error
projector:
  step_voxels: 0.5
  supersample: 2
  simd: true                 # SIMD kernels (AVX-512/AVX2/SSE4, picked at run time); false: the scalar reference
  compare_coarse: true       # the finer projector only where held-back pixels favour its end state after the rounds
                             # (300 photo-electrons, two views and the perspective rig at 10^3: the coarse one; docs/reconstruction.md)
visual_hull:
  enabled: true
  threshold_fraction: 0.02   # as balanced (0.01 lost 0.15 / 0.04 dB at 10^4 photo-electrons; docs/BENCHMARKS.md, "Which of best's parts")
  dilate_px: 1
velocity:
  levels: 4
  warps: 3
  iterations: 30
temporal:
  enabled: true
  method: tomofluid
  outer_iterations: auto     # chosen by held-back pixels, up to weight_choice.max_rounds (docs/reconstruction.md)
  sweeps: auto               # chosen with the rounds from weight_choice.sweeps_candidates, as balanced
  consistency_weight: 0.001
  warp_blend: 0.2
  flow_level: 0              # the u-step's flow on the full grid
  frame_average: auto        # as balanced: chosen with the rounds by held-back pixels
