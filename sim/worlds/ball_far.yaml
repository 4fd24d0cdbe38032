# Named world ball_far (SIMULATION): read by the same loader as a user's scenario file.
name: ball_far
description: The ball is 6.5 m away across the arena.
robot: {x: -3.8, y: -1.0, yaw_deg: 10.0}
objects:
- {name: ball, class: sports ball, color: red, x: 2.6, y: 0.2}
- {name: bottle, class: bottle, color: green, x: 3.2, y: -3.0}
- {name: cup, class: cup, color: white, x: -3.4, y: 3.3}
- {name: suitcase, class: suitcase, color: brown, x: 3.6, y: 3.4}
goal: ball
