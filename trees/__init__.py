"""trees: composition.

Subtree factories (``search``, ``approach``), the missions built from them, the loader that
builds a tree from ``"module:function"`` or ``"file.py:function"``, and the text renderer.
Trees are robot-agnostic: nothing here imports the simulator.
"""
