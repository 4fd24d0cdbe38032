# A generic RGB-D base: a colour camera with a registered depth image, odometry, /cmd_vel, and
# the camera's transform on /tf_static (as a robot_state_publisher or a camera driver publishes it).
# Schema, field by field: docs/robot_config.md.
name: generic

camera:
  topic: /camera/color/image_raw            # sensor_msgs/Image, rgb8 or bgr8
  encoding: raw
  info_topic: /camera/color/camera_info     # sensor_msgs/CameraInfo of the colour camera
  # sensor_msgs/Image, 32FC1 metres or 16UC1 millimetres, registered to the colour image (same
  # size and intrinsics); for a RealSense that is /camera/aligned_depth_to_color/image_raw.
  depth_topic: /camera/depth/image_raw
  frame_rate_hz: 30.0

mount:
  source: tf_static                         # base_frame -> camera_frame, read once at startup
  base_frame: base_link
  camera_frame: camera_color_optical_frame

odometry_topic: /odom

command:
  topic: /cmd_vel
  rate_hz: 20.0

clock:
  source: clock                             # rosgraph_msgs/Clock (use_sim_time); a robot without
  topic: /clock                             # /clock uses "source: stamps" and no topic

limits:
  max_vx: 0.5
  max_wz: 1.5
