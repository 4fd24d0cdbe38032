"""Exploration from what the robot has seen: the seen map and the choice of the next view.

Why a wing of its own: searching a room the robot has no map of is a concept apart from
detection, tracking and control. It turns camera frames into a 2-D grid of free, occupied
and *seen* cells (:mod:`~perception.exploration.view_scan`,
:mod:`~perception.exploration.seen_map`), and the grid into the next place to look from and
the way there (:mod:`~perception.exploration.next_view`). It needs no arena size, no list of
places and nothing only a simulator knows: frames with a camera pose are enough.
"""

from perception.exploration.next_view import ExplorePlan, ViewGoal, choose_next_view
from perception.exploration.seen_map import SeenMap
from perception.exploration.view_scan import ViewScan, view_scan

__all__ = ["ExplorePlan", "SeenMap", "ViewGoal", "ViewScan", "choose_next_view", "view_scan"]
