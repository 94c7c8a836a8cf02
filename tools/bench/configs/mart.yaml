# Baseline "MART": multiplicative ART (the classic of tomographic PIV) inside the visual hull,
# frame by frame; converged by about 20 sweeps on noise-free views (docs/BENCHMARKS.md, "MART in
# our solvers": the same as the rows sart:solver.method=mart,solver.relaxation=1.0,
# solver.iterations=40,solver.min_relative_change=0 there).
preset: mart
solver: {method: mart, iterations: 40, relaxation: 1.0, min_relative_change: 0.0}
visual_hull: {enabled: true}
temporal: {enabled: false}
