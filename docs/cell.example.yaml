# Settings of one real cell: UR5/UR5e + Robotiq 2F-85 (URCap) + wrist RealSense.
# Copy next to your data as cell.yaml and edit. Keys left out take the defaults of
# src/stablegrasp/hardware/cell_config.py; unknown keys are errors.
# Poses are [x, y, z, roll, pitch, yaw]: metres, radians (extrinsic x-y-z).
# World frame = the simulated cell's: origin at the centre of the work surface, z up.

objects: suspension            # object set whose heightmap, entropy and primitive settings apply
hand_eye_file: hand_eye.yaml   # written by `stablegrasp real calibrate` (relative to this file)
appearance_dir: appearance     # the empty cell and the class colours, written by `stablegrasp real teach`
surface_z_m: 0.0               # world height of the surface heights are measured from
surface_xy_m: []               # [x_min, x_max, y_min, y_max] of a bin's floor inside its walls; [] = a table

robot:
  ip: 192.168.1.10
  model: ur5e                  # ur5 (CB3: frequency_hz 125) or ur5e (500)
  frequency_hz: 500
  # world_T_base of the controller's *base* frame (the pendant's Base feature). ROS/URDF's base_link
  # is this frame turned half a turn about z.
  base_pose: [0.0, -0.5, 0.0, 0.0, 0.0, 0.0]
  tcp_pose: [0.0, 0.0, 0.174, 0.0, 0.0, 0.0]    # flange_T_tcp: midway between the 2F-85 fingertips
  joint_speed: 0.6             # rad/s      (controller maximum 3.14)
  joint_acceleration: 1.0      # rad/s^2
  linear_speed: 0.15           # m/s
  linear_acceleration: 0.5     # m/s^2
  joint_lower: [-6.283, -3.3, -3.1, -6.283, -6.283, -6.283]
  joint_upper: [6.283, 0.15, 3.1, 6.283, 6.283, 6.283]
  workspace_min: [-0.35, -0.35, 0.0]   # world box the TCP must stay inside, on every motion
  workspace_max: [0.35, 0.35, 0.6]
  home_joints: [-1.571, -1.571, 1.571, -1.571, -1.571, 0.0]
  place_pose: [0.25, 0.25, 0.2, 3.1416, 0.0, 0.0]  # world_T_tcp above the drop zone

gripper:
  host: ""                     # empty: the robot's IP (the URCap serves port 63352 on the controller)
  port: 63352
  speed: 128                   # 0..255
  force: 64                    # 0..255
  timeout_s: 5.0
  stroke_m: 0.085
  open_position: 0             # register values of open and empty-closed fingers
  closed_position: 227

camera:
  serial: ""                   # empty: the only connected RealSense
  width: 640                   # depth stream
  height: 480
  color_width: 640             # colour stream (L515: 960x540 or larger)
  color_height: 480
  fps: 30
  align_to: color              # color: depth in colour pixels; depth: depth stream + infrared 1
  timeout_ms: 5000
  warmup_frames: 10
  spatial: true
  spatial_magnitude: 2
  spatial_alpha: 0.5
  spatial_delta: 20.0
  temporal: true
  temporal_alpha: 0.4
  temporal_delta: 20.0
  hole_filling: false
  hole_filling_mode: 1
  max_depth_m: 2.0

calibration:
  poses_file: calibration_poses.yaml   # YAML list of joint configurations (6 radians each)
  min_views: 8
  board:
    squares_x: 7
    squares_y: 5
    square_m: 0.035
    marker_m: 0.026
    dictionary: DICT_5X5_100
