# Named world ball_behind_robot (SIMULATION): read by the same loader as a user's scenario file.
name: ball_behind_robot
description: 'The ball is behind the start pose: the robot must turn to find it.'
robot: {x: 0.5, y: -0.5, yaw_deg: 0.0}
objects:
- {name: ball, class: sports ball, color: red, x: -2.2, y: 0.4}
- {name: bottle, class: bottle, color: green, x: 3.2, y: -3.0}
- {name: cup, class: cup, color: white, x: -3.4, y: 3.3}
- {name: suitcase, class: suitcase, color: brown, x: 3.6, y: 3.4}
goal: ball
