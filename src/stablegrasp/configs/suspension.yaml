# Vehicle suspension parts (cap, shaft, coil spring), 7 closely packed around the target.
name: suspension
action_budget: 10
surface: table
# A tight box: entropy counts every part in it, so neighbours must be pushable out of it within the
# budget (a 0.32 m box kept them in view after any 10 cm push and the gate pushed forever).
heightmap: {size_m: 0.20, resolution_m: 0.0025}
# 2.5 mm heightmap cells need 2 mm camera pixels: 320x240 at 0.45 m
camera: {width: 320, height: 240}
# threshold: `stablegrasp calibrate-entropy --objects suspension --scenes 20` (alone 0.06-0.38, clutter 0.70-1.44 nats)
# finger_check (0.8.14, see blocks.yaml): chosen on development scenes (seeds 800000-800099) with weights trained
# without it: 95.1% / 87.0% of the grasps held the target against 89.1% / 84.7% (seeds 0 / 1).
entropy: {bins: 32, max_height_m: 0.10, threshold: 0.698, finger_check: true}  # threshold: just below the least cluttered scene
scene: {layout: packed, min_objects: 7, max_objects: 7, spread_m: 0.07}
# grasp_depth_m: a spring (40 mm) is held best with the fingertips 25-35 mm below its top, a 15 mm shaft
# with them on the table; push_height_m: 5 mm clears the cap's 3 mm flange and stays below a shaft's axis
# (`python -m stablegrasp.world.grasp_check --objects suspension`).
primitive: {grasp_depth_m: 0.03, push_height_m: 0.005}
# phase1_steps: phase 1 for 1000 actions, not until the last 50 grasps held 85% (which ours' exploration
# on the lone part passed after 50-103 actions): grasp success 76.6% -> 85.7% (seed 0) and 80.7% -> 86.8%
# (seed 1); greedy curves at 1500 and 2000 actions 0.53-0.72 -> 0.77-0.90 (docs/diagnosis.md, "0.7.0").
# centre_error_m: training heightmaps centred off the spring by 2.5 mm a axis (standard deviation), as
# perception's centre is (its radial error on development scenes: median 1.8 mm, 95th percentile
# 6.7 mm): the demo's confirmed successes 11 -> 16 of 20 (README, "0.8.1").
learning: {phase1_steps: 1000, centre_error_m: 0.0025}
