"""The Magellan-like executive: dispatch, MPC tracking, monitoring, replanning, and the simulation.

The highest room below the pipeline (engine.mission): it may import every other room.
"""
