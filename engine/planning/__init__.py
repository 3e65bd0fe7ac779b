"""Kirk: RMPL domains, temporal plan networks, STN/STNU, causal links and threats, the planner.

The lowest room of the engine: it imports only grammar. Knows no scene graph, no geometry, no
vehicle; a plan's numbers come in as bounds and go out as a QSP or a Conflict.
"""
