"""The real cell behind the same interfaces as the simulator: UR arm (ur-rtde), Robotiq 2F-85 (URCap
socket), wrist RealSense (pyrealsense2), hand-eye calibration, the wrist camera's views and
heightmaps (``wrist_view``) and the cell's settings. The task planner drives them through
:class:`stablegrasp.task.real_workcell.RealWorkcell`.

The device SDKs (the optional extra ``stablegrasp[real]``) are imported only when a device is opened.
See docs/real-cell.md.
"""
