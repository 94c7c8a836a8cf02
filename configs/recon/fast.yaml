# Fast preset: fewer SART sweeps, a coarser ray step and an early stop, frame by frame (no 4-D
# solve). For previews. Keys not set here keep the values of balanced.yaml.
preset: fast
solver:
  method: sart
  iterations: 10
  relaxation: 0.8
  min_relative_change: 1.0e-3
projector:
  step_voxels: 1.5
visual_hull:
  enabled: true
  threshold_fraction: 0.02
  dilate_px: 1
temporal:
  enabled: false
