# The lab's Pupper: a small quadruped with one camera (no depth), YOLO on its onboard
# accelerator, and its own cmd_vel_mux (/teleop_cmd_vel > /llm_cmd_vel > /person_following_cmd_vel,
# a source dropped after 500 ms of silence, the winner published on /cmd_vel).
# Schema, field by field: docs/robot_config.md.
name: pupper
# domain_id left out: ROS_DOMAIN_ID of the shell that starts the mission, else 0; the robot's
# nodes must use the same domain.

camera:
  topic: /camera/image_raw/compressed       # sensor_msgs/CompressedImage, JPEG, 1400x1050
  encoding: compressed
  # Fixed, nominal intrinsics: 1400x1050 with about 66 degrees of horizontal field of view (a
  # Raspberry Pi Camera Module 3's standard lens). Replace them with your own calibration
  # (ros2 run camera_calibration cameracalibrator). They are given here rather than read from a
  # camera_info topic because an uncalibrated camera driver publishes a CameraInfo whose K is
  # all zeros, which would put every box at infinity.
  intrinsics: {fx: 1078.0, fy: 1078.0, cx: 700.0, cy: 525.0, width: 1400, height: 1050}
  # No depth_topic: monocular. Ranges come from a box's bottom edge on the ground plane (the
  # mount's height and pitch below) or the object's known size; clearance is unavailable and
  # the forward speed is capped at limits.monocular_max_vx.
  frame_rate_hz: 10.0                       # expected; the stale check allows two frame periods at least

mount:
  source: fixed
  # Nominal: the lens 12 cm ahead of the body's centre, 16 cm above the floor, level and
  # looking forward. Measure yours: z is the lens's height above the floor (the ground plane
  # ranges from it), and a positive pitch (rpy[1], radians) looks down.
  xyz: [0.12, 0.0, 0.16]
  rpy: [0.0, 0.0, 0.0]
  base_frame: base_link
  camera_frame: camera_optical_frame

# nav_msgs/Odometry. This name must match the topic the robot's own odometry is published on
# (ros2 topic list on the robot); /odom is the common choice.
odometry_topic: /odom

command:
  topic: /llm_cmd_vel                       # our source of the robot's mux, and the only one we publish on
  rate_hz: 10.0                             # continuously: the mux drops a source after 500 ms of silence
  stamped: false                            # geometry_msgs/Twist

# The mux's other inputs and its output: the mission never publishes on them.
forbidden_topics: [/cmd_vel, /teleop_cmd_vel, /person_following_cmd_vel]

clock:
  source: stamps                            # no /clock on the robot: the messages' header stamps

timeouts:
  camera_stale_s: 0.5
  odometry_stale_s: 0.5
  startup_s: 15.0
  clock_jump_back_s: 0.05

limits:                                     # modest, for a small quadruped indoors
  max_vx: 0.3
  max_wz: 1.0
  monocular_max_vx: 0.2

detections:
  topic: /detections                        # vision_msgs/Detection2DArray from the accelerator's YOLO
  max_age_s: 0.3
  # labels left out: the class_id strings are used as labels as published. Give the model's
  # class names here (in class id order) if it publishes numeric ids ("0", "32").
  # image_size left out: the boxes are in the camera's 1400x1050 pixels. Give [width, height]
  # if the accelerator publishes them in its network's input size instead.
