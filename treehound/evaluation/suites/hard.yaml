# hard: the worlds the constants were not made for: far goals, small goals, goals hidden
# behind a crate, crowded rooms, goals by a wall. One family each, so the report shows
# which one hurts.
name: hard
description: far, small, occluded, crowded and near-wall goals
worlds:
  - generate:
      seeds: {start: 2000, stop: 2020}
      arena: [11, 12]
      distractors: [1, 3]
      obstacles: [0, 1]
      goal_distance: [7.0, 9.5]
      time_limit_s: 240
    family: far
  - generate:
      seeds: {start: 2100, stop: 2120}
      arena: [8, 10]
      distractors: [1, 3]
      goal_size: [0.5, 0.7]
      goal_distance: [2.5, 6.0]
    family: small
  - generate:
      seeds: {start: 2200, stop: 2220}
      arena: [8, 10]
      distractors: [1, 3]
      obstacles: [1, 2]
      occluded: 1.0
      goal_distance: [3.0, 6.0]
    family: occluded
  - generate:
      seeds: {start: 2300, stop: 2320}
      arena: [8, 9]
      distractors: [7, 10]
      distractor_kinds: [ball, ball, bottle, cup, suitcase]
      obstacles: [1, 3]
      goal_distance: [2.0, 5.5]
    family: crowded
  - generate:
      seeds: {start: 2400, stop: 2420}
      arena: [8, 10]
      distractors: [1, 3]
      near_wall: 1.0
    family: near_wall
seeds: [0]
patterns: [sequential, parallel, adaptive]
detectors: [yolo-auto]
vlm_profiles: [realistic]
limits: {wall_s: 900, memory_mb: 6144}
