# Named world red_among_distractors (SIMULATION): read by the same loader as a user's scenario file.
name: red_among_distractors
description: 'Red, blue and green balls: find the red one and refuse the others.'
robot: {x: -3.0, y: -1.0, yaw_deg: 20.0}
objects:
- {name: blue, class: sports ball, color: blue, x: 0.2, y: -0.6}
- {name: green, class: sports ball, color: green, x: 0.8, y: 1.6}
- {name: red, class: sports ball, color: red, x: 2.4, y: -2.2}
- {name: bottle, class: bottle, color: green, x: 3.2, y: -3.0}
- {name: cup, class: cup, color: white, x: -3.4, y: 3.3}
- {name: suitcase, class: suitcase, color: brown, x: 3.6, y: 3.4}
goal: red
query: red ball
