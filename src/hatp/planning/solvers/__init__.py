"""Solvers behind one interface; :mod:`.registry` maps names to classes."""
