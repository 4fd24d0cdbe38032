# Named world only_blue_ball (SIMULATION): read by the same loader as a user's scenario file.
name: only_blue_ball
description: 'Asked for the red ball where there is only a blue one: never stop at it.'
robot: {x: -2.0, y: 0.0, yaw_deg: 0.0}
objects:
- {name: blue, class: sports ball, color: blue, x: 1.5, y: 0.8}
- {name: bottle, class: bottle, color: green, x: 3.2, y: -3.0}
- {name: cup, class: cup, color: white, x: -3.4, y: 3.3}
- {name: suitcase, class: suitcase, color: brown, x: 3.6, y: 3.4}
goal: null
query: red ball
time_limit_s: 150.0
