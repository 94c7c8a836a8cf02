# Best preset: more sweeps at low relaxation, half-voxel ray steps and 2x2 sub-rays per pixel.
preset: best
solver:
  method: sart
  iterations: 100
  relaxation: 0.3
  min_relative_change: 1.0e-5
projector:
  step_voxels: 0.5
  supersample: 2
visual_hull:
  enabled: true
  threshold_fraction: 0.01
  dilate_px: 1
