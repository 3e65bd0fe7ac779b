"""Algorithms 1-3 of the thesis: verify a mission, ground it in the scene, build the executive's model.

Reads the planning domain and the scene graph, writes RMPL as AST; plans and executes nothing.
"""
