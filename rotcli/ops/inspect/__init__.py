"""What a mesh file holds: counts, bounds, and through manifold3d closedness, volume, area and genus."""
