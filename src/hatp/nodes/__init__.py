"""Nodes of a cell on the bus: the central node (events out, gestures and commands in)."""
