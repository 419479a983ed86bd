# Dental tooth models (molars, premolars, incisors, 8-25 mm) stacked in a bin; picked from the top down.
name: teeth
action_budget: 15
surface: bin
# A tight box around the target (see suspension.yaml)
heightmap: {size_m: 0.12, resolution_m: 0.002}
# 2 mm heightmap cells need about 2 mm camera pixels: 320x240 at 0.45 m (160x120 leaves holes between teeth)
camera: {width: 320, height: 240}
# threshold: `stablegrasp calibrate-entropy --objects teeth --scenes 20` (alone 0.04-0.07, clutter 0.60-0.78 nats)
# finger_check stays off: on development scenes (seeds 800000-800099) it left grasp success level (50.3% / 44.6%
# without, 50.3% / 49.7% with, seeds 0 / 1) and cost 2-5 points of target success (docs/diagnosis.md, "0.8.15").
entropy: {bins: 32, max_height_m: 0.06, threshold: 0.602}  # just below the least cluttered scene
scene: {layout: bin, min_objects: 20, max_objects: 24, spread_m: 0.06}
# push_height_m: 4 mm, below the top of a tooth lying flat (7-10 mm); at 8 mm pushes passed over them
# (`python -m stablegrasp.world.grasp_check --objects teeth`).
primitive: {grasp_depth_m: 0.008, push_height_m: 0.004, push_length_m: 0.06}
# phase1_steps: phase 1 for 1000 actions, not until the last 50 grasps held 85%: grasp success
# 43.7% -> 45.6% (seed 0) and 29.1% -> 42.5% (seed 1), target success 86.0 -> 91.0% and 78.0 -> 87.5%
# (docs/diagnosis.md, "0.7.0"); ycb and blocks keep the rule, level or lower at both seeds.
learning: {phase1_steps: 1000}
