# SART inside the visual hull with relaxation 1.0: the same SART, closer to convergence.
preset: sart-r1
solver: {method: sart, iterations: 40, relaxation: 1.0, min_relative_change: 1.0e-4}
visual_hull: {enabled: true}
temporal: {enabled: false}
