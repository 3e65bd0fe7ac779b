"""The operator's faces: the command line now, the REPL, TUI and replay later.

Parses what the operator types, calls engine.session.Session, renders what it returns.
"""
