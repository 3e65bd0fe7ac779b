"""The scene graph and what is asked of it: spark-dsg files, rooms, queries, labels, built-in worlds.

Knows no plan and no mission; it may use engine.motion's pure geometry (floor heights).
"""
