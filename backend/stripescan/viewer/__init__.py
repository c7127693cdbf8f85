"""The 3D view: point clouds and surfaces of scan runs in viser's web client.

This is the only module that imports viser. Use::

    from stripescan.viewer import SceneViewer

    viewer = SceneViewer(host="127.0.0.1", port=8080)
    viewer.start()
    viewer.begin_run(run_id, label, part_name, band_px=(8.0, 12.0))
    viewer.add_points(run_id, points_mm, asw_px)  # from the scan thread, any rate
    viewer.set_surface(run_id, vertices_mm, faces)
    viewer.end_run(run_id)
    viewer.show_runs([a, b, c], layout="side_by_side")
    viewer.stop()
"""

from stripescan.viewer._colors import height_colors, run_color, width_colors
from stripescan.viewer._run import CHUNK_POINTS, MM, SIDE_BY_SIDE_GAP_MM, ColorBy, Layout
from stripescan.viewer._scene_viewer import SceneViewer, client_index_path

__all__ = [
    "CHUNK_POINTS",
    "MM",
    "SIDE_BY_SIDE_GAP_MM",
    "ColorBy",
    "Layout",
    "SceneViewer",
    "client_index_path",
    "height_colors",
    "run_color",
    "width_colors",
]
