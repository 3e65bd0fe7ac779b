# The office world's words (docs/formats.md, "Labels"): how its classes and room types are shown,
# and the words an operator may use for them. Queries, missions and messages all read these.
display:
  trashcan: trash can
  conference room: conference room
synonyms:
  trash: trashcan
  trash can: trashcan
  bin: trashcan
  wastebasket: trashcan
  garbage can: trashcan
  plant pot: plant
  potted plant: plant
  houseplant: plant
  picture: painting
  artwork: painting
  seat: chair
  sofa: couch
  bookcase: bookshelf
  refrigerator: fridge
  corridor: hallway
  office room: office
