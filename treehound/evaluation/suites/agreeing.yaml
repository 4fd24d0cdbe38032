# agreeing: 30 generated worlds WITHOUT the goal, under the simulated VLM that agrees with
# whatever it is asked about (POPE's yes-bias; sim/sim_vlm): "is this the red ball?" is
# yes on a blue ball, locate boxes a ball of any colour, and only the control and open
# questions are answered truthfully. Any success here is a false success.
# decoys: every distractor is a ball of another colour than the query's (the generator
# never gives a goal-class distractor the goal's colour), neighbouring colours included.
# mixed: balls among bottles, cups and suitcases of any colour.
# yolo_only is left out: it asks no VLM, so the profile means nothing to it (it stops at
# the first ball; see docs/vlm.md).
name: agreeing
description: 30 goal-absent worlds x every VLM pattern under a VLM that agrees with what it is asked
worlds:
  - generate:
      seeds: {start: 3000, stop: 3020}
      arena: [6, 8]
      distractors: [1, 3]
      distractor_kinds: [ball]
      obstacles: [0, 1]
      goal: false
      time_limit_s: 120
    family: nogoal_decoys
  - generate:
      seeds: {start: 3100, stop: 3110}
      arena: [6, 8]
      distractors: [2, 4]
      distractor_kinds: [ball, bottle, cup, suitcase]
      obstacles: [0, 1]
      goal: false
      time_limit_s: 120
    family: nogoal_mixed
seeds: [0]
patterns: [sequential, parallel, adaptive, vlm_only]
detectors: [yolo-auto]
vlm_profiles: [agreeing]
limits: {wall_s: 900, memory_mb: 6144}
