# Named world red_ball_moved (SIMULATION): read by the same loader as a user's scenario file.
name: red_ball_moved
description: red_among_distractors after the red ball was moved across the room (memory is out of date).
robot: {x: -1.0, y: 3.8, yaw_deg: 90.0}
objects:
- {name: blue, class: sports ball, color: blue, x: 0.2, y: -0.6}
- {name: green, class: sports ball, color: green, x: 0.8, y: 1.6}
- {name: red, class: sports ball, color: red, x: -1.8, y: -3.0}
- {name: bottle, class: bottle, color: green, x: 3.2, y: -3.0}
- {name: cup, class: cup, color: white, x: -3.4, y: 3.3}
- {name: suitcase, class: suitcase, color: brown, x: 3.6, y: 3.4}
goal: red
query: red ball
