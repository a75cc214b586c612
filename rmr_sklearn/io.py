"""Point-cloud readers, grid writers and model files.

Readers turn a survey file into the ``X`` (x, y) and ``z`` arrays that the
estimators fit: text point files (``.xyz``, ``.txt``, ``.csv``), LAS and LAZ
lidar files and PLY meshes. Writers store a grid of predictions, such as the
one ``predict_grid`` returns, as a GeoTIFF, an ESRI ASCII grid, a numpy
array or a hillshaded PNG. :func:`save_model` and :func:`load_model` store a
fitted model in skops' secure format or as a pickle.

LAS and LAZ need laspy and lazrs (``pip install "rmr_sklearn[las]"``), PLY
needs plyfile (``pip install "rmr_sklearn[ply]"``), GeoTIFF needs tifffile
(``pip install "rmr_sklearn[geotiff]"``) and the PNG needs matplotlib
(``pip install "rmr_sklearn[examples]"``); the ``.skops`` model format needs
skops (``pip install skops``).
"""

import csv
import importlib
import math
import operator
import os
import re
import reprlib
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np

__all__ = [
    "PointCloud",
    "load_model",
    "read_las",
    "read_ply",
    "read_points",
    "read_xyz",
    "save_model",
    "write_ascii_grid",
    "write_geotiff",
    "write_grid",
    "write_hillshade_png",
    "write_npy",
]

# Header names that read_xyz recognises for each axis, after lower-casing and
# dropping a trailing unit such as "(m)" or "[m]".
_AXIS_NAMES = {
    "x": ("x", "east", "easting", "eastings", "lon", "long", "longitude"),
    "y": ("y", "north", "northing", "northings", "lat", "latitude"),
    "z": ("z", "elevation", "elev", "height", "alt", "altitude"),
}
# Enough lines to see past a header and agree on a delimiter.
_SNIFF_LINES = 20

# GeoTIFF keys (OGC GeoTIFF 1.1) and the EPSG codes that fit them.
_GT_MODEL_TYPE, _GT_RASTER_TYPE = 1024, 1025
_GEOGRAPHIC_TYPE, _PROJECTED_CS_TYPE = 2048, 3072
_MODEL_PROJECTED, _MODEL_GEOGRAPHIC, _RASTER_PIXEL_IS_AREA = 1, 2, 1


@dataclass(frozen=True, eq=False, repr=False)
class PointCloud:
    """Points read from a file by :func:`read_points` and the readers it calls.

    Attributes
    ----------
    X : ndarray of shape (n_points, 2)
        Coordinates x and y, float64.
    z : ndarray of shape (n_points,)
        Elevations, float64.
    crs : str or None
        What the file says about its coordinate reference system: a WKT string,
        ``"EPSG:nnnn"``, or None. A ``.prj`` file beside the point file (same
        name) supplies a WKT when the file itself has none.
    n_dropped : int
        Rows dropped because x, y or z was NaN (``drop_nan=True``).
    path : str
        The file read.
    format : {"xyz", "las", "laz", "ply"}
        How it was read.

    See Also
    --------
    read_points : Read any supported point file.
    """

    X: np.ndarray
    z: np.ndarray
    crs: str | None
    n_dropped: int
    path: str
    format: str

    def __repr__(self):
        return (
            f"PointCloud(n_points={len(self.z)}, format={self.format!r}, "
            f"crs={reprlib.repr(self.crs)}, n_dropped={self.n_dropped}, "
            f"path={self.path!r})"
        )


def read_points(path, **kwargs):
    """Read a point file, choosing the reader by its extension.

    Parameters
    ----------
    path : str or path-like
        A ``.xyz``, ``.txt`` or ``.csv`` text file (:func:`read_xyz`), a
        ``.las`` or ``.laz`` file (:func:`read_las`) or a ``.ply`` file
        (:func:`read_ply`); the extension's case does not matter.
    **kwargs
        Passed to the reader, e.g. ``drop_nan=True``.

    Returns
    -------
    points : PointCloud
        ``X`` (n, 2), ``z`` (n,), ``crs``, ``n_dropped``, ``path``, ``format``.

    Raises
    ------
    ValueError
        If the extension is not one of those above.

    Examples
    --------
    >>> import tempfile, os
    >>> from rmr_sklearn.io import read_points
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     path = os.path.join(folder, "survey.XYZ")
    ...     with open(path, "w") as f:
    ...         _ = f.write("0 0 1.5\\n1 0 2.0\\n0 1 2.5\\n")
    ...     points = read_points(path)
    >>> points.X.shape, points.z.tolist(), points.format
    ((3, 2), [1.5, 2.0, 2.5], 'xyz')
    """
    return _dispatch(path, _READERS, "point file")(path, **kwargs)


def read_xyz(path, *, columns=None, drop_nan=False):
    """Read a text point file: one point per line, x, y and z in columns.

    The delimiter and an optional header line are detected from the first 20
    lines that hold data, then pandas' C parser reads the file, so millions of
    rows take seconds. Lines starting with ``#`` and text after a ``#`` are
    ignored.

    - Delimiter: a semicolon if every sampled data line has one, else a comma,
      else a tab, else runs of whitespace. A semicolon file whose numbers have
      commas and no points uses the comma as its decimal mark.
    - Header: the first line is a header when none of its fields is a number.
    - Columns: with a header, the columns named x, y and z are used, wherever
      they are; the names are matched case-insensitively, without a trailing
      unit such as ``(m)``, and also as east, easting, lon, longitude (x),
      north, northing, lat, latitude (y) and elevation, elev, height, alt,
      altitude (z). Otherwise, and when the header names none of these, the
      first three columns are x, y and z. Further columns are ignored.

    Parameters
    ----------
    path : str or path-like
        A ``.xyz``, ``.txt`` or ``.csv`` file.
    columns : sequence of three int or str, default=None
        The x, y and z columns, as 0-based positions or header names; this
        overrides the rules above.
    drop_nan : bool, default=False
        Drop rows whose x, y or z is NaN or missing, counting them in
        ``n_dropped``, instead of raising.

    Returns
    -------
    points : PointCloud
        ``X`` (n, 2) and ``z`` (n,) as float64; ``crs`` is None unless a
        ``.prj`` file of the same name lies beside the file.

    Raises
    ------
    FileNotFoundError
        If there is no file at ``path``.
    ValueError
        If the file has no data rows, fewer than three columns, a value that is
        not a number, or rows with NaN and ``drop_nan`` is False.

    See Also
    --------
    read_points : Read any supported point file.

    Examples
    --------
    >>> import tempfile, os
    >>> from rmr_sklearn.io import read_xyz
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     path = os.path.join(folder, "survey.csv")
    ...     with open(path, "w") as f:
    ...         _ = f.write("id,Elevation (m),Easting,Northing\\n")
    ...         _ = f.write("1,312.5,500000.0,4100000.0\\n2,nan,500001.0,4100000.0\\n")
    ...     points = read_xyz(path, drop_nan=True)
    >>> points.X.tolist(), points.z.tolist(), points.n_dropped
    ([[500000.0, 4100000.0]], [312.5], 1)
    """
    import pandas as pd

    path = _point_file(path)
    layout = _sniff_text(path)
    positions = _column_positions(columns, layout, path)
    options = dict(
        sep=layout.sep,
        decimal=layout.decimal,
        header=None,
        skiprows=layout.skiprows,
        usecols=sorted(set(positions)),
        comment="#",
        index_col=False,
        engine="c",
        encoding="utf-8-sig",
        encoding_errors="replace",
    )
    try:
        table = pd.read_csv(path, dtype=np.float64, **options)
    except pd.errors.ParserError as exc:
        raise ValueError(
            f"{path} could not be parsed: {str(exc).strip()}. Check its quotes "
            "and delimiters."
        ) from exc
    except ValueError as exc:
        raise ValueError(_non_number_message(path, options, positions, exc)) from exc
    x, y, z = (table[position].to_numpy() for position in positions)
    return _point_cloud(path, "xyz", x, y, z, crs=None, drop_nan=drop_nan)


def read_las(path, *, drop_nan=False):
    """Read a LAS or LAZ lidar file (LAS 1.1 to 1.4, any point format).

    Parameters
    ----------
    path : str or path-like
        A ``.las`` file, or a compressed ``.laz`` file (needs lazrs).
    drop_nan : bool, default=False
        Drop points with a NaN coordinate instead of raising (LAS stores
        scaled integers, so only a NaN scale or offset makes them).

    Returns
    -------
    points : PointCloud
        ``X`` (n, 2) and ``z`` (n,): the scaled coordinates as float64.
        ``crs`` is the file's OGC WKT coordinate system record (VLR or EVLR
        2112) as text; else the EPSG code of its GeoTIFF key directory (record
        34735; the projected key 3072, else the geographic key 2048) as
        ``"EPSG:nnnn"``; else a ``.prj`` file beside it; else None. They are
        decoded here rather than by ``laspy``'s ``parse_crs`` (which needs
        pyproj), so the same file gives the same ``crs`` with or without
        pyproj.

    Raises
    ------
    ImportError
        If laspy, or for LAZ a LAZ backend, is not installed
        (``pip install "rmr_sklearn[las]"``).
    ValueError
        If the file is not LAS or LAZ, or has no points.

    See Also
    --------
    read_points : Read any supported point file.

    Examples
    --------
    >>> import tempfile, os
    >>> import laspy, numpy as np
    >>> from rmr_sklearn.io import read_las
    >>> las = laspy.create(point_format=6, file_version="1.4")
    >>> las.header.scales = [0.01, 0.01, 0.01]
    >>> las.x, las.y, las.z = [500000.0, 500001.0], [4100000.0] * 2, [312.5, 313.0]
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     path = os.path.join(folder, "tile.las")
    ...     las.write(path)
    ...     points = read_las(path)
    >>> points.X.tolist(), points.z.tolist(), points.crs
    ([[500000.0, 4100000.0], [500001.0, 4100000.0]], [312.5, 313.0], None)
    """
    laspy = _require("laspy", "las", "read_las")
    path = _point_file(path)
    try:
        with laspy.open(path) as reader:
            header = reader.header
            if header.are_points_compressed and not laspy.LazBackend.detect_available():
                raise ImportError(
                    f"{path} is compressed (LAZ) and laspy has no LAZ backend; "
                    'install one with pip install "rmr_sklearn[las]".'
                )
            if header.point_count == 0:
                raise ValueError(f"{path} has no points.")
            xyz = reader.read().xyz
    except laspy.errors.LaspyException as exc:
        raise ValueError(f"{path} is not a readable LAS or LAZ file: {exc}") from exc
    crs = _las_crs([*header.vlrs, *(header.evlrs or [])])
    fmt = "laz" if header.are_points_compressed else "las"
    return _point_cloud(
        path, fmt, xyz[:, 0], xyz[:, 1], xyz[:, 2], crs=crs, drop_nan=drop_nan
    )


def read_ply(path, *, drop_nan=False):
    """Read the vertices of a PLY file, ascii or binary.

    Parameters
    ----------
    path : str or path-like
        A ``.ply`` file with a ``vertex`` element that has ``x``, ``y`` and
        ``z`` properties (further properties and elements are ignored).
    drop_nan : bool, default=False
        Drop vertices with a NaN coordinate, counting them in ``n_dropped``,
        instead of raising.

    Returns
    -------
    points : PointCloud
        ``X`` (n, 2) and ``z`` (n,) as float64; ``crs`` is None (PLY has no
        coordinate system) unless a ``.prj`` file lies beside the file.

    Raises
    ------
    ImportError
        If plyfile is not installed (``pip install "rmr_sklearn[ply]"``).
    ValueError
        If the file is not PLY, has no vertex element with x, y and z, or
        has no vertices.

    See Also
    --------
    read_points : Read any supported point file.

    Examples
    --------
    >>> import tempfile, os
    >>> import numpy as np
    >>> from plyfile import PlyData, PlyElement
    >>> from rmr_sklearn.io import read_ply
    >>> vertices = np.array(
    ...     [(0.0, 0.0, 1.5), (1.0, 0.0, 2.0)],
    ...     dtype=[("x", "f8"), ("y", "f8"), ("z", "f4")],
    ... )
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     path = os.path.join(folder, "mesh.ply")
    ...     PlyData([PlyElement.describe(vertices, "vertex")]).write(path)
    ...     points = read_ply(path)
    >>> points.X.shape, points.z.tolist()
    ((2, 2), [1.5, 2.0])
    """
    plyfile = _require("plyfile", "ply", "read_ply")
    path = _point_file(path)
    try:
        ply = plyfile.PlyData.read(path)
    except plyfile.PlyParseError as exc:
        raise ValueError(f"{path} is not a readable PLY file: {exc}") from exc
    elements = [element.name for element in ply.elements]
    if "vertex" not in elements:
        raise ValueError(
            f"{path} has no vertex element (its elements are {elements}); "
            "read_ply reads the x, y and z of the vertices."
        )
    vertex = ply["vertex"]
    properties = [prop.name for prop in vertex.properties]
    if not {"x", "y", "z"} <= set(properties):
        raise ValueError(
            f"{path}: the vertex element has properties {properties}, not x, y and z."
        )
    if vertex.count == 0:
        raise ValueError(f"{path} has no points.")
    return _point_cloud(
        path, "ply", vertex["x"], vertex["y"], vertex["z"], crs=None, drop_nan=drop_nan
    )


def write_grid(path, z, xs, ys, **kwargs):
    """Write a grid, choosing the format by the file's extension.

    Parameters
    ----------
    path : str or path-like
        A ``.tif`` or ``.tiff`` (:func:`write_geotiff`), ``.asc``
        (:func:`write_ascii_grid`), ``.npy`` (:func:`write_npy`) or ``.png``
        (:func:`write_hillshade_png`) file; the extension's case does not
        matter.
    z : array-like of shape (len(ys), len(xs))
        Cell-centre values, rows along y in the order of ``ys``; NaN marks
        missing cells.
    xs, ys : array-like of shape (n_columns,) and (n_rows,)
        Cell-centre coordinates, evenly spaced and strictly monotonic.
    **kwargs
        Passed to the writer, e.g. ``crs="EPSG:32617"`` for a GeoTIFF.

    Raises
    ------
    ValueError
        If the extension is not one of those above, or the grid is not
        regular (see the writers).

    Examples
    --------
    >>> import tempfile, os
    >>> import numpy as np
    >>> from rmr_sklearn.io import write_grid
    >>> xs, ys = np.arange(3.0), np.arange(2.0)
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     path = os.path.join(folder, "dem.asc")
    ...     write_grid(path, np.ones((2, 3)), xs, ys)
    ...     print(open(path).readline().strip())
    ncols 3
    """
    writer = _dispatch(path, _WRITERS, "grid file")
    if writer is write_npy:
        _north_up(z, xs, ys)  # the same checks as the other formats
        write_npy(path, z, **kwargs)
    else:
        writer(path, z, xs, ys, **kwargs)


def write_ascii_grid(path, z, xs, ys, *, nodata=-9999.0):
    """Write an ESRI ASCII grid (``.asc``), north up.

    Parameters
    ----------
    path : str or path-like
        The file to write.
    z : array-like of shape (len(ys), len(xs))
        Cell-centre values, rows along y in the order of ``ys``; NaN marks
        missing cells.
    xs, ys : array-like of shape (n_columns,) and (n_rows,)
        Cell-centre coordinates, evenly spaced and strictly monotonic, with
        the same spacing (square cells); either may run in either direction.
    nodata : float, default=-9999.0
        The value written for NaN cells (the header's ``NODATA_value``).

    Raises
    ------
    ValueError
        If the grid is not regular, its cells are not square, or ``nodata``
        is not finite.

    See Also
    --------
    write_geotiff : A georeferenced raster with a CRS and rectangular cells.

    Examples
    --------
    >>> import tempfile, os
    >>> import numpy as np
    >>> from rmr_sklearn.io import write_ascii_grid
    >>> z = np.array([[1.0, 2.0], [3.0, np.nan]])  # rows at y = 0, then y = 10
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     path = os.path.join(folder, "dem.asc")
    ...     write_ascii_grid(path, z, xs=[100.0, 110.0], ys=[0.0, 10.0])
    ...     print(open(path).read().strip())
    ncols 2
    nrows 2
    xllcorner 95.0
    yllcorner -5.0
    cellsize 10.0
    NODATA_value -9999.0
    3 -9999
    1 2
    """
    grid = _north_up(z, xs, ys)
    if not math.isclose(grid.dx, grid.dy, rel_tol=1e-6):
        raise ValueError(
            f"An ESRI ASCII grid needs square cells; xs are {grid.dx:g} apart "
            f"and ys {grid.dy:g}. Predict on a grid with equal spacing, or "
            "write a GeoTIFF, which allows rectangular cells."
        )
    if not math.isfinite(nodata):
        raise ValueError(f"nodata must be a finite number; got {nodata!r}.")
    n_rows, n_columns = grid.values.shape
    header = (
        f"ncols {n_columns}\nnrows {n_rows}\n"
        f"xllcorner {float(grid.west)!r}\nyllcorner {float(grid.south)!r}\n"
        f"cellsize {float(grid.dx)!r}\nNODATA_value {float(nodata)!r}\n"
    )
    values = np.where(np.isnan(grid.values), nodata, grid.values)
    with open(path, "w") as f:
        f.write(header)
        # Ten significant digits: 0.1 mm on a 10 km relief.
        np.savetxt(f, values, fmt="%.10g")


def write_geotiff(path, z, xs, ys, *, crs=None):
    """Write a georeferenced GeoTIFF, north up, with tifffile.

    The samples are float32 if ``z`` is float32, else float64; NaN marks
    missing cells and is declared as GDAL's nodata value. The geo-transform is
    a ModelPixelScaleTag and a ModelTiepointTag at the north-west corner, with
    cells as areas (GTRasterTypeGeoKey = PixelIsArea).

    Parameters
    ----------
    path : str or path-like
        The file to write.
    z : array-like of shape (len(ys), len(xs))
        Cell-centre values, rows along y in the order of ``ys``; NaN marks
        missing cells.
    xs, ys : array-like of shape (n_columns,) and (n_rows,)
        Cell-centre coordinates, evenly spaced and strictly monotonic; either
        may run in either direction.
    crs : int or str, default=None
        The coordinate reference system: an EPSG code (``32617`` or
        ``"EPSG:32617"``) or a WKT string, as ``PointCloud.crs`` gives.
        EPSG codes 4000 to 4999 (EPSG's range of geographic 2-D systems, such
        as 4326, WGS 84) are written as a geographic model with
        GeographicTypeGeoKey; any other code as a projected model with
        ProjectedCSTypeGeoKey. A WKT string is encoded by its EPSG code, which
        needs pyproj to find.

    Raises
    ------
    ImportError
        If tifffile is not installed (``pip install "rmr_sklearn[geotiff]"``).
    ValueError
        If the grid is not regular, or an EPSG code is outside 1024 to 32766,
        the codes a GeoTIFF key holds.

    Warns
    -----
    UserWarning
        If ``crs`` is a WKT string whose EPSG code cannot be found (pyproj is
        missing or knows none): the grid and its geo-transform are written
        without a CRS.

    See Also
    --------
    write_ascii_grid : A plain-text grid that needs no optional package.

    Examples
    --------
    >>> import tempfile, os
    >>> import numpy as np
    >>> import tifffile
    >>> from rmr_sklearn.io import write_geotiff
    >>> z = np.array([[1.0, 2.0], [3.0, 4.0]])  # rows at y = 0, then y = 10
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     path = os.path.join(folder, "dem.tif")
    ...     write_geotiff(path, z, [100.0, 110.0], [0.0, 10.0], crs="EPSG:32617")
    ...     with tifffile.TiffFile(path) as tif:
    ...         page = tif.pages[0]
    ...         north_up = page.asarray()
    ...         tiepoint = page.tags["ModelTiepointTag"].value
    >>> north_up.tolist(), tiepoint[3:5]
    ([[3.0, 4.0], [1.0, 2.0]], (95.0, 15.0))
    """
    tifffile = _require("tifffile", "geotiff", "write_geotiff")
    grid = _north_up(z, xs, ys)
    keys = [(_GT_RASTER_TYPE, 0, 1, _RASTER_PIXEL_IS_AREA)]
    code = _epsg_code(crs)
    if code is not None:
        geographic = 4000 <= code <= 4999
        model = _MODEL_GEOGRAPHIC if geographic else _MODEL_PROJECTED
        key = _GEOGRAPHIC_TYPE if geographic else _PROJECTED_CS_TYPE
        keys = [(_GT_MODEL_TYPE, 0, 1, model), *keys, (key, 0, 1, code)]
    # Version 1.1.0, then the keys in ascending order, each (id, location 0 =
    # value inline, count, value).
    directory = [1, 1, 0, len(keys), *(value for entry in keys for value in entry)]
    double, short, ascii = 12, 3, 2
    tags = [
        (33550, double, 3, (grid.dx, grid.dy, 0.0), True),
        (33922, double, 6, (0.0, 0.0, 0.0, grid.west, grid.north, 0.0), True),
        (34735, short, len(directory), directory, True),
        (42113, ascii, 0, "nan", True),
    ]
    tifffile.imwrite(
        path, grid.values, photometric="minisblack", metadata=None, extratags=tags
    )


def write_npy(path, z):
    """Write the grid as a plain numpy ``.npy`` array, as given.

    The file holds neither coordinates nor orientation: rows stay in the
    order of the ``ys`` the grid was predicted on.

    Parameters
    ----------
    path : str or path-like
        The file to write.
    z : array-like
        The grid.

    See Also
    --------
    write_geotiff : A georeferenced raster.

    Examples
    --------
    >>> import tempfile, os
    >>> import numpy as np
    >>> from rmr_sklearn.io import write_npy
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     path = os.path.join(folder, "dem.npy")
    ...     write_npy(path, np.eye(2))
    ...     np.load(path).tolist()
    [[1.0, 0.0], [0.0, 1.0]]
    """
    # A file object, so that np.save does not add ".npy" to another extension.
    with open(path, "wb") as f:
        np.save(f, np.asarray(z))


def write_hillshade_png(path, z, xs, ys):
    """Write a hillshaded, colour-relief PNG of the grid, north up.

    One pixel per cell: matplotlib's ``LightSource`` (sun from the north-west,
    45 degrees up, slopes from the true cell sizes) shades the ``terrain``
    colour map; missing (NaN) cells are transparent.

    Parameters
    ----------
    path : str or path-like
        The file to write.
    z : array-like of shape (len(ys), len(xs))
        Cell-centre values, rows along y in the order of ``ys``; NaN marks
        missing cells.
    xs, ys : array-like of shape (n_columns,) and (n_rows,)
        Cell-centre coordinates, evenly spaced and strictly monotonic; either
        may run in either direction.

    Raises
    ------
    ImportError
        If matplotlib is not installed (``pip install "rmr_sklearn[examples]"``).
    ValueError
        If the grid is not regular or has no finite value.

    Examples
    --------
    >>> import tempfile, os
    >>> import numpy as np
    >>> from matplotlib.image import imread
    >>> from rmr_sklearn.io import write_hillshade_png
    >>> xs, ys = np.linspace(0, 1000, 40), np.linspace(0, 500, 20)
    >>> z = np.sin(xs / 200) + np.cos(ys / 100)[:, None]
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     path = os.path.join(folder, "dem.png")
    ...     write_hillshade_png(path, z, xs, ys)
    ...     imread(path).shape
    (20, 40, 4)
    """
    matplotlib = _require("matplotlib", "examples", "write_hillshade_png")
    from matplotlib.colors import LightSource
    from matplotlib.image import imsave

    grid = _north_up(z, xs, ys)
    values = grid.values.astype(np.float64)
    missing = np.isnan(values)
    if missing.all():
        raise ValueError("z has no finite value to shade.")
    # The mean keeps the colour scale and the slopes beside the gaps calm.
    filled = np.where(missing, values[~missing].mean(), values)
    rgba = LightSource(azdeg=315, altdeg=45).shade(
        filled, cmap=matplotlib.colormaps["terrain"], dx=grid.dx, dy=grid.dy
    )
    rgba[missing, 3] = 0.0
    imsave(path, rgba)


# -- readers' helpers ---------------------------------------------------------


class _TextLayout(NamedTuple):
    sep: str  # a pandas separator: one character or r"\s+"
    decimal: str
    names: list | None  # the header's fields
    skiprows: int  # physical lines up to and including the header
    n_columns: int  # fields on the first data line


def _point_file(path):
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"No point file at {str(path)!r}.")
    return path


def _sniff_text(path):
    """The delimiter, decimal mark and header of a text point file."""
    sample = []  # (physical line number, text without comment)
    with open(path, encoding="utf-8-sig", errors="replace") as f:
        for number, line in enumerate(f, 1):
            if "\x00" in line:
                raise ValueError(
                    f"{path} is not a text point file (it holds binary data); "
                    "LAS, LAZ and PLY files need their own extension."
                )
            text = line.split("#", 1)[0].strip()
            if text:
                sample.append((number, text))
                if len(sample) == _SNIFF_LINES:
                    break
    if not sample:
        raise ValueError(f"{path} is empty: it has no data rows.")
    data = [text for _, text in sample[1:]] or [sample[0][1]]
    sep = next((s for s in (";", ",", "\t") if all(s in t for t in data)), r"\s+")
    decimal = "."
    if sep == ";" and any("," in t for t in data) and not any("." in t for t in data):
        decimal = ","
    first = _fields(sample[0][1], sep)
    is_header = not any(_is_number(field, decimal) for field in first)
    if is_header and len(sample) == 1:
        raise ValueError(f"{path} has a header line but no data rows.")
    n_columns = len(_fields(sample[1][1], sep)) if is_header else len(first)
    if n_columns < 3:
        line = sample[1][0] if is_header else sample[0][0]
        name = {"\t": "tab", r"\s+": "whitespace"}.get(sep, repr(sep))
        raise ValueError(
            f"{path} has {n_columns} column(s) on line {line} (delimiter: "
            f"{name}); x, y and z need three. Separate the values by commas, "
            "semicolons, tabs or spaces."
        )
    return _TextLayout(
        sep=sep,
        decimal=decimal,
        names=first if is_header else None,
        skiprows=sample[0][0] if is_header else 0,
        n_columns=n_columns,
    )


def _fields(text, sep):
    if sep == r"\s+":
        return text.split()
    return [field.strip() for field in next(csv.reader([text], delimiter=sep))]


def _is_number(text, decimal):
    try:
        float(text.replace(decimal, "."))
    except ValueError:
        return False
    return True


def _column_name(name):
    """A header name for matching: lower case, without quotes or a unit."""
    name = name.strip().strip("\"'").lower()
    return re.sub(r"\s*[(\[].*$", "", name)


def _column_positions(columns, layout, path):
    """The 0-based positions of x, y and z."""
    names = None if layout.names is None else [_column_name(n) for n in layout.names]
    if columns is None:
        if names is None:
            return (0, 1, 2)
        found = {
            axis: next((i for i, n in enumerate(names) if n in aliases), None)
            for axis, aliases in _AXIS_NAMES.items()
        }
        missing = [axis for axis, i in found.items() if i is None]
        if len(missing) == 3:
            return (0, 1, 2)
        if missing:
            raise ValueError(
                f"{path}: the header {layout.names} names no {' or '.join(missing)} "
                "column; pass columns=(x, y, z) as header names or positions."
            )
        return tuple(found.values())
    if isinstance(columns, str) or len(columns) != 3:
        raise ValueError(
            f"columns must give three columns, x, y and z; got {columns!r}."
        )
    positions = []
    for column in columns:
        if isinstance(column, str):
            if names is None:
                raise ValueError(
                    f"{path} has no header line, so columns must be 0-based "
                    f"positions; got {column!r}."
                )
            if _column_name(column) not in names:
                raise ValueError(
                    f"{path} has no column {column!r}; its header is {layout.names}."
                )
            positions.append(names.index(_column_name(column)))
        elif 0 <= operator.index(column) < layout.n_columns:
            positions.append(operator.index(column))
        else:
            raise ValueError(
                f"{path} has {layout.n_columns} columns (0 to "
                f"{layout.n_columns - 1}); column {column!r} is not one of them."
            )
    return tuple(positions)


def _non_number_message(path, options, positions, error):
    """Name the first value that is not a number (a second read, as text)."""
    import pandas as pd

    table = pd.read_csv(path, dtype=str, **options)
    found = []  # (data row, column) of each column's first bad value
    for position in positions:
        text = table[position]
        if options["decimal"] != ".":
            text = text.str.replace(options["decimal"], ".", regex=False)
        bad = pd.to_numeric(text, errors="coerce").isna() & text.notna()
        if bad.any():
            found.append((int(bad.to_numpy().argmax()), position))
    if not found:
        return f"{path} could not be read as numbers: {error}"
    row, position = min(found)
    value = table[position].iloc[row].strip()
    where = f"data row {row + 1}"
    # Blank and comment lines make rows and lines differ: find the line.
    with open(path, encoding="utf-8-sig", errors="replace") as f:
        for number, line in enumerate(f, 1):
            if number <= options["skiprows"]:
                continue
            fields = _fields(line.split("#", 1)[0].strip(), options["sep"])
            if len(fields) > position and fields[position] == value:
                where = f"line {number}"
                break
    return (
        f"{path}: {where} has {value!r} in column {position}, which is not a "
        "number. Fix or delete that line (text after # is ignored)."
    )


def _las_crs(vlrs):
    """The WKT or "EPSG:nnnn" of LAS (E)VLRs, or None."""
    from laspy.vlrs.known import GeoKeyDirectoryVlr, WktCoordinateSystemVlr

    for vlr in vlrs:
        if isinstance(vlr, WktCoordinateSystemVlr) and vlr.string.strip():
            return vlr.string.strip()
    for vlr in vlrs:
        if isinstance(vlr, GeoKeyDirectoryVlr):
            codes = {key.id: key.value_offset for key in vlr.geo_keys}
            # A projected system also names its geographic base; the points are
            # in the projected one.
            for key in (_PROJECTED_CS_TYPE, _GEOGRAPHIC_TYPE):
                if _is_epsg_key(codes.get(key)):
                    return f"EPSG:{codes[key]}"
    return None


def _point_cloud(path, fmt, x, y, z, *, crs, drop_nan):
    """The NaN rule and the result, shared by the readers."""
    X = np.column_stack([x, y]).astype(np.float64, copy=False)
    z = np.array(z, dtype=np.float64)
    nan = np.isnan(X).any(axis=1) | np.isnan(z)
    n_dropped = int(nan.sum())
    if n_dropped and not drop_nan:
        raise ValueError(
            f"{path}: {n_dropped} of {len(z)} rows have a NaN or missing x, y or "
            "z; pass drop_nan=True to drop them."
        )
    if n_dropped == len(z):
        raise ValueError(f"{path} has no points without NaN.")
    if n_dropped:
        X, z = X[~nan], z[~nan]
    if crs is None:
        crs = _prj_crs(path)
    return PointCloud(
        X=X, z=z, crs=crs, n_dropped=n_dropped, path=str(path), format=fmt
    )


def _prj_crs(path):
    """The WKT of a ``.prj`` file beside ``path``, or None."""
    prj = path.with_suffix(".prj")
    if not prj.is_file():
        return None
    return prj.read_text(errors="replace").strip() or None


# -- writers' helpers ---------------------------------------------------------


class _NorthUpGrid(NamedTuple):
    values: np.ndarray  # row 0 is the northern edge, column 0 the western
    west: float  # outer edges
    south: float
    north: float
    dx: float  # positive cell sizes
    dy: float


def _north_up(z, xs, ys):
    """Check a grid of cell centres and turn it north up, west left."""
    z = np.asarray(z)
    if z.dtype != np.float32:
        z = z.astype(np.float64)
    xs, dx = _axis(xs, "xs")
    ys, dy = _axis(ys, "ys")
    if z.shape != (len(ys), len(xs)):
        raise ValueError(
            f"z has shape {z.shape}; a grid over {len(xs)} xs and {len(ys)} ys "
            f"has shape (len(ys), len(xs)) = {(len(ys), len(xs))}: rows along y."
        )
    if dx < 0:
        z = z[:, ::-1]
    if dy > 0:
        z = z[::-1]
    dx, dy = abs(dx), abs(dy)
    return _NorthUpGrid(
        values=np.ascontiguousarray(z),
        west=xs.min() - dx / 2,
        south=ys.min() - dy / 2,
        north=ys.max() + dy / 2,
        dx=dx,
        dy=dy,
    )


def _axis(centres, name):
    """A checked coordinate axis and its signed step."""
    centres = np.asarray(centres, dtype=np.float64)
    if centres.ndim != 1 or len(centres) < 2 or not np.isfinite(centres).all():
        raise ValueError(
            f"{name} must be a 1-d array of at least two finite cell-centre "
            f"coordinates; got shape {centres.shape}."
        )
    step = (centres[-1] - centres[0]) / (len(centres) - 1)
    steps = np.diff(centres)
    # Rounding in the coordinates themselves, e.g. from np.linspace.
    tolerance = 1e-6 * abs(step) + 8 * np.finfo(np.float64).eps * abs(centres).max()
    if step == 0 or np.abs(steps - step).max() > tolerance:
        raise ValueError(
            f"{name} must be evenly spaced and strictly monotonic (a regular "
            f"grid); its steps run from {steps.min():g} to {steps.max():g}."
        )
    return centres, step


def _epsg_code(crs):
    """The EPSG code a GeoTIFF key can hold for ``crs``, or None."""
    if crs is None:
        return None
    if isinstance(crs, str):
        match = re.fullmatch(r"\s*EPSG:\s*(\d+)\s*", crs, flags=re.IGNORECASE)
        code = int(match.group(1)) if match else _wkt_epsg_code(crs)
        if code is None:
            return None
    elif isinstance(crs, (int, np.integer)) and not isinstance(crs, bool):
        code = int(crs)
    else:
        raise TypeError(
            "crs must be an EPSG code (an int or 'EPSG:nnnn'), a WKT string or "
            f"None; got {type(crs).__name__}."
        )
    if not _is_epsg_key(code):
        raise ValueError(
            f"EPSG code {code} cannot be written as a GeoTIFF key, which holds "
            "codes 1024 to 32766; pass one in that range."
        )
    return code


def _is_epsg_key(code):
    # GeoTIFF 1.1: key values 1024 to 32766 are EPSG codes; 32767 is
    # "user-defined".
    return isinstance(code, int) and 1024 <= code <= 32766


def _wkt_epsg_code(wkt):
    try:
        import pyproj
    except ImportError:
        reason = "finding a WKT's EPSG code needs pyproj (pip install pyproj)"
    else:
        code = pyproj.CRS.from_wkt(wkt).to_epsg()
        if code is not None:
            return code
        reason = "pyproj finds no EPSG code for this WKT"
    warnings.warn(
        f"write_geotiff wrote the grid and its geo-transform without a CRS: "
        f"{reason}. Pass crs='EPSG:nnnn' to record one.",
        UserWarning,
        stacklevel=4,
    )
    return None


# -- shared -------------------------------------------------------------------


def _require(module, extra, caller):
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise ImportError(
            f"{caller} needs {module}; install it with "
            f'pip install "rmr_sklearn[{extra}]".'
        ) from exc


def _dispatch(path, table, kind):
    suffix = Path(os.fspath(path)).suffix.lower()
    if suffix not in table:
        raise ValueError(
            f"Unknown {kind} extension {suffix!r} in {os.fspath(path)!r}; the "
            f"supported ones are {', '.join(table)}."
        )
    return table[suffix]


_READERS = {
    ".xyz": read_xyz,
    ".txt": read_xyz,
    ".csv": read_xyz,
    ".las": read_las,
    ".laz": read_las,
    ".ply": read_ply,
}
_WRITERS = {
    ".tif": write_geotiff,
    ".tiff": write_geotiff,
    ".asc": write_ascii_grid,
    ".npy": write_npy,
    ".png": write_hillshade_png,
}


# -- models -------------------------------------------------------------------

_MODEL_FORMATS = {".skops": "skops", ".pkl": "pickle", ".pickle": "pickle"}


def save_model(model, path):
    """Save a model, in the format its file's extension names.

    Parameters
    ----------
    model : estimator
        The model, e.g. a fitted :class:`~rmr_sklearn.RMRegressor`; call its
        ``compact()`` first to save it without the statistics that
        ``partial_fit`` and ``predict(return_std=True)`` need (a few times
        ``n_components`` numbers instead of ``n_components**2``).
    path : str or path-like
        A ``.skops`` file, skops' format, which :func:`load_model` reads
        without running code from the file (needs skops:
        ``pip install skops``), or a ``.pkl`` or ``.pickle`` file, a pickle;
        the extension's case does not matter.

    Raises
    ------
    ValueError
        If the extension is not one of those above.
    ImportError
        If a ``.skops`` file is asked for and skops is not installed.

    See Also
    --------
    load_model : Load the model back.

    Examples
    --------
    >>> import tempfile, os
    >>> import numpy as np
    >>> from rmr_sklearn import RMRegressor
    >>> from rmr_sklearn.io import load_model, save_model
    >>> X = np.random.RandomState(0).uniform(size=(200, 2))
    >>> model = RMRegressor(n_components=20, random_state=0).fit(X, X[:, 0])
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     path = os.path.join(folder, "terrain.skops")
    ...     save_model(model.compact(), path)
    ...     loaded = load_model(path)
    >>> bool((loaded.predict(X) == model.predict(X)).all())
    True
    """
    fmt = _dispatch(path, _MODEL_FORMATS, "model file")
    if fmt == "skops":
        _skops_io("save_model").dump(model, path)
        return
    import pickle

    with open(path, "wb") as f:
        pickle.dump(model, f, protocol=pickle.HIGHEST_PROTOCOL)


def load_model(path):
    """Load a model saved by :func:`save_model`.

    A ``.skops`` file is read by skops, which rebuilds the model from the
    types the file lists and runs no code from it. skops trusts the numpy and
    scikit-learn types a model holds; ``load_model`` also trusts
    rmr_sklearn's own (its estimators, the mapping, the statistics, the
    coverage raster and SGD's state), those that the file holds, and refuses
    a file that holds any other type.

    Parameters
    ----------
    path : str or path-like
        A ``.skops``, ``.pkl`` or ``.pickle`` file.

    Returns
    -------
    model : estimator
        The scikit-learn estimator the file holds.

    Raises
    ------
    FileNotFoundError
        If there is no file at ``path``.
    ValueError
        If the extension is not one of those above, the file cannot be read
        in that format, it holds something other than a scikit-learn
        estimator, or (``.skops``) it holds a type that is not trusted.
    ImportError
        If the file is ``.skops`` and skops is not installed.

    Warnings
    --------
    Loading a pickle runs code that the file names: load ``.pkl`` and
    ``.pickle`` files only from sources you trust, and prefer ``.skops``.

    See Also
    --------
    save_model : Save a model.

    Examples
    --------
    >>> import tempfile, os
    >>> import numpy as np
    >>> from rmr_sklearn import RMRegressor
    >>> from rmr_sklearn.io import load_model, save_model
    >>> X = np.random.RandomState(0).uniform(size=(200, 2))
    >>> model = RMRegressor(n_components=20, random_state=0).fit(X, X[:, 0])
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     path = os.path.join(folder, "terrain.pkl")
    ...     save_model(model, path)
    ...     loaded = load_model(path)
    >>> type(loaded).__name__, loaded.stats_.n_samples
    ('RMRegressor', 200)
    """
    fmt = _dispatch(path, _MODEL_FORMATS, "model file")
    if not Path(path).is_file():
        raise FileNotFoundError(f"No model file at {os.fspath(path)!r}.")
    model = _load_skops(path) if fmt == "skops" else _load_pickle(path)
    from sklearn.base import BaseEstimator

    if not isinstance(model, BaseEstimator):
        raise ValueError(
            f"{os.fspath(path)} holds a {type(model).__name__}, not a model "
            "(a scikit-learn estimator)."
        )
    return model


def _skops_io(caller):
    try:
        import skops.io
    except ImportError as exc:
        raise ImportError(
            f"{caller} needs skops for .skops files; install it with pip install "
            '"rmr_sklearn[cli]" (or pip install skops), or use a .pkl file.'
        ) from exc
    return skops.io


def _trusted_model_types():
    """The names, as skops spells them, of rmr_sklearn's types in a model."""
    from rmr_sklearn._bagging import BaggedRMR
    from rmr_sklearn._cv import RMRegressorCV
    from rmr_sklearn._domain import Coverage, Domain
    from rmr_sklearn._mapping import RandomMappingFeatures
    from rmr_sklearn._model import FittedModel
    from rmr_sklearn._regressor import RMRegressor
    from rmr_sklearn._sgd import SGDState
    from rmr_sklearn._stats import SufficientStats

    types = (
        BaggedRMR,
        Coverage,
        Domain,
        FittedModel,
        RMRegressor,
        RMRegressorCV,
        RandomMappingFeatures,
        SGDState,
        SufficientStats,
    )
    return {f"{cls.__module__}.{cls.__qualname__}" for cls in types}


def _load_skops(path):
    import json
    import zipfile

    sio = _skops_io("load_model")
    try:
        untrusted = set(sio.get_untrusted_types(file=path))
    except (zipfile.BadZipFile, KeyError, json.JSONDecodeError) as exc:
        raise ValueError(
            f"{os.fspath(path)} is not a skops model file: {exc}."
        ) from exc
    refused = sorted(untrusted - _trusted_model_types())
    if refused:
        raise ValueError(
            f"{os.fspath(path)} holds types that load_model does not trust: "
            f"{', '.join(refused)}; it loads only rmr_sklearn's, numpy's and "
            "scikit-learn's. If you trust the file's source, review them with "
            "skops.io.get_untrusted_types and load it with skops.io.load."
        )
    try:
        # Exactly the types of ours that the file holds.
        return sio.load(path, trusted=sorted(untrusted))
    except Exception as exc:
        raise ValueError(
            f"{os.fspath(path)} could not be loaded by skops: {exc}"
        ) from exc


def _load_pickle(path):
    import pickle

    with open(path, "rb") as f:
        try:
            return pickle.load(f)
        # Bytes that are not a pickle fail in many ways.
        except Exception as exc:
            raise ValueError(
                f"{os.fspath(path)} is not a readable pickle of a model: "
                f"{type(exc).__name__}: {exc}"
            ) from exc
