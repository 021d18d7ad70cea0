"""Geometric primitives that every package shares, each with one home; pure numpy (torch
accepted where a docstring says so), no imports of the rest of ``o2o_core``.

- :mod:`~o2o_core.geometry.boxes`: a cloud's axis-aligned box centre and size;
- :mod:`~o2o_core.geometry.frames`: poses as x y z roll pitch yaw;
- :mod:`~o2o_core.geometry.rotations`: quaternions (wxyz and xyzw), matrices, yaws;
- :mod:`~o2o_core.geometry.surface`: area-weighted point samples on a triangle surface.
"""
