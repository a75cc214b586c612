"""Point files: text tables, LAS and LAZ, PLY, read into a PointCloud."""

import csv
import operator
import re
import reprlib
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np

from rmr_sklearn.io._common import (
    GEOGRAPHIC_TYPE,
    PROJECTED_CS_TYPE,
    dispatch,
    is_epsg_key,
    require,
)

# Header names that read_xyz recognises for each axis, after lower-casing and
# dropping a trailing unit such as "(m)" or "[m]".
_AXIS_NAMES = {
    "x": ("x", "east", "easting", "eastings", "lon", "long", "longitude"),
    "y": ("y", "north", "northing", "northings", "lat", "latitude"),
    "z": ("z", "elevation", "elev", "height", "alt", "altitude"),
}
# Enough lines to see past a header and agree on a delimiter.
_SNIFF_LINES = 20


@dataclass(frozen=True, eq=False, repr=False)
class PointCloud:
    """Points read from a file by :func:`read_points` and the readers it calls.

    Attributes
    ----------
    X : ndarray of shape (n_points, 2)
        Coordinates x and y, float64.
    z : ndarray of shape (n_points,)
        Elevations, float64; NaN where a text file read with
        ``z_optional=True`` has none.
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
    return dispatch(path, _READERS, "point file")(path, **kwargs)


def read_xyz(path, *, columns=None, drop_nan=False, z_optional=False):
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
    - With ``z_optional``, a file of x and y alone (two columns, or a header
      that names no z) is read too, its z NaN: the points to predict at.

    Parameters
    ----------
    path : str or path-like
        A ``.xyz``, ``.txt`` or ``.csv`` file.
    columns : sequence of three int or str, default=None
        The x, y and z columns, as 0-based positions or header names; this
        overrides the rules above. With ``z_optional``, two give x and y.
    drop_nan : bool, default=False
        Drop rows whose x, y or z is NaN or missing, counting them in
        ``n_dropped``, instead of raising.
    z_optional : bool, default=False
        Read a file without z (see above), and let a row's z be NaN or
        missing: only a NaN x or y counts for ``drop_nan``.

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
        If the file has no data rows, fewer than three columns (two with
        ``z_optional``), a value that is not a number or infinite, or rows
        with NaN and ``drop_nan`` is False.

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
    layout = _sniff_text(path, 2 if z_optional else 3)
    positions = _column_positions(columns, layout, path, z_optional)
    read = [position for position in positions if position is not None]
    options = dict(
        sep=layout.sep,
        decimal=layout.decimal,
        header=None,
        skiprows=layout.skiprows,
        usecols=sorted(set(read)),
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
        raise ValueError(_non_number_message(path, options, read, exc)) from exc
    x, y, z = (
        np.full(len(table), np.nan) if position is None else table[position].to_numpy()
        for position in positions
    )
    return _point_cloud(
        path, "xyz", x, y, z, crs=None, drop_nan=drop_nan, z_optional=z_optional
    )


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
    laspy = require("laspy", "las", "read_las")
    path = _point_file(path)
    n_points = None
    try:
        with laspy.open(path) as reader:
            header = reader.header
            if header.are_points_compressed and not laspy.LazBackend.detect_available():
                raise ImportError(
                    f"{path} is compressed (LAZ) and laspy has no LAZ backend; "
                    'install one with pip install "rmr_sklearn[las]".'
                )
            n_points = header.point_count
            xyz = reader.read().xyz if n_points else None
    except laspy.errors.LaspyException as exc:
        raise ValueError(f"{path} is not a readable LAS or LAZ file: {exc}") from exc
    except Exception as exc:
        # A file cut short: its points' buffer is smaller than the header
        # says (numpy's ValueError), or the LAZ decoder runs out (lazrs').
        if not isinstance(exc, ValueError) and not type(exc).__module__.startswith(
            "lazrs"
        ):
            raise
        announced = "" if n_points is None else f" the {n_points} points of"
        raise ValueError(
            f"{path} is not a readable LAS or LAZ file (truncated or damaged? it "
            f"does not hold{announced} its header): {exc}"
        ) from exc
    if not n_points:
        raise ValueError(f"{path} has no points.")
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
    plyfile = require("plyfile", "ply", "read_ply")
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


# -- helpers -------------------------------------------------------------------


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


def _sniff_text(path, min_columns=3):
    """The delimiter, decimal mark and header of a text point file of at
    least ``min_columns`` columns."""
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
    if n_columns < min_columns:
        line = sample[1][0] if is_header else sample[0][0]
        name = {"\t": "tab", r"\s+": "whitespace"}.get(sep, repr(sep))
        needed = "x, y and z need three" if min_columns == 3 else "x and y need two"
        raise ValueError(
            f"{path} has {n_columns} column(s) on line {line} (delimiter: "
            f"{name}); {needed}. Add the missing column, or separate the values "
            "by commas, semicolons, tabs or spaces if they are there."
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


def _column_positions(columns, layout, path, z_optional=False):
    """The 0-based positions of x, y and z (z None: a file without one, read
    with ``z_optional``)."""
    names = None if layout.names is None else [_column_name(n) for n in layout.names]
    first = (0, 1, 2 if layout.n_columns > 2 else None)
    if columns is None:
        if names is None:
            return first
        found = {
            axis: next((i for i, n in enumerate(names) if n in aliases), None)
            for axis, aliases in _AXIS_NAMES.items()
        }
        missing = [axis for axis, i in found.items() if i is None]
        if len(missing) == 3:
            return first
        if z_optional and missing == ["z"]:
            return found["x"], found["y"], None
        if missing:
            raise ValueError(
                f"{path}: the header {layout.names} names no {' or '.join(missing)} "
                "column; pass columns=(x, y, z) as header names or positions."
            )
        return tuple(found.values())
    sizes = (2, 3) if z_optional else (3,)
    if isinstance(columns, str) or len(columns) not in sizes:
        what = "x and y, and z when there is one" if z_optional else "x, y and z"
        raise ValueError(
            f"columns must give {' or '.join(map(str, sizes))} columns, {what}; got "
            f"{columns!r}."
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
    if len(set(positions)) < len(positions):
        raise ValueError(
            f"columns must name a different column for each of x, y and z; got "
            f"{columns!r}."
        )
    return (*positions, None)[:3]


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


def short_crs(crs):
    """A coordinate system's short name: ``"EPSG:32616"`` when it has an
    EPSG code, else the name a WKT gives it; None for None.

    A point file's ``crs`` is often a WKT record of thousands of characters
    (a LAS file's, a ``.prj``'s); this is how to show it. pyproj (in the
    ``las`` extra) finds the code of any WKT; without it the code is taken
    from the WKT's outermost ``AUTHORITY["EPSG", ...]`` or ``ID["EPSG", ...]``.

    Parameters
    ----------
    crs : str or None
        ``"EPSG:nnnn"`` or a WKT string, as :attr:`PointCloud.crs` holds.

    Returns
    -------
    name : str or None

    Examples
    --------
    >>> from rmr_sklearn.io import short_crs
    >>> short_crs('PROJCS["WGS 84 / UTM zone 16N",GEOGCS["WGS 84",'
    ...           'AUTHORITY["EPSG","4326"]],AUTHORITY["EPSG","32616"]]')
    'EPSG:32616'
    >>> short_crs("epsg:4326"), short_crs(None)
    ('EPSG:4326', None)
    """
    if crs is None:
        return None
    text = str(crs).strip()
    match = re.fullmatch(r"EPSG:\s*(\d+)", text, flags=re.IGNORECASE)
    if match:
        return f"EPSG:{match.group(1)}"
    parsed = _pyproj_crs(text)
    code = None if parsed is None else parsed.to_epsg()
    if code is not None:
        return f"EPSG:{code}"
    # The outermost identifier is the WKT's last (WKT1 and WKT2 put it at the
    # end of the top-level node).
    codes = re.findall(
        r'(?:AUTHORITY|ID)\[\s*"EPSG"\s*,\s*"?(\d+)"?\s*\]\s*\]\s*$', text
    )
    if codes:
        return f"EPSG:{codes[-1]}"
    if parsed is not None:
        return parsed.name
    name = re.match(r'\s*\w+\[\s*"([^"]*)"', text)
    return name.group(1) if name else reprlib.repr(text)


def _pyproj_crs(text):
    """pyproj's reading of a CRS, or None (no pyproj, or not a CRS)."""
    try:
        import pyproj
    except ImportError:
        return None
    try:
        return pyproj.CRS.from_user_input(text)
    except pyproj.exceptions.CRSError:
        return None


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
            for key in (PROJECTED_CS_TYPE, GEOGRAPHIC_TYPE):
                if is_epsg_key(codes.get(key)):
                    return f"EPSG:{codes[key]}"
    return None


def _point_cloud(path, fmt, x, y, z, *, crs, drop_nan, z_optional=False):
    """The NaN and infinity rules and the result, shared by the readers."""
    X = np.column_stack([x, y]).astype(np.float64, copy=False)
    z = np.array(z, dtype=np.float64)
    infinite = int((np.isinf(X).any(axis=1) | np.isinf(z)).sum())
    if infinite:
        raise ValueError(
            f"{path}: {infinite} of {len(z)} rows have an infinite x, y or z; "
            "remove them or set them to NaN."
        )
    nan = np.isnan(X).any(axis=1) | (False if z_optional else np.isnan(z))
    n_dropped = int(nan.sum())
    if n_dropped and not drop_nan:
        axes = "x or y" if z_optional else "x, y or z"
        raise ValueError(
            f"{path}: {n_dropped} of {len(z)} rows have a NaN or missing {axes}; "
            "pass drop_nan=True to drop them."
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


_READERS = {
    ".xyz": read_xyz,
    ".txt": read_xyz,
    ".csv": read_xyz,
    ".las": read_las,
    ".laz": read_las,
    ".ply": read_ply,
}
