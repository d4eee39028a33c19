"""Figures, pictures and reports made from a run's population store."""
