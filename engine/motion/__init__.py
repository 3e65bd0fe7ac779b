"""Geometry a vehicle moves in: obstacles in 2D, IRIS safe regions, trajectories, MPC, vehicles.

Imports only engine.files and engine.planning's exact values; knows no scene graph and no mission:
inputs are numpy arrays, shapely polygons and Vehicle records.
"""
