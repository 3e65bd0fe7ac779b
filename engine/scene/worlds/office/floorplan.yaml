# The built-in office world: one building of 40 m x 30 m (x east, y north, z up, metres).
# engine/scene/worlds/builder.py turns this into a scene graph the way a mapper would have seen it:
# a triangle mesh (walls with door openings and frames, furniture, a finely tessellated floor and
# ceiling), objects with bounding boxes, places on a free-space grid, rooms, one building.
# Format: docs/formats.md, "World floor plans". Rooms are axis-aligned rectangles
# [x_min, y_min, x_max, y_max]; a door sits on the wall two rooms share (or a room and "outside"),
# centred at `at` along that wall; its `width` is the clear opening (the frames stand beside it),
# at least 1.2 m: the world's 0.9 m robot then passes every door with 15 cm to spare each side, and
# the safe regions on the two sides of a door overlap in a usable intersection (with 1.0 m doors
# the free space left in the doorway was 4 cm wide and no office could be reached by a trajectory). Furniture `at` is the centre of its footprint, relative to the
# room's (x_min, y_min) corner; `size` is [x, y, z] extent; `z` lifts it off the floor.
# With these cells the mesh has about 666,000 faces, about 34,000 of them with a vertex z in
# [0.05, 1.0] (the obstacle filter of the thesis' algorithm 3 for a robot 1.0 m tall).

name: office
building: {name: office, size: [40.0, 30.0]}
walls: {height: 2.7, thickness: 0.15, door_height: 2.1, frame: 0.06}
mesh:
  floor_cell: 0.09    # edge of the floor and ceiling grid squares (two triangles each)
  wall_cell: 0.33     # edge of the wall and furniture grid squares
places: {spacing: 1.0, clearance: 0.5, height: 0.5}   # clearance: at least the robot's radius

rooms:
  - {name: office-1, type: office, rect: [0.0, 0.0, 8.0, 7.0], furnish: office}
  - {name: office-2, type: office, rect: [8.0, 0.0, 16.0, 7.0], furnish: office}
  - {name: office-3, type: office, rect: [16.0, 0.0, 24.0, 7.0], furnish: office}
  - {name: office-4, type: office, rect: [24.0, 0.0, 32.0, 7.0], furnish: office}
  - {name: office-5, type: office, rect: [32.0, 0.0, 40.0, 7.0], furnish: office}
  - {name: hallway-south, type: hallway, rect: [0.0, 7.0, 40.0, 9.5]}
  - {name: lobby, type: lobby, rect: [0.0, 9.5, 8.0, 20.5]}
  - {name: conference-room, type: conference room, rect: [8.0, 9.5, 20.0, 20.5]}
  - {name: kitchen, type: kitchen, rect: [20.0, 9.5, 28.0, 20.5]}
  - {name: bathroom-1, type: bathroom, rect: [28.0, 9.5, 37.5, 15.0], furnish: bathroom}
  - {name: bathroom-2, type: bathroom, rect: [28.0, 15.0, 37.5, 20.5], furnish: bathroom}
  - {name: hallway-east, type: hallway, rect: [37.5, 9.5, 40.0, 20.5]}
  - {name: hallway-north, type: hallway, rect: [0.0, 20.5, 40.0, 23.0]}
  - {name: office-6, type: office, rect: [0.0, 23.0, 8.0, 30.0], furnish: office}
  - {name: office-7, type: office, rect: [8.0, 23.0, 16.0, 30.0], furnish: office}
  - {name: office-8, type: office, rect: [16.0, 23.0, 24.0, 30.0], furnish: office}
  - {name: office-9, type: office, rect: [24.0, 23.0, 32.0, 30.0], furnish: office}
  - {name: office-10, type: office, rect: [32.0, 23.0, 40.0, 30.0], furnish: office}

doors:
  - {rooms: [office-1, hallway-south], at: 4.0, width: 1.2}
  - {rooms: [office-2, hallway-south], at: 12.0, width: 1.2}
  - {rooms: [office-3, hallway-south], at: 20.0, width: 1.2}
  - {rooms: [office-4, hallway-south], at: 28.0, width: 1.2}
  - {rooms: [office-5, hallway-south], at: 36.0, width: 1.2}
  - {rooms: [office-6, hallway-north], at: 4.0, width: 1.2}
  - {rooms: [office-7, hallway-north], at: 12.0, width: 1.2}
  - {rooms: [office-8, hallway-north], at: 20.0, width: 1.2}
  - {rooms: [office-9, hallway-north], at: 28.0, width: 1.2}
  - {rooms: [office-10, hallway-north], at: 36.0, width: 1.2}
  - {rooms: [lobby, hallway-south], at: 4.0, width: 1.8}
  - {rooms: [lobby, hallway-north], at: 4.0, width: 1.8}
  - {rooms: [lobby, outside], at: 15.0, width: 2.0}
  - {rooms: [conference-room, hallway-south], at: 14.0, width: 1.2}
  - {rooms: [kitchen, hallway-north], at: 24.0, width: 1.2}
  - {rooms: [kitchen, hallway-south], at: 24.0, width: 1.2}
  - {rooms: [bathroom-1, hallway-south], at: 33.0, width: 1.2}
  - {rooms: [bathroom-2, hallway-north], at: 33.0, width: 1.2}
  - {rooms: [hallway-east, hallway-south], at: 38.75, width: 2.35}
  - {rooms: [hallway-east, hallway-north], at: 38.75, width: 2.35}

# Furniture sets, shared by rooms of the same shape (`furnish:` above).
sets:
  office:   # 8 m x 7 m; the door is at x = 4 on the south or the north wall, so x in [3, 5] stays free there
    - {class: desk, at: [1.5, 3.5], size: [0.8, 1.6, 0.75]}
    - {class: chair, at: [2.3, 3.5], size: [0.55, 0.55, 1.0]}
    - {class: chair, at: [0.9, 5.3], size: [0.55, 0.55, 0.9]}
    - {class: trashcan, at: [0.5, 1.6], size: [0.35, 0.35, 0.6]}
    - {class: bookshelf, at: [7.7, 3.5], size: [0.4, 1.2, 1.9]}
    - {class: painting, at: [7.9, 5.6], size: [0.04, 1.0, 0.7], z: 1.4}
  bathroom:   # 9.5 m x 5.5 m; the door is at x = 5 on the south or the north wall
    - {class: toilet, at: [0.5, 1.2], size: [0.4, 0.7, 0.8]}
    - {class: toilet, at: [0.5, 4.3], size: [0.4, 0.7, 0.8]}
    - {class: sink, at: [9.2, 1.5], size: [0.5, 0.6, 0.9]}
    - {class: sink, at: [9.2, 4.0], size: [0.5, 0.6, 0.9]}
    - {class: trashcan, at: [8.9, 2.75], size: [0.3, 0.3, 0.5]}

# Furniture placed one by one: room name, then the items (relative to that room's corner).
furniture:
  hallway-south:   # 40 m x 2.5 m
    - {class: plant, at: [2.0, 0.35], size: [0.5, 0.5, 1.2]}
    - {class: plant, at: [16.5, 2.15], size: [0.5, 0.5, 1.2]}
    - {class: plant, at: [30.5, 0.35], size: [0.5, 0.5, 1.2]}
    - {class: trashcan, at: [10.0, 2.25], size: [0.35, 0.35, 0.6]}
    - {class: painting, at: [26.0, 0.1], size: [1.2, 0.04, 0.8], z: 1.4}
  hallway-north:   # 40 m x 2.5 m
    - {class: plant, at: [9.0, 2.15], size: [0.5, 0.5, 1.2]}
    - {class: plant, at: [26.0, 0.35], size: [0.5, 0.5, 1.2]}
    - {class: trashcan, at: [30.0, 2.25], size: [0.35, 0.35, 0.6]}
    - {class: painting, at: [14.0, 2.4], size: [1.2, 0.04, 0.8], z: 1.4}
  hallway-east:    # 2.5 m x 11 m
    - {class: plant, at: [2.15, 5.5], size: [0.5, 0.5, 1.2]}
  lobby:           # 8 m x 11 m; doors at x = 4 on both long walls and at y = 5.5 on the west wall
    - {class: couch, at: [6.5, 3.0], size: [0.9, 2.0, 0.85]}
    - {class: couch, at: [6.5, 7.5], size: [0.9, 2.0, 0.85]}
    - {class: table, at: [5.2, 5.25], size: [0.6, 1.0, 0.45]}
    - {class: plant, at: [0.6, 0.6], size: [0.6, 0.6, 1.5]}
    - {class: plant, at: [7.4, 10.4], size: [0.6, 0.6, 1.5]}
    - {class: desk, at: [2.5, 8.5], size: [1.8, 0.8, 1.05]}
    - {class: chair, at: [2.5, 9.3], size: [0.55, 0.55, 1.0]}
    - {class: painting, at: [7.9, 5.25], size: [0.04, 1.5, 1.0], z: 1.3}
  conference-room: # 12 m x 11 m; door at x = 6 on the south wall
    - {class: table, at: [6.0, 6.0], size: [4.0, 1.6, 0.75]}
    - {class: chair, at: [4.5, 4.8], size: [0.55, 0.55, 1.0]}
    - {class: chair, at: [5.5, 4.8], size: [0.55, 0.55, 1.0]}
    - {class: chair, at: [6.5, 4.8], size: [0.55, 0.55, 1.0]}
    - {class: chair, at: [7.5, 4.8], size: [0.55, 0.55, 1.0]}
    - {class: chair, at: [4.5, 7.2], size: [0.55, 0.55, 1.0]}
    - {class: chair, at: [5.5, 7.2], size: [0.55, 0.55, 1.0]}
    - {class: chair, at: [6.5, 7.2], size: [0.55, 0.55, 1.0]}
    - {class: chair, at: [7.5, 7.2], size: [0.55, 0.55, 1.0]}
    - {class: painting, at: [6.0, 10.9], size: [2.0, 0.04, 1.2], z: 1.2}
    - {class: plant, at: [11.4, 10.4], size: [0.6, 0.6, 1.4]}
    - {class: trashcan, at: [11.5, 0.5], size: [0.35, 0.35, 0.6]}
  kitchen:         # 8 m x 11 m; doors at x = 4 on both long walls
    - {class: fridge, at: [0.45, 9.5], size: [0.75, 0.8, 1.8]}
    - {class: sink, at: [0.35, 7.5], size: [0.6, 0.9, 0.9]}
    - {class: cabinet, at: [0.35, 5.5], size: [0.6, 2.4, 0.9]}
    - {class: table, at: [5.0, 5.5], size: [1.2, 1.2, 0.75]}
    - {class: chair, at: [5.0, 4.6], size: [0.5, 0.5, 0.9]}
    - {class: chair, at: [5.0, 6.4], size: [0.5, 0.5, 0.9]}
    - {class: chair, at: [4.1, 5.5], size: [0.5, 0.5, 0.9]}
    - {class: chair, at: [5.9, 5.5], size: [0.5, 0.5, 0.9]}
    - {class: trashcan, at: [0.35, 3.5], size: [0.4, 0.4, 0.7]}
    - {class: plant, at: [7.6, 10.6], size: [0.5, 0.5, 1.0]}
  office-3:
    - {class: plant, at: [7.6, 0.4], size: [0.45, 0.45, 0.9]}
  office-8:
    - {class: plant, at: [7.6, 6.6], size: [0.45, 0.45, 0.9]}
