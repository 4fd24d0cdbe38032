"""sim: the MuJoCo world treehound missions are tested in.

Everything in this package is SIMULATION: the scene builder, ``SimRobot`` (a velocity-
controlled base with a forward RGB-D camera), the ground-truth detector, the scenarios, the
tick runner and the ``treehound`` command line. Rendering is headless (EGL by default).
"""

import os

# Headless by default; a user with a display may still set MUJOCO_GL=glfw before importing.
os.environ.setdefault("MUJOCO_GL", "egl")
