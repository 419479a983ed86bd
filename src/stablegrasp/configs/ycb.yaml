# YCB objects a 2F-85 can grasp, 6 to 10 in clutter around the target.
name: ycb
action_budget: 10
surface: table
# A tight box around the target (see suspension.yaml); 3 mm cells need 320x240 camera pixels at 0.45 m
heightmap: {size_m: 0.24, resolution_m: 0.003}
camera: {width: 320, height: 240}
# threshold: `stablegrasp calibrate-entropy --objects ycb --scenes 20` (alone 0.17-0.58, clutter 1.39-2.14 nats)
entropy: {bins: 32, max_height_m: 0.20, threshold: 1.389}  # just below the least cluttered scene
scene: {layout: clutter, min_objects: 6, max_objects: 10, spread_m: 0.12}
