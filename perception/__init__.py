"""perception: pixels -> facts.

Detections, boxes, poses and commands (``types``), the geometry from a box to a world point,
the Kalman box tracker, the PD servo law and the detector backends. No py_trees, no MuJoCo:
everything here runs the same on a real robot, in a simulator, or in a unit test.
"""
