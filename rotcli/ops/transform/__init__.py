"""Rotating files (apply) and proving the result by reading it back independently (check)."""
