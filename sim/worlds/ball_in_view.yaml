# Named world ball_in_view (SIMULATION): read by the same loader as a user's scenario file.
name: ball_in_view
description: 'A red ball 3 m ahead, slightly left: detect and approach, no search.'
robot: {x: -2.0, y: 0.0, yaw_deg: 0.0}
objects:
- {name: ball, class: sports ball, color: red, x: 1.0, y: 0.6}
- {name: bottle, class: bottle, color: green, x: 3.2, y: -3.0}
- {name: cup, class: cup, color: white, x: -3.4, y: 3.3}
- {name: suitcase, class: suitcase, color: brown, x: 3.6, y: 3.4}
goal: ball
