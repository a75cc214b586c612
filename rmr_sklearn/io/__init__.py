"""Point-cloud readers, grid writers and model files.

Readers turn a survey file into the ``X`` (x, y) and ``z`` arrays that the
estimators fit: text point files (``.xyz``, ``.txt``, ``.csv``), LAS and LAZ
lidar files and PLY meshes. Writers store a grid of predictions, such as the
one ``predict_grid`` returns, as a GeoTIFF, an ESRI ASCII grid, a numpy
array or a hillshaded PNG. :func:`save_model` and :func:`load_model` store a
fitted model in skops' secure format or as a pickle.

Every writer, and :func:`save_model`, writes a new file beside the one asked
for and renames it into place once it is complete: a write that fails leaves
no partial file, and an existing file as it was.

LAS and LAZ need laspy and lazrs (``pip install "rmr_sklearn[las]"``), PLY
needs plyfile (``pip install "rmr_sklearn[ply]"``), GeoTIFF needs tifffile
(``pip install "rmr_sklearn[geotiff]"``) and the PNG needs matplotlib
(``pip install "rmr_sklearn[examples]"``); the ``.skops`` model format needs
skops (``pip install skops``).
"""

from rmr_sklearn.io._models import load_model, save_model
from rmr_sklearn.io._points import (
    PointCloud,
    read_las,
    read_ply,
    read_points,
    read_xyz,
    short_crs,
)
from rmr_sklearn.io._rasters import (
    write_ascii_grid,
    write_geotiff,
    write_grid,
    write_hillshade_png,
    write_npy,
)

__all__ = [
    "PointCloud",
    "load_model",
    "read_las",
    "read_ply",
    "read_points",
    "read_xyz",
    "save_model",
    "short_crs",
    "write_ascii_grid",
    "write_geotiff",
    "write_grid",
    "write_hillshade_png",
    "write_npy",
]
