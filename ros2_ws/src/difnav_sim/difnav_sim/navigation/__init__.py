"""Navigability, geodesics, motion with sliding collisions and the geodesic oracle."""
