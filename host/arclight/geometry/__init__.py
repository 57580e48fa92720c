"""Geometry: conic fitting, rotations, and the pose of a circle from its image (the cone construction)."""
