"""sim_datagen: offline SAPIEN 3 data generation for O2O-Afford.

Asset library (procedural categories and loaders for real datasets), scene building,
cameras, the four task environments, and parallel / distributed generation.  Never
imports ROS.  SAPIEN, trimesh and open3d are imported by the submodules that use them.
"""

__version__ = "0.1.0"
