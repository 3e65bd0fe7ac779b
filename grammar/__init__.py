"""The languages of groundplan: RMPL and the operator's commands, parsed and emitted.

Knows nothing of the engine or the console (DESIGN.md: console -> engine -> grammar).
"""
