# Table-1 baseline: SART inside the visual hull, frame by frame (the former balanced preset).
preset: sart
solver: {method: sart, iterations: 40, relaxation: 0.5, min_relative_change: 1.0e-4}
visual_hull: {enabled: true}
temporal: {enabled: false}
