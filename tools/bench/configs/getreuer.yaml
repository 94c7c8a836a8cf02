# Table-1 baseline "Getreuer": split-Bregman TV inside the visual hull, frame by frame.
preset: getreuer
# One fixed weight on every rig, as in every table (tv_weight_two_views 0: balanced's two-camera
# weight is not inherited).
solver: {method: split_bregman_tv, iterations: 30, tv_weight: 0.002, tv_weight_two_views: 0, bregman_penalty: 0.01, bregman_cg_iterations: 3, min_relative_change: 0.0}
visual_hull: {enabled: true}
temporal: {enabled: false}
