"""The robot as a mission sees it: the ``Robot`` protocol and the velocity mux in front of it.

Why a room of its own: the leaves (``behaviours``) talk to a robot, and every robot
(``sim``'s MuJoCo robot, a ROS 2 robot) is one. Neither may import the other, so the
contract they share, and the one safety layer every command passes through, sit on a floor
below both: ``behaviours -> robot_api -> perception``.
"""
