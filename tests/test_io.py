import errno
import os
import pickle
import stat
import sys
import zipfile

import numpy as np
import pytest

from rmr_sklearn import (
    BaggedRMR,
    BlockKFold,
    RandomMappingFeatures,
    RMRegressor,
    RMRegressorCV,
)
from rmr_sklearn._registry import model_classes, type_name
from rmr_sklearn.io import (
    PointCloud,
    load_model,
    read_las,
    read_ply,
    read_points,
    read_xyz,
    save_model,
    write_ascii_grid,
    write_geotiff,
    write_grid,
    write_hillshade_png,
    write_npy,
)
from rmr_sklearn.io._safe import atomic_write

POINTS = np.array(
    [
        [500000.5, 4100000.25, 312.5],
        [500001.0, 4100001.0, 313.0],
        [500002.25, 4100000.5, 311.75],
    ]
)
WKT = (
    'PROJCS["WGS 84 / UTM zone 17N",GEOGCS["WGS 84",DATUM["WGS_1984",'
    'SPHEROID["WGS 84",6378137,298.257223563]],PRIMEM["Greenwich",0],'
    'UNIT["degree",0.0174532925199433]],PROJECTION["Transverse_Mercator"],'
    'UNIT["metre",1],AUTHORITY["EPSG","32617"]]'
)


def _write_text(path, text):
    path.write_text(text)
    return path


def _table(points, sep, header=None):
    lines = [] if header is None else [sep.join(header)]
    lines += [sep.join(repr(float(v)) for v in row) for row in points]
    return "\n".join(lines) + "\n"


def _assert_points(cloud, points=POINTS):
    assert isinstance(cloud, PointCloud)
    assert cloud.X.dtype == cloud.z.dtype == np.float64
    np.testing.assert_array_equal(cloud.X, points[:, :2])
    np.testing.assert_array_equal(cloud.z, points[:, 2])


# -- text ---------------------------------------------------------------------


@pytest.mark.parametrize("sep", [",", ";", " ", "\t"])
@pytest.mark.parametrize("header", [None, ("x", "y", "z")])
def test_read_xyz_detects_the_delimiter_and_header(tmp_path, sep, header):
    path = _write_text(tmp_path / "cloud.txt", _table(POINTS, sep, header))
    cloud = read_xyz(path)
    _assert_points(cloud)
    assert (cloud.crs, cloud.n_dropped, cloud.format) == (None, 0, "xyz")
    assert cloud.path == str(path)


def test_read_xyz_skips_comments_blank_lines_padding_and_extra_fields(tmp_path):
    text = "# survey 2024\n\n  500000.5   4100000.25 312.5 7\n" + _table(
        POINTS[1:], " "
    )
    cloud = read_xyz(_write_text(tmp_path / "cloud.xyz", text + "# end\n"))
    _assert_points(cloud)


def test_read_xyz_picks_columns_by_header_name(tmp_path):
    header = ("id", "Elevation (m)", "NORTHING", "Easting", "intensity")
    rows = np.column_stack([np.arange(3), POINTS[:, [2, 1, 0]], np.ones(3)])
    cloud = read_xyz(_write_text(tmp_path / "cloud.csv", _table(rows, ",", header)))
    _assert_points(cloud)


def test_read_xyz_columns_override_by_position_or_name(tmp_path):
    rows = POINTS[:, [2, 0, 1]]  # z, x, y
    plain = _write_text(tmp_path / "plain.xyz", _table(rows, " "))
    _assert_points(read_xyz(plain, columns=(1, 2, 0)))
    named = _write_text(tmp_path / "named.csv", _table(rows, ",", ("h", "a", "b")))
    _assert_points(read_xyz(named, columns=("A", "b", "h")))


@pytest.mark.parametrize(
    "columns, message",
    [
        (("x", "y", "z"), "no header line"),
        ((0, 1, 3), "has 3 columns"),
        ((0, 1), "3 columns"),
        ((0, 1, 0), "a different column for each"),
    ],
)
def test_read_xyz_bad_columns(tmp_path, columns, message):
    path = _write_text(tmp_path / "cloud.xyz", _table(POINTS, " "))
    with pytest.raises(ValueError, match=message):
        read_xyz(path, columns=columns)


def test_read_xyz_header_naming_some_axes_asks_for_columns(tmp_path):
    path = _write_text(tmp_path / "cloud.csv", _table(POINTS, ",", ("x", "y", "v")))
    with pytest.raises(ValueError, match=r"names no z column.*columns="):
        read_xyz(path)
    with pytest.raises(ValueError, match="no column 'q'"):
        read_xyz(path, columns=("x", "y", "q"))
    # A header that names no axis: the first three columns.
    other = _write_text(tmp_path / "other.csv", _table(POINTS, ",", ("a", "b", "c")))
    _assert_points(read_xyz(other))


def test_read_xyz_semicolons_with_decimal_commas(tmp_path):
    text = "x;y;z\n" + "".join(
        ";".join(repr(float(v)).replace(".", ",") for v in row) + "\n" for row in POINTS
    )
    _assert_points(read_xyz(_write_text(tmp_path / "cloud.csv", text)))


def test_read_xyz_nan_rows_raise_or_are_dropped(tmp_path):
    text = "x,y,z\n1,2,3\n4,nan,6\n7,8,\n10,11,12\n"
    path = _write_text(tmp_path / "cloud.csv", text)
    with pytest.raises(ValueError, match=r"2 of 4 rows have a NaN.*drop_nan=True"):
        read_xyz(path)
    cloud = read_xyz(path, drop_nan=True)
    assert cloud.n_dropped == 2
    np.testing.assert_array_equal(cloud.X, [[1, 2], [10, 11]])
    np.testing.assert_array_equal(cloud.z, [3, 12])
    only_nan = _write_text(tmp_path / "nan.xyz", "1 2 nan\n")
    with pytest.raises(ValueError, match="no points without NaN"):
        read_xyz(only_nan, drop_nan=True)


def test_read_xyz_infinite_values_are_refused(tmp_path):
    path = _write_text(tmp_path / "cloud.xyz", "1 2 3\n4 inf 6\n7 8 -inf\n")
    with pytest.raises(ValueError, match="2 of 3 rows have an infinite x, y or z"):
        read_xyz(path, drop_nan=True)


def test_read_xyz_without_z_where_it_is_optional(tmp_path):
    # The points to predict at: two columns, a header of x and y, or a z
    # column with gaps, which drop_nan does not count.
    xy = np.array([[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]])
    for name, text in [
        ("two.xyz", "1 2\n3 4\n5 6\n"),
        ("header.csv", "y,x\n2,1\n4,3\n6,5\n"),
        ("gaps.csv", "x,y,z\n1,2,\n3,4,7\n5,6,nan\n"),
    ]:
        path = _write_text(tmp_path / name, text)
        cloud = read_xyz(path, z_optional=True)
        np.testing.assert_array_equal(cloud.X, xy)
        assert cloud.n_dropped == 0
        if name == "gaps.csv":
            np.testing.assert_array_equal(cloud.z, [np.nan, 7.0, np.nan])
        else:
            assert np.isnan(cloud.z).all()
            with pytest.raises(ValueError, match="z"):
                read_xyz(path)
    two = tmp_path / "two.xyz"
    np.testing.assert_array_equal(
        read_xyz(two, columns=(1, 0), z_optional=True).X, xy[:, ::-1]
    )
    with pytest.raises(ValueError, match="x and y need two"):
        read_xyz(_write_text(tmp_path / "one.xyz", "1\n2\n"), z_optional=True)


@pytest.mark.parametrize(
    "text, error, message",
    [
        ("", ValueError, "empty"),
        ("# only a comment\n\n", ValueError, "empty"),
        ("x y z\n", ValueError, "header line but no data rows"),
        ("1,2\n3,4\n", ValueError, r"2 column\(s\) on line 1"),
        ('1,2,3\n4,5,"6\n7,8,9\n', ValueError, "could not be parsed.*quotes"),
        ("1 2 3\n\x00\x01\x02 4\n", ValueError, "binary"),
    ],
)
def test_read_xyz_malformed_files(tmp_path, text, error, message):
    path = _write_text(tmp_path / "cloud.xyz", text)
    with pytest.raises(error, match=message):
        read_xyz(path)


def test_read_xyz_names_the_line_of_a_non_number(tmp_path):
    text = "x,y,z\n1,2,3\n# a comment\n\n4,5,6\n7,oops,9\n"
    path = _write_text(tmp_path / "cloud.csv", text)
    with pytest.raises(ValueError, match=r"line 6 has 'oops' in column 1"):
        read_xyz(path)


def test_read_xyz_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="nowhere.xyz"):
        read_xyz(tmp_path / "nowhere.xyz")


def test_read_xyz_takes_the_crs_of_a_prj_beside_it(tmp_path):
    path = _write_text(tmp_path / "cloud.xyz", _table(POINTS, " "))
    assert read_xyz(path).crs is None
    _write_text(tmp_path / "cloud.prj", WKT + "\n")
    assert read_xyz(path).crs == WKT


# -- LAS, LAZ, PLY ------------------------------------------------------------


def _write_las(path, *, version, point_format, points=POINTS, vlrs=()):
    laspy = pytest.importorskip("laspy")
    las = laspy.create(point_format=point_format, file_version=version)
    las.header.offsets = [500000.0, 4100000.0, 0.0]
    las.header.scales = [0.001] * 3
    las.x, las.y, las.z = points.T
    las.header.vlrs.extend(vlrs)
    las.write(path)
    return path


def _wkt_vlr():
    from laspy.vlrs.known import WktCoordinateSystemVlr

    return WktCoordinateSystemVlr(WKT)


@pytest.mark.parametrize("version, point_format", [("1.2", 3), ("1.4", 6)])
def test_read_las_round_trip_with_a_wkt(tmp_path, version, point_format):
    path = tmp_path / "tile.las"
    _write_las(path, version=version, point_format=point_format, vlrs=[_wkt_vlr()])
    cloud = read_las(path)
    _assert_points(cloud)
    assert (cloud.crs, cloud.format, cloud.n_dropped) == (WKT, "las", 0)


def test_read_laz_round_trip(tmp_path):
    pytest.importorskip("lazrs")
    path = tmp_path / "tile.laz"
    _write_las(path, version="1.4", point_format=6, vlrs=[_wkt_vlr()])
    cloud = read_points(path)
    _assert_points(cloud)
    assert (cloud.crs, cloud.format) == (WKT, "laz")


def test_read_laz_without_a_backend_names_the_extra(tmp_path, monkeypatch):
    pytest.importorskip("lazrs")
    laspy = pytest.importorskip("laspy")
    path = _write_las(tmp_path / "tile.laz", version="1.4", point_format=6)
    monkeypatch.setattr(laspy.LazBackend, "detect_available", lambda: ())
    with pytest.raises(ImportError, match=r"rmr_sklearn\[las\]"):
        read_las(path)


def test_read_las_crs_from_geotiff_keys(tmp_path):
    pytest.importorskip("laspy")
    from laspy.vlrs.known import GeoKeyDirectoryVlr, GeoKeyEntryStruct

    keys = GeoKeyDirectoryVlr()
    # Model type projected, a geographic base, and the projected system.
    keys.geo_keys = [
        GeoKeyEntryStruct(1024, 0, 1, 1),
        GeoKeyEntryStruct(2048, 0, 1, 4326),
        GeoKeyEntryStruct(3072, 0, 1, 32617),
    ]
    keys.geo_keys_header.number_of_keys = 3
    path = _write_las(tmp_path / "tile.las", version="1.2", point_format=3, vlrs=[keys])
    assert read_las(path).crs == "EPSG:32617"


def test_read_las_errors(tmp_path):
    pytest.importorskip("laspy")
    empty = _write_las(
        tmp_path / "empty.las", version="1.2", point_format=3, points=np.empty((0, 3))
    )
    with pytest.raises(ValueError, match="has no points"):
        read_las(empty)
    text = _write_text(tmp_path / "text.las", "1 2 3\n")
    with pytest.raises(ValueError, match="not a readable LAS or LAZ file"):
        read_las(text)
    with pytest.raises(FileNotFoundError, match="nowhere.las"):
        read_las(tmp_path / "nowhere.las")


@pytest.mark.parametrize("suffix", [".las", ".laz"])
def test_a_truncated_las_file_says_so(tmp_path, suffix):
    # Its points' buffer ends before the count its header gives: numpy's
    # and lazrs' errors, as a ValueError naming the file.
    if suffix == ".laz":
        pytest.importorskip("lazrs")
    rng = np.random.RandomState(0)
    points = np.column_stack(
        [rng.uniform(0, 1000, (5000, 2)), rng.uniform(0, 50, 5000)]
    )
    points += [500000.0, 4100000.0, 0.0]
    whole = _write_las(
        tmp_path / f"whole{suffix}", version="1.4", point_format=6, points=points
    )
    cut = tmp_path / f"cut{suffix}"
    cut.write_bytes(whole.read_bytes()[: whole.stat().st_size // 2])
    with pytest.raises(
        ValueError, match=r"cut\..*\(truncated or damaged.* 5000 points"
    ):
        read_las(cut)


def _vertices(points=POINTS, names=("x", "y", "z")):
    return np.array(
        [tuple(row) for row in points], dtype=[(name, "f8") for name in names]
    )


@pytest.mark.parametrize("text", [True, False])
def test_read_ply_ascii_and_binary(tmp_path, text):
    plyfile = pytest.importorskip("plyfile")
    vertex = plyfile.PlyElement.describe(_vertices(), "vertex")
    face = plyfile.PlyElement.describe(
        np.array([([0, 1, 2],)], dtype=[("vertex_indices", "i4", (3,))]), "face"
    )
    path = tmp_path / "mesh.ply"
    plyfile.PlyData([vertex, face], text=text).write(path)
    cloud = read_ply(path)
    _assert_points(cloud)
    assert (cloud.crs, cloud.format) == (None, "ply")


def test_read_ply_errors_name_what_is_there(tmp_path):
    plyfile = pytest.importorskip("plyfile")
    path = tmp_path / "mesh.ply"
    vertex = _vertices(names=("a", "b", "c"))
    plyfile.PlyData([plyfile.PlyElement.describe(vertex, "vertex")]).write(path)
    with pytest.raises(ValueError, match=r"properties \['a', 'b', 'c'\]"):
        read_ply(path)
    plyfile.PlyData([plyfile.PlyElement.describe(_vertices(), "point")]).write(path)
    with pytest.raises(ValueError, match=r"no vertex element.*\['point'\]"):
        read_ply(path)
    empty = plyfile.PlyElement.describe(_vertices(np.empty((0, 3))), "vertex")
    plyfile.PlyData([empty]).write(path)
    with pytest.raises(ValueError, match="has no points"):
        read_ply(path)
    with pytest.raises(ValueError, match="not a readable PLY file"):
        read_ply(_write_text(tmp_path / "text.ply", "1 2 3\n"))


@pytest.mark.parametrize(
    "reader, module, extra",
    [(read_las, "laspy", "las"), (read_ply, "plyfile", "ply")],
)
def test_readers_name_their_extra(tmp_path, monkeypatch, reader, module, extra):
    monkeypatch.setitem(sys.modules, module, None)  # makes the import fail
    with pytest.raises(ImportError, match=rf'pip install "rmr_sklearn\[{extra}\]"'):
        reader(tmp_path / "cloud")


def test_read_points_dispatches_on_the_extension(tmp_path):
    path = _write_text(tmp_path / "cloud.CSV", _table(POINTS, ","))
    _assert_points(read_points(path, columns=(0, 1, 2)))
    with pytest.raises(ValueError, match=r"'\.asc'.*\.xyz, \.txt, \.csv, \.las"):
        read_points(tmp_path / "dem.asc")


# -- grids --------------------------------------------------------------------

XS = 500000.0 + 10.0 * np.arange(4)  # cell centres, 10 m apart
YS = 4100000.0 + 10.0 * np.arange(3)  # increasing: row 0 is the south


def _grid():
    z = np.arange(12.0).reshape(3, 4) + 300.0
    z[0, 0] = np.nan
    return z


def _read_ascii_grid(path):
    lines = path.read_text().splitlines()
    header = {k: v for k, v in (line.split() for line in lines[:6])}
    return header, np.loadtxt(lines[6:], ndmin=2)


@pytest.mark.parametrize("flip", [False, True])
def test_ascii_grid_round_trip_is_north_up(tmp_path, flip):
    z, ys = (_grid()[::-1], YS[::-1]) if flip else (_grid(), YS)
    path = tmp_path / "dem.asc"
    write_ascii_grid(path, z, XS, ys, nodata=-1.0)
    header, values = _read_ascii_grid(path)
    assert header == {
        "ncols": "4",
        "nrows": "3",
        "xllcorner": "499995.0",
        "yllcorner": "4099995.0",
        "cellsize": "10.0",
        "NODATA_value": "-1.0",
    }
    expected = _grid()[::-1]
    np.testing.assert_array_equal(values, np.where(np.isnan(expected), -1, expected))


def test_ascii_grid_needs_square_cells_and_a_finite_nodata(tmp_path):
    with pytest.raises(ValueError, match="square cells"):
        write_ascii_grid(tmp_path / "dem.asc", _grid(), XS, 2 * YS)
    with pytest.raises(ValueError, match="nodata must be a finite"):
        write_ascii_grid(tmp_path / "dem.asc", _grid(), XS, YS, nodata=np.nan)


@pytest.mark.parametrize(
    "z, xs, ys, message",
    [
        (np.ones((4, 3)), XS, YS, r"shape \(4, 3\).*\(3, 4\)"),
        (np.ones((3, 4)), [0.0, 1.0, 3.0, 4.0], YS, "xs must be evenly spaced"),
        (np.ones((3, 4)), XS, [0.0, 0.0, 0.0], "ys must be evenly spaced"),
        (np.ones((1, 4)), XS, [0.0], "at least two"),
    ],
)
def test_writers_check_the_grid(tmp_path, z, xs, ys, message):
    with pytest.raises(ValueError, match=message):
        write_grid(tmp_path / "dem.asc", z, xs, ys)


def _geotiff(path):
    tifffile = pytest.importorskip("tifffile")
    with tifffile.TiffFile(path) as tif:
        page = tif.pages[0]
        tags = {code: page.tags[code].value for code in (33550, 33922, 34735, 42113)}
        return page.asarray(), tags


@pytest.mark.parametrize(
    "crs, model, key",
    [("EPSG:32617", 1, 3072), (4326, 2, 2048), ("epsg:4269", 2, 2048)],
)
def test_geotiff_round_trip(tmp_path, crs, model, key):
    pytest.importorskip("tifffile")
    path = tmp_path / "dem.tif"
    write_geotiff(path, _grid(), XS, YS, crs=crs)
    data, tags = _geotiff(path)
    assert data.dtype == np.float64
    np.testing.assert_array_equal(data, _grid()[::-1])  # north up
    assert tags[33550] == (10.0, 10.0, 0.0)
    assert tags[33922] == (0.0, 0.0, 0.0, 499995.0, 4100025.0, 0.0)
    code = int(str(crs).rsplit(":", 1)[-1])
    # Version 1.1.0 with 3 keys: model type, PixelIsArea, the CRS.
    assert tags[34735] == (
        1,
        1,
        0,
        3,
        1024,
        0,
        1,
        model,
        1025,
        0,
        1,
        1,
        key,
        0,
        1,
        code,
    )
    assert tags[42113] == "nan"


def test_geotiff_keeps_float32_and_needs_no_crs(tmp_path):
    pytest.importorskip("tifffile")
    path = tmp_path / "dem.tiff"
    write_grid(path, _grid().astype(np.float32), XS, YS[::-1])
    data, tags = _geotiff(path)
    assert data.dtype == np.float32
    np.testing.assert_array_equal(data, _grid().astype(np.float32))
    assert tags[34735] == (1, 1, 0, 1, 1025, 0, 1, 1)


def test_geotiff_wkt_without_pyproj_warns_and_keeps_the_transform(
    tmp_path, monkeypatch
):
    pytest.importorskip("tifffile")
    monkeypatch.setitem(sys.modules, "pyproj", None)
    path = tmp_path / "dem.tif"
    with pytest.warns(UserWarning, match=r"without a CRS.*pip install pyproj"):
        write_geotiff(path, _grid(), XS, YS, crs=WKT)
    _, tags = _geotiff(path)
    assert tags[33922][3:5] == (499995.0, 4100025.0)
    assert tags[34735] == (1, 1, 0, 1, 1025, 0, 1, 1)


def test_geotiff_wkt_is_encoded_by_its_epsg_code(tmp_path, monkeypatch):
    pytest.importorskip("tifffile")

    class CRS:  # what write_geotiff asks of pyproj
        @staticmethod
        def from_wkt(wkt):
            return CRS(wkt)

        def __init__(self, wkt):
            self.wkt = wkt

        def to_epsg(self):
            return 32617 if self.wkt == WKT else None

    monkeypatch.setitem(sys.modules, "pyproj", type(sys)("pyproj"))
    monkeypatch.setattr(sys.modules["pyproj"], "CRS", CRS, raising=False)
    path = tmp_path / "dem.tif"
    write_geotiff(path, _grid(), XS, YS, crs=WKT)
    assert _geotiff(path)[1][34735][-4:] == (3072, 0, 1, 32617)
    with pytest.warns(UserWarning, match="finds no EPSG code"):
        write_geotiff(path, _grid(), XS, YS, crs='LOCAL_CS["site"]')


@pytest.mark.parametrize(
    "crs, error, message",
    [(900913, ValueError, "1024 to 32766"), (2.5, TypeError, "crs must be")],
)
def test_geotiff_bad_crs(tmp_path, crs, error, message):
    pytest.importorskip("tifffile")
    with pytest.raises(error, match=message):
        write_geotiff(tmp_path / "dem.tif", _grid(), XS, YS, crs=crs)


def test_hillshade_png_is_north_up_with_transparent_gaps(tmp_path):
    pytest.importorskip("matplotlib")
    from matplotlib.image import imread

    path = tmp_path / "dem.png"
    write_hillshade_png(path, _grid(), XS, YS)
    image = imread(path)
    assert image.shape == (3, 4, 4)
    # The NaN cell is the south-west corner: the last row of a north-up image.
    assert image[2, 0, 3] == 0 and (image[..., 3] > 0).sum() == 11
    with pytest.raises(ValueError, match="no finite value"):
        write_hillshade_png(path, np.full((3, 4), np.nan), XS, YS)


def test_write_npy_keeps_the_grid_as_given(tmp_path):
    path = tmp_path / "dem.npy"
    write_npy(path, _grid())
    np.testing.assert_array_equal(np.load(path), _grid())


def test_write_grid_dispatches_on_the_extension(tmp_path):
    write_grid(tmp_path / "dem.ASC", _grid(), XS, YS)
    assert _read_ascii_grid(tmp_path / "dem.ASC")[0]["ncols"] == "4"
    write_grid(tmp_path / "dem.npy", _grid(), XS, YS)
    np.testing.assert_array_equal(np.load(tmp_path / "dem.npy"), _grid())
    with pytest.raises(ValueError, match=r"'\.jpg'.*\.tif, \.tiff, \.asc"):
        write_grid(tmp_path / "dem.jpg", _grid(), XS, YS)


@pytest.mark.parametrize(
    "name, module, extra",
    [("dem.tif", "tifffile", "geotiff"), ("dem.png", "matplotlib", "examples")],
)
def test_writers_name_their_extra(tmp_path, monkeypatch, name, module, extra):
    monkeypatch.setitem(sys.modules, module, None)
    with pytest.raises(ImportError, match=rf'pip install "rmr_sklearn\[{extra}\]"'):
        write_grid(tmp_path / name, _grid(), XS, YS)


# -- safe writes --------------------------------------------------------------


def _fail_half_way(*args, **kwargs):
    """A writer that stops after a few bytes, as on a full disk."""
    file = next(
        a for a in args if isinstance(a, (str, os.PathLike)) or hasattr(a, "write")
    )
    if isinstance(file, (str, os.PathLike)):
        with open(file, "wb") as f:
            f.write(b"half")
    else:
        # A file's mode says text or bytes; a buffer (BytesIO) takes bytes.
        file.write(b"half" if "b" in getattr(file, "mode", "b") else "half")
    raise OSError(errno.ENOSPC, "No space left on device")


@pytest.mark.parametrize(
    "name, module, function",
    [
        ("dem.asc", "numpy", "savetxt"),
        ("dem.tif", "tifffile", "imwrite"),
        ("dem.npy", "numpy", "save"),
        ("dem.png", "matplotlib.image", "imsave"),
    ],
)
def test_a_failed_grid_write_keeps_the_old_file(
    tmp_path, monkeypatch, name, module, function
):
    module = pytest.importorskip(module)
    path = tmp_path / name
    path.write_bytes(b"the old grid")
    monkeypatch.setattr(module, function, _fail_half_way)
    with pytest.raises(OSError, match="No space left"):
        write_grid(path, _grid(), XS, YS)
    assert path.read_bytes() == b"the old grid"
    assert os.listdir(tmp_path) == [name]  # no temporary file left behind


def test_write_npy_of_a_ragged_grid_keeps_the_old_file(tmp_path):
    path = tmp_path / "dem.npy"
    write_npy(path, _grid())
    with pytest.raises(ValueError, match="inhomogeneous"):
        write_npy(path, [[1.0, 2.0], [3.0]])
    np.testing.assert_array_equal(np.load(path), _grid())
    assert os.listdir(tmp_path) == ["dem.npy"]


def test_atomic_write_permissions(tmp_path):
    old = os.umask(0o027)
    try:
        with atomic_write(tmp_path / "new.txt", "w") as f:
            f.write("new")
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "new.txt").stat().st_mode) == 0o640
    kept = tmp_path / "kept.txt"
    kept.write_text("old")
    kept.chmod(0o604)
    with atomic_write(kept, "w") as f:
        f.write("new")
    assert kept.read_text() == "new"
    assert stat.S_IMODE(kept.stat().st_mode) == 0o604


def test_atomic_write_replaces_the_file_a_link_points_to(tmp_path):
    target = tmp_path / "real.txt"
    target.write_text("old")
    link = tmp_path / "link.txt"
    link.symlink_to(target)
    with atomic_write(link, "w") as f:
        f.write("new")
    assert link.is_symlink() and target.read_text() == "new"


def test_atomic_write_refuses_a_folder_and_cleans_up_after_ctrl_c(tmp_path):
    (tmp_path / "folder").mkdir()
    with pytest.raises(IsADirectoryError):
        with atomic_write(tmp_path / "folder"):
            pass
    with pytest.raises(KeyboardInterrupt):
        with atomic_write(tmp_path / "grid.npy") as f:
            f.write(b"half")
            raise KeyboardInterrupt
    assert os.listdir(tmp_path) == ["folder"]


def test_atomic_write_errors_name_the_file_asked_for(tmp_path):
    path = tmp_path / "none" / "dem.npy"
    with pytest.raises(FileNotFoundError) as error:
        write_npy(path, _grid())
    assert error.value.filename == str(path)


# -- model files --------------------------------------------------------------


def _small_model(**params):
    rng = np.random.RandomState(0)
    X = rng.uniform(size=(60, 2))
    params = {"n_components": 5, "weight_scale": 1.0, "alpha": 1.0, **params}
    return RMRegressor(**params).fit(X, X[:, 0])


def test_a_model_that_cannot_be_pickled_keeps_the_old_file(tmp_path):
    path = tmp_path / "m.pkl"
    save_model(_small_model(), path)
    saved = path.read_bytes()
    with pytest.raises((pickle.PicklingError, AttributeError), match="lambda"):
        save_model(_small_model(activation=lambda z: z), path)
    assert path.read_bytes() == saved
    assert os.listdir(tmp_path) == ["m.pkl"]


def test_a_failed_skops_save_keeps_the_old_file(tmp_path, monkeypatch):
    sio = pytest.importorskip("skops.io")
    path = tmp_path / "m.skops"
    save_model(_small_model(), path)
    saved = path.read_bytes()
    monkeypatch.setattr(sio, "dump", _fail_half_way)
    with pytest.raises(OSError, match="No space left"):
        save_model(_small_model(), path)
    assert path.read_bytes() == saved
    assert os.listdir(tmp_path) == ["m.skops"]


def test_a_skops_files_schema_is_compressed(tmp_path):
    pytest.importorskip("skops")
    path = tmp_path / "m.skops"
    save_model(_small_model(), path)
    with zipfile.ZipFile(path) as archive:
        infos = {info.filename: info for info in archive.infolist()}
    schema = infos.pop("schema.json")
    assert schema.compress_type == zipfile.ZIP_DEFLATED
    assert schema.compress_size < schema.file_size / 3
    # The arrays, floats that hardly compress, are stored as they are.
    assert {info.compress_type for info in infos.values()} == {zipfile.ZIP_STORED}


def _estimators():
    small = {"n_components": 8, "weight_scale": 1.0, "alpha": 1.0, "random_state": 0}
    member = RMRegressor(**small)
    return {
        "RMRegressor": RMRegressor(**small),
        "RMRegressor-sgd": RMRegressor(**small, solver="sgd"),
        "RMRegressorCV": RMRegressorCV(
            n_components=[8], alphas=[0.1, 1.0], random_state=0
        ),
        "RMRegressorCV-BlockKFold": RMRegressorCV(
            n_components=[8],
            alphas=[0.1, 1.0],
            cv=BlockKFold(spacing=0.3),
            random_state=0,
        ),
        "RMRegressorCV-multi-scale": RMRegressorCV(
            n_components=[(20, 40)], alphas=[0.1, 1.0], random_state=0
        ),
        "BaggedRMR-average": BaggedRMR(
            estimator=member, n_estimators=2, random_state=0
        ),
        "BaggedRMR-pooled": BaggedRMR(
            estimator=member, n_estimators=2, combine="pooled", random_state=0
        ),
        "RandomMappingFeatures": RandomMappingFeatures(
            n_components=8, weight_scale=1.0, random_state=0
        ),
    }


@pytest.mark.filterwarnings("ignore::sklearn.exceptions.ConvergenceWarning")
@pytest.mark.parametrize("compact", [False, True], ids=["fitted", "compact"])
@pytest.mark.parametrize("suffix", [".skops", ".pkl"])
@pytest.mark.parametrize("name", list(_estimators()))
def test_every_estimator_saves_and_loads_back(tmp_path, name, suffix, compact):
    if suffix == ".skops":
        pytest.importorskip("skops")
    model = _estimators()[name]
    if compact and not hasattr(model, "compact"):
        pytest.skip(f"{name} has no compact()")
    rng = np.random.RandomState(0)
    X = rng.uniform(size=(120, 2))
    model.fit(X, np.sin(3 * X[:, 0]) + X[:, 1])
    if compact:
        model.compact()
    path = tmp_path / f"model{suffix}"
    save_model(model, path)
    loaded = load_model(path)
    assert type(loaded) is type(model)
    use = "transform" if name == "RandomMappingFeatures" else "predict"
    np.testing.assert_array_equal(getattr(loaded, use)(X), getattr(model, use)(X))


def test_the_trusted_classes_hold_every_estimator_and_nothing_of_the_edges():
    import rmr_sklearn

    classes = set(model_classes())
    public = {getattr(rmr_sklearn, name) for name in rmr_sklearn.__all__}
    assert {cls for cls in public if isinstance(cls, type)} <= classes
    names = {type_name(cls) for cls in classes}
    assert {
        "rmr_sklearn._domain.Coverage",
        "rmr_sklearn._sgd.SGDState",
        "rmr_sklearn._stats.SufficientStats",
    } <= names
    # The edges (files, command lines) hold nothing a model is made of.
    assert not [
        name
        for name in names
        if name.startswith(("rmr_sklearn.io", "rmr_sklearn._cli"))
    ]


def test_the_registry_finds_a_new_class_in_any_module(tmp_path, monkeypatch):
    package = tmp_path / "registry_probe"
    (package / "sub").mkdir(parents=True)
    (package / "io").mkdir()
    for path, text in {
        "__init__.py": "",
        "_tiled.py": "class TiledModel:\n    pass\n",
        "sub/__init__.py": "",
        "sub/_state.py": "from registry_probe._tiled import TiledModel\n"
        "class TileState:\n    pass\n",
        "io/__init__.py": "class PointFile:\n    pass\n",
        "_optional.py": "import no_such_optional_package\nclass Never:\n    pass\n",
    }.items():
        (package / path).write_text(text)
    monkeypatch.syspath_prepend(tmp_path)
    names = [type_name(cls) for cls in model_classes("registry_probe")]
    assert names == [
        "registry_probe._tiled.TiledModel",
        "registry_probe.sub._state.TileState",
    ]


# -- short CRS names and robust PNG colours (issue 18) ---------------------------

_UTM16N_WKT1 = (
    'PROJCS["WGS 84 / UTM zone 16N",GEOGCS["WGS 84",DATUM["WGS_1984",'
    'SPHEROID["WGS 84",6378137,298.257223563,AUTHORITY["EPSG","7030"]],'
    'AUTHORITY["EPSG","6326"]],AUTHORITY["EPSG","4326"]],'
    'PROJECTION["Transverse_Mercator"],UNIT["metre",1,AUTHORITY["EPSG","9001"]],'
    'AUTHORITY["EPSG","32616"]]'
)


@pytest.mark.parametrize("with_pyproj", [True, False])
def test_short_crs_is_the_epsg_code(with_pyproj, monkeypatch):
    from rmr_sklearn.io import short_crs

    if with_pyproj:
        pyproj = pytest.importorskip("pyproj")
        wkt2 = pyproj.CRS.from_epsg(32616).to_wkt()
        assert len(wkt2) > 1000 and short_crs(wkt2) == "EPSG:32616"
    else:
        monkeypatch.setitem(sys.modules, "pyproj", None)  # import fails
    assert short_crs(_UTM16N_WKT1) == "EPSG:32616"
    assert short_crs(" epsg:32617 ") == "EPSG:32617" and short_crs(None) is None
    unnamed = 'LOCAL_CS["site grid",UNIT["metre",1]]'
    assert short_crs(unnamed) == "site grid"


def test_png_colours_ignore_a_few_wild_cells(tmp_path):
    pytest.importorskip("matplotlib")
    from matplotlib.image import imread

    xs, ys = np.arange(100.0), np.arange(80.0)
    z = 300 + 50 * np.sin(xs / 15) + 30 * np.cos(ys / 11)[:, None]
    wild = z.copy()
    wild[40, 50], wild[10, 10] = 5000.0, -3000.0  # an unmasked hole's extremes
    write_hillshade_png(tmp_path / "calm.png", z, xs, ys)
    write_hillshade_png(tmp_path / "wild.png", wild, xs, ys)
    calm, shaded = imread(tmp_path / "calm.png"), imread(tmp_path / "wild.png")
    # Away from the two cells, the colours barely move (min-max scaling would
    # squeeze the whole terrain into a sliver of the colour map).
    away = np.ones(z.shape, bool)
    away[35:46, 45:56] = away[5:16, 5:16] = False
    away = away[::-1]  # the PNG is north up
    assert np.abs(calm[away, :3] - shaded[away, :3]).mean() < 0.02
