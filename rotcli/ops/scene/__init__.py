"""Mesh files as world-space triangle meshes (trimesh and plain OBJ readers), and pivot points from them."""
