# The office's robot for building 45 (corpus-building45.session): the scene graph has no agent
# layer, so the robot starts at the graph's first place, P(1) at (3.883, -2.682).
vehicles:
  robot1:
    accel_bounds:
      - [-2, 2]
      - [-2, 2]
    bounding_box: 0.45
    height: 1.0
    name: robot1
    rmpl_vars: "robot1.location"
    start: [3.883, -2.682]
    velocity_bounds:
      - [-2, 2]
      - [-2, 2]
