# The office world's vehicles, in the thesis' Magellan format (section 6.1.1), plus `height`:
# the agent's height in metres, the H of the obstacle filter (algorithm 3), and `start`: where it
# stands when a mission begins, [x, y] in metres (the lobby).
vehicles:
  robot1:
    accel_bounds:
      - [-2, 2]
      - [-2, 2]
    bounding_box: 0.45
    height: 1.0
    name: robot1
    rmpl_vars: "robot1.location"
    start: [2.5, 15.0]
    velocity_bounds:
      - [-2, 2]
      - [-2, 2]
