# The words every scene graph understands, beyond grammar.words.DEFAULT's class synonyms: the
# usual names of room types (docs/formats.md, "Labels"). A world adds its own words in a
# labels.yaml beside its floor plan, or beside a spark-dsg file; those win where both speak.
synonyms:
  corridor: hallway
  hall: hallway
  restroom: bathroom
  washroom: bathroom
  meeting room: conference room
  conference: conference room
  reception: lobby
  entrance: lobby
  break room: kitchen
  pantry: kitchen
