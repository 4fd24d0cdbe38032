# hard: the worlds the constants were not made for: far goals, small goals, goals hidden
# behind a crate, crowded rooms, goals by a wall, and the layouts a fixed ring of vantage
# points misses (a goal behind a crate, against a wall behind a crate, behind two crates, in
# a corner, in the other room of two). One family each, 10 worlds each, so the report shows
# which one hurts. Every world is valid by construction: the goal can be reached and is in
# sight from some pose the robot can reach (sim/scenarios/generated.py).
#
# Time limits (the mission's budget is 0.9 of them): a 360-degree look takes 10.5 s at the
# 0.6 rad/s scan rate and a 3 m leg 7.5 s at 0.4 m/s, so looking round a 9 x 9 m room from
# about six places costs ~110 s, and approaching and verifying the goal ~30-40 s more: 180 s
# (a 162 s budget) where the goal is in sight from much of the room, 210 s where only a
# narrow sector sees it (along its wall, past the open side of two crates), 240 s where the
# robot must look round one room, find the doorway and look round the other.
name: hard
description: far, small, occluded, crowded and near-wall goals; behind one or two crates, against a wall, in a corner, in the other room
worlds:
  - generate:
      seeds: {start: 2000, stop: 2010}
      arena: [11, 12]
      distractors: [1, 3]
      obstacles: [0, 1]
      goal_distance: [7.0, 9.5]
      time_limit_s: 240
    family: far
  - generate:
      seeds: {start: 2100, stop: 2110}
      arena: [8, 10]
      distractors: [1, 3]
      goal_size: [0.5, 0.7]
      goal_distance: [2.5, 6.0]
    family: small
  - generate:
      seeds: {start: 2200, stop: 2210}
      arena: [8, 10]
      distractors: [1, 3]
      obstacles: [1, 2]
      occluded: 1.0
      goal_distance: [3.0, 6.0]
    family: occluded
  - generate:
      seeds: {start: 2300, stop: 2310}
      arena: [8, 9]
      distractors: [7, 10]
      distractor_kinds: [ball, ball, bottle, cup, suitcase]
      obstacles: [1, 3]
      goal_distance: [2.0, 5.5]
    family: crowded
  - generate:
      seeds: {start: 2400, stop: 2410}
      arena: [8, 10]
      distractors: [1, 3]
      near_wall: 1.0
    family: near_wall
  # The goal in the open behind a crate close to it: hidden from the start, in sight once the
  # robot goes round the crate.
  - generate:
      seeds: {start: 2500, stop: 2510}
      layout: behind_crate
      arena: [8, 10]
      distractors: [1, 3]
      obstacles: [0, 1]
      goal_distance: [3.0, 6.0]
      time_limit_s: 180
    family: behind_crate
  # The issue's world: the goal 0.3-0.5 m from a wall with a crate between it and the start;
  # only poses along the wall see it.
  - generate:
      seeds: {start: 2600, stop: 2610}
      layout: against_wall
      arena: [8, 10]
      distractors: [1, 3]
      obstacles: [0, 1]
      goal_distance: [2.5, 5.5]
      time_limit_s: 210
    family: against_wall
  - generate:
      seeds: {start: 2700, stop: 2710}
      layout: behind_two_crates
      arena: [8, 10]
      distractors: [1, 3]
      obstacles: [0, 1]
      goal_distance: [3.0, 6.0]
      time_limit_s: 210
    family: behind_two_crates
  - generate:
      seeds: {start: 2800, stop: 2810}
      layout: corner
      arena: [8, 10]
      distractors: [1, 3]
      obstacles: [0, 1]
      goal_distance: [3.0, 7.0]
      time_limit_s: 180
    family: corner
  - generate:
      seeds: {start: 2900, stop: 2910}
      layout: two_room
      arena: [9, 10]
      distractors: [1, 3]
      obstacles: [0, 1]
      time_limit_s: 240
    family: two_room
seeds: [0]
patterns: [sequential, parallel, adaptive, vlm_only]
detectors: [yolo-auto]
vlm_profiles: [realistic]
limits: {wall_s: 900, memory_mb: 6144}
