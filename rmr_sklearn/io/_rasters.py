"""Grid writers: GeoTIFF, ESRI ASCII grid, numpy array and hillshaded PNG."""

import math
import re
import warnings
from typing import NamedTuple

import numpy as np

from rmr_sklearn.io._common import (
    GEOGRAPHIC_TYPE,
    GT_MODEL_TYPE,
    GT_RASTER_TYPE,
    MODEL_GEOGRAPHIC,
    MODEL_PROJECTED,
    PROJECTED_CS_TYPE,
    RASTER_PIXEL_IS_AREA,
    dispatch,
    is_epsg_key,
    require,
)
from rmr_sklearn.io._safe import atomic_write


def write_grid(path, z, xs, ys, **kwargs):
    """Write a grid, choosing the format by the file's extension.

    Every writer writes a new file beside ``path`` and renames it into place
    once it is complete: if writing fails, a file already at ``path`` is left
    as it was.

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
    writer = dispatch(path, _WRITERS, "grid file")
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
    with atomic_write(path, "w") as f:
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
    tifffile = require("tifffile", "geotiff", "write_geotiff")
    grid = _north_up(z, xs, ys)
    keys = [(GT_RASTER_TYPE, 0, 1, RASTER_PIXEL_IS_AREA)]
    code = _epsg_code(crs)
    if code is not None:
        geographic = 4000 <= code <= 4999
        model = MODEL_GEOGRAPHIC if geographic else MODEL_PROJECTED
        key = GEOGRAPHIC_TYPE if geographic else PROJECTED_CS_TYPE
        keys = [(GT_MODEL_TYPE, 0, 1, model), *keys, (key, 0, 1, code)]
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
    with atomic_write(path) as f:
        tifffile.imwrite(
            f, grid.values, photometric="minisblack", metadata=None, extratags=tags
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
    with atomic_write(path) as f:
        np.save(f, np.asarray(z))


# The percentiles of the finite cells that the PNG's colour scale spans.
COLOUR_PERCENTILES = (1.0, 99.0)


def write_hillshade_png(path, z, xs, ys):
    """Write a hillshaded, colour-relief PNG of the grid, north up.

    One pixel per cell: matplotlib's ``LightSource`` (sun from the north-west,
    45 degrees up, slopes from the true cell sizes) shades the ``terrain``
    colour map, spread over the 1st to 99th percentiles of the finite cells
    (cells beyond them take its end colours); missing (NaN) cells are
    transparent.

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
    matplotlib = require("matplotlib", "examples", "write_hillshade_png")
    from matplotlib.colors import LightSource
    from matplotlib.image import imsave

    grid = _north_up(z, xs, ys)
    values = grid.values.astype(np.float64)
    missing = np.isnan(values)
    if missing.all():
        raise ValueError("z has no finite value to shade.")
    # The mean keeps the slopes beside the gaps calm; the colours spread over
    # the 1st to 99th percentiles, so that a few wild cells (an unmasked hole)
    # do not wash out the terrain.
    filled = np.where(missing, values[~missing].mean(), values)
    vmin, vmax = np.percentile(values[~missing], COLOUR_PERCENTILES)
    if not vmax > vmin:
        vmin, vmax = None, None  # a flat grid: matplotlib's own scale
    rgba = LightSource(azdeg=315, altdeg=45).shade(
        filled,
        cmap=matplotlib.colormaps["terrain"],
        dx=grid.dx,
        dy=grid.dy,
        vmin=vmin,
        vmax=vmax,
    )
    rgba[missing, 3] = 0.0
    with atomic_write(path) as f:
        imsave(f, rgba, format="png")


# -- helpers -------------------------------------------------------------------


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
    if not is_epsg_key(code):
        raise ValueError(
            f"EPSG code {code} cannot be written as a GeoTIFF key, which holds "
            "codes 1024 to 32766; pass one in that range."
        )
    return code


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


_WRITERS = {
    ".tif": write_geotiff,
    ".tiff": write_geotiff,
    ".asc": write_ascii_grid,
    ".npy": write_npy,
    ".png": write_hillshade_png,
}
