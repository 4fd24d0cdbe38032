# Named world extinguisher_in_room (SIMULATION): read by the same loader as a user's scenario file.
name: extinguisher_in_room
description: 'A red fire extinguisher (no detector class) by the far wall, an orange traffic cone and the usual
  distractors: only a VLM can find it.'
robot: {x: -2.5, y: -0.5, yaw_deg: 10.0}
objects:
- {name: extinguisher, class: fire extinguisher, color: red, x: 2.2, y: 0.9}
- {name: cone, class: traffic cone, color: orange, x: 0.8, y: -2.6}
- {name: bottle, class: bottle, color: green, x: 3.2, y: -3.0}
- {name: cup, class: cup, color: white, x: -3.4, y: 3.3}
- {name: suitcase, class: suitcase, color: brown, x: 3.6, y: 3.4}
goal: extinguisher
query: red fire extinguisher
