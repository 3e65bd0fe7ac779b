"""All reasoning: domains, scene graphs, planning, the executive's model.

No terminal I/O and no console imports; engine.session is the console's one door in.
"""
