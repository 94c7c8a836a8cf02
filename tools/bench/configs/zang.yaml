# Table-1 baseline "Zang": warp-and-project, SART inside the visual hull plus temporal warping
# with the estimated flow (same flow settings and rounds as the balanced preset).
preset: zang
solver: {method: sart, iterations: 40, relaxation: 0.5, min_relative_change: 1.0e-4}
visual_hull: {enabled: true}
velocity: {levels: 4, warps: 2, iterations: 20}
temporal: {enabled: true, method: warp_and_project, outer_iterations: 2, sweeps: 10, warp_blend: 0.5}
