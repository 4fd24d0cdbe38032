# smoke: a dozen short episodes for CI: two named scenarios, small generated worlds with
# and without a goal, on the shipped YOLO detector. The VLM profile "realistic" needs the
# realistic simulated VLM; before it lands, run with --vlm-profile default.
name: smoke
description: a dozen short episodes (CI)
worlds:
  - scenario: ball_in_view
    family: named
  - generate:
      seeds: {start: 100, stop: 104}
      arena: [5, 6]
      distractors: [1, 2]
      obstacles: 0
      goal_distance: [1.5, 2.5]
      time_limit_s: 40
    family: small
  - generate:
      seeds: {start: 200, stop: 201}
      arena: 5
      distractors: [1, 2]
      obstacles: 0
      goal: false
      time_limit_s: 25
    family: small_nogoal
seeds: [0]
patterns: [sequential, parallel]
detectors: [yolo-auto]
vlm_profiles: [realistic]
limits: {wall_s: 300, memory_mb: 6144}
