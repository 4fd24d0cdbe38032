# Named world no_ball (SIMULATION): read by the same loader as a user's scenario file.
name: no_ball
description: 'No ball anywhere: the mission must fail (or time out) with the robot stopped.'
robot: {x: 0.0, y: 0.0, yaw_deg: 0.0}
objects:
- {name: bottle, class: bottle, color: green, x: 3.2, y: -3.0}
- {name: cup, class: cup, color: white, x: -3.4, y: 3.3}
- {name: suitcase, class: suitcase, color: brown, x: 3.6, y: 3.4}
goal: null
