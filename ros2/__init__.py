"""A ROS 2 robot over DDS."""
