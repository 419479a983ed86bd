# VPG's toy blocks: its hard test cases and random clutter.
name: blocks
action_budget: 10
surface: table
# A tight box around the target (see suspension.yaml); 3 mm cells need 320x240 camera pixels at 0.45 m
heightmap: {size_m: 0.24, resolution_m: 0.003}
camera: {width: 320, height: 240}
# threshold: `stablegrasp calibrate-entropy --objects blocks --scenes 20` (alone 0.12-0.51, clutter 1.26-1.88 nats)
# finger_check (0.8.14): the gate also pushes where the open fingers cannot reach the target (blocks packed
# at one height, whose entropy is below the threshold). Chosen on development scenes in rows and in clutter
# (seeds 800000-800099, `--set scene.layout=rows`): with weights trained without it 79.7% / 70.8% of the rows
# grasps held the target against 49.8% / 45.4% (seeds 0 / 1), clutter level (docs/diagnosis.md, "0.8.14").
entropy: {bins: 32, max_height_m: 0.10, threshold: 1.261, finger_check: true}  # threshold: just below the least cluttered scene
scene: {layout: clutter, min_objects: 8, max_objects: 10, spread_m: 0.10}
# grasp_depth_m: 40 mm, not the default 20: at 20 the fingertips closed 20 mm below a block's top, above a 50 mm
# cube's centre of mass, and a cube they met corner to corner tipped 3-15 degrees and slipped out (boxed in by
# neighbours it cannot turn square to the pads). Chosen on development scenes (seeds 800000-800099, the shipped weights,
# trained at 20): grasp success 96.2 / 99.0 / 98.0% (clutter), 79.8 / 89.3 / 90.9% (rows), 64.5 / 70.4 / 71.9%
# (covered) at 20 / 30 / 40 mm (docs/diagnosis.md, "0.8.17"). A block lower than 40 mm is grasped at the table.
primitive: {grasp_depth_m: 0.04}
