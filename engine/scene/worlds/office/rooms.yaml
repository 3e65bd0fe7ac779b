# Room classification rules for the office world, read by engine/scene/rooms.py (docs/formats.md,
# "Room rules"). A decision tree: a node tests its `if` conditions (all must hold) and goes to
# `then` or `else`; a leaf names a room type. Conditions:
#   has_any: [class, ...]      the room holds at least one object of one of these classes
#   has_all: [class, ...]      ... of every one of these classes
#   at_least: {class: n}       ... at least n objects of that class
#   min_aspect: x              the room's length over its width is at least x
#   max_density: d             at most d objects per square metre
# Classes are the scene's object classes (labelspace names). Rooms whose file gives a labelled
# type keep it; these rules decide for the others.
tree:
  if: {has_any: [toilet]}
  then: {type: bathroom}
  else:
    if: {has_any: [fridge, sink, stove, microwave]}
    then: {type: kitchen}
    else:
      if: {min_aspect: 3.0, max_density: 0.2}
      then: {type: hallway}
      else:
        if: {has_all: [table], at_least: {chair: 6}}
        then: {type: conference room}
        else:
          if: {has_any: [couch, sofa]}
          then: {type: lobby}
          else:
            if: {has_any: [desk]}
            then: {type: office}
            else: {type: room}
