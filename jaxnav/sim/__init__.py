"""Simulation and sensors: robot + world composition, the batched lidar, footprint checks."""
