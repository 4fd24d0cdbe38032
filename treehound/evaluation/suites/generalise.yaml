# generalise: the bench suite. 100 generated worlds with the goal and 20 without, every
# pattern and both baselines, the shipped YOLO detector and the realistic simulated VLM.
# World seeds 1000-1119 were never used to tune a constant.
name: generalise
description: 120 generated worlds (100 with the goal) x every pattern, realistic simulated VLM
worlds:
  - generate:
      seeds: {start: 1000, stop: 1100}
      arena: [8, 10]
      distractors: [1, 4]
      obstacles: [0, 2]
      goal_distance: [1.5, 6.0]
      time_limit_s: 180
    family: colour
  - generate:
      seeds: {start: 1100, stop: 1120}
      arena: [8, 10]
      distractors: [1, 4]
      obstacles: [0, 2]
      goal: false
      time_limit_s: 180
    family: colour_nogoal
seeds: [0]
patterns: [sequential, parallel, adaptive, yolo_only, vlm_only]
detectors: [yolo-auto]
vlm_profiles: [realistic]
limits: {wall_s: 900, memory_mb: 6144}
