# YCB objects a 2F-85 can grasp, 6 to 10 in clutter around the target.
name: ycb
action_budget: 10
surface: table
# A tight box around the target (see suspension.yaml); 3 mm cells need 320x240 camera pixels at 0.45 m
heightmap: {size_m: 0.24, resolution_m: 0.003}
camera: {width: 320, height: 240}
# threshold: `stablegrasp calibrate-entropy --objects ycb --scenes 20` (alone 0.17-0.58, clutter 1.39-2.14 nats)
# proposed 1.389, just below the least cluttered scene: trained with it, ours pushed in more than half its
# actions and its grasps held 85.8% / 87.3% (seeds 0 / 1). 0.8.9: 2.2, above almost every clutter scene,
# chosen on development scenes (seeds 800000-800199: 92.2% against 84.0% with 1.389's weights); trained
# with it, 94.3% / 89.7% on the evaluation scenes (README, "0.8.9"). YCB parts can mostly be grasped as they lie.
# finger_check stays off: on development scenes (seeds 800000-800099) it pushed in a third of the actions and
# cost 3-5 points of target success (docs/diagnosis.md, "0.8.15").
entropy: {bins: 32, max_height_m: 0.20, threshold: 2.2}
scene: {layout: clutter, min_objects: 6, max_objects: 10, spread_m: 0.12}
# centre_error_m: training heightmaps centred off the target by 2.5 mm a axis, as perception's centre is
# (see suspension.yaml): evaluation level (98.5% / 83.1% against 100% / 84.0%), the demo's confirmed
# successes 17 -> 19 of 20 with 0.8.2's tracker and no neighbour claimed (README, "0.8.2").
learning: {centre_error_m: 0.0025}
