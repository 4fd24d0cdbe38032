"""treehound: the application above the robots.

The ``treehound`` command line, evaluation over suites of worlds (a process pool or Ray),
recording, replay and movies of runs, and the commander's front end (``treehound ask``).
It is the only room that knows every other: it joins a mission (``trees``) to a robot
(``sim``'s MuJoCo world today, a ROS 2 robot beside it) and says what happened.
"""

import os

# Headless by default (recording and movies load MuJoCo); a user with a display may still
# set MUJOCO_GL=glfw before importing.
os.environ.setdefault("MUJOCO_GL", "egl")
