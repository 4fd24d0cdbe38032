"""sim: the MuJoCo world treehound missions are tested in.

Everything in this package is SIMULATION: the scene builder, ``SimRobot`` (a velocity-
controlled base with a forward RGB-D camera), the scenarios and generated worlds, the sim
sensors (ground-truth detector, simulated VLM and LLM), one episode in the MuJoCo world, and
the detector's dataset generator and trainer. The application that runs it (the ``treehound``
command line, eval, recording) lives in ``treehound``. Rendering is headless (EGL by default).
"""

import os

# Headless by default; a user with a display may still set MUJOCO_GL=glfw before importing.
os.environ.setdefault("MUJOCO_GL", "egl")
