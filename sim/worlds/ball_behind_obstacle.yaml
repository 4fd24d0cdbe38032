# Named world ball_behind_obstacle (SIMULATION): read by the same loader as a user's scenario file.
name: ball_behind_obstacle
description: A crate hides the ball from every heading at the start; another vantage point sees it.
robot: {x: -3.0, y: 0.0, yaw_deg: 0.0}
objects:
- {name: ball, class: sports ball, color: red, x: 1.1, y: 0.0}
- {name: bottle, class: bottle, color: green, x: 3.2, y: -3.0}
- {name: cup, class: cup, color: white, x: -3.4, y: 3.3}
- {name: suitcase, class: suitcase, color: brown, x: 3.6, y: 3.4}
obstacles:
- name: crate
  x: 0.0
  y: 0.0
  size: [1.0, 2.0, 1.0]
goal: ball
