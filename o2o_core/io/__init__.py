"""File input/output of point clouds (PLY), meshes and heatmap pictures (PNG).

    from o2o_core.io import read_ply, write_ply, PlyCloud, render_heatmap_png, heat_colors
    from o2o_core.io import heatmap_picture   # the same picture, with its panel layout
    from o2o_core.io import MeshSurface, mesh_cloud, read_mesh_triangles
"""

from o2o_core.io.heatmap_image import (
    HeatmapPicture,
    heat_colors,
    heatmap_picture,
    render_heatmap_png,
)
from o2o_core.io.mesh import MESH_SUFFIXES, MeshSurface, mesh_cloud, read_mesh_triangles
from o2o_core.io.ply import PlyCloud, ply_face_count, read_ply, write_ply

__all__ = [
    "PlyCloud", "ply_face_count", "read_ply", "write_ply", "heat_colors", "render_heatmap_png",
    "heatmap_picture", "HeatmapPicture", "MESH_SUFFIXES", "MeshSurface", "mesh_cloud",
    "read_mesh_triangles",
]
