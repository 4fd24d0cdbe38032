"""Looking at a run after the fact: an MCAP recording for Foxglove, a tree replay, a movie (SIMULATION).

Why: when a mission fails, an engineer wants to *see* it: what the camera saw, the boxes
the detector and the VLM drew, where the robot went, which branch of the tree was running
and what the models said. The field's convention is MCAP opened in Foxglove, so a run can
be recorded with the Foxglove SDK's well-known schemas (no plugin needed), its tree printed
again from the file alone (``treehound replay``), and the whole run turned into a video
(``treehound movie``).

Modules: :mod:`.topics` (channel names and schemas, the file's contract),
:mod:`.tree_state` (a tree to JSON and back, for the renderer), :mod:`.recorder` (writes
the file while the runner ticks; it observes and never changes the run), :mod:`.reader`
(reads it back with the ``mcap`` reader), :mod:`.seen_grid` (the seen map as a Foxglove grid
and as a tint, for the file, the movie and ``--save``), :mod:`.replay`, :mod:`.movie`,
:mod:`.command` (the CLI's ``replay`` and ``movie``).
"""

from __future__ import annotations
