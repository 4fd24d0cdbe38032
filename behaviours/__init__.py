"""behaviours: py_trees leaves and robot-clock decorators.

Thin by design: leaves read and write the blackboard (keys declared in ``behaviours.keys``)
and call ``perception`` and its pure control laws. They talk to the robot only through the
``robot_api.robot.Robot`` protocol and never import the simulator, so the same leaves run
on a real robot.
"""
