"""Scene operations: applying rotations, checks, rendering and image comparison."""
