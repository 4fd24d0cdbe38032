"""perception: pixels -> facts.

Detections, boxes, poses and commands (``types``), the geometry from a box to a world point,
the Kalman box tracker, the PD servo law and the detector backends at the top level; three
wings by concept: the vision-language model client (``vlm``), the language model tool-call
client (``llm``) and the chat-server transport both clients share (``chat``); and the
spatial memory (``memory``). No py_trees, no MuJoCo: everything here runs the same on a
real robot, in a simulator, or in a unit test.
"""
