# The MuJoCo world served as a ROS 2 robot by `treehound sim-robot` (SIMULATION): exactly the
# topics it publishes and obeys, so `treehound run --robot ros2 --robot-config sim` rehearses a
# deployment on one machine. Schema, field by field: docs/robot_config.md.
name: sim

camera:
  topic: /camera/image_raw/compressed       # JPEG sensor_msgs/CompressedImage
  encoding: compressed
  info_topic: /camera/camera_info
  depth_topic: /camera/depth/image_raw      # 32FC1 metres along the optical axis
  frame_rate_hz: 15.0                       # sim-robot's default --camera-hz

mount:
  source: tf_static
  base_frame: base_link
  camera_frame: camera_optical_frame

odometry_topic: /odom

command:
  topic: /cmd_vel
  rate_hz: 10.0

clock:
  source: clock                             # sim time, at --real-time-factor
  topic: /clock

limits:                                     # the simulated base's own limits (sim.robot.BaseLimits)
  max_vx: 1.0
  max_wz: 2.0
