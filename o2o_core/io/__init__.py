"""File input/output of point clouds (PLY) and heatmap pictures (PNG).

    from o2o_core.io import read_ply, write_ply, PlyCloud, render_heatmap_png, heat_colors
"""

from o2o_core.io.ply import PlyCloud, read_ply, write_ply
from o2o_core.io.heatmap_image import heat_colors, render_heatmap_png

__all__ = ["PlyCloud", "read_ply", "write_ply", "heat_colors", "render_heatmap_png"]
