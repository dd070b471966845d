"""Cloud, depth-image and points-file readers of ``calib.io`` (``read_cloud_file``, the first step of ``calib.load_cloud``): round trips, limits and refusals.

The files are written here by small independent writers (PLY, PCD, PNG encoders of a
few lines each), so a reader is never checked only against its own writer; a few are
also written by Open3D and by the twin's ``capture --depth-out`` writer. Every refusal
must be an :class:`InputError` of one line naming the file, and no C reader may print
to stderr (``capfd`` sees file descriptor 2).
"""

from __future__ import annotations

import json
import re
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest

# Two internals are reached in their own modules: the text parser's block size (made small to test block edges) and the
# duplicate search (checked against a brute force); neither has a public name.
import calib.io._cloud_formats as cloud_formats_mod
import calib.io._points as points_mod
from calib import InputError
from calib.io import (
    MAX_CLOUD_POINTS,
    CloudData,
    PointsTable,
    detect_cloud_units,
    read_cloud_file,
    load_points_table,
    read_cloud,
    read_points,
    write_cloud,
)

SEED = 20240611
ATOL_M = 1e-9  # doubles written with repr() or as bytes come back exactly; 1e-9 leaves room for nothing else
ATOL_DEPTH_M = 1e-12  # back-projection: the same float64 arithmetic, in another order
ATOL_PARSE_M = 1e-15
TARGET_SIZE_M = 0.146  # the three-cube target's bounding-box diagonal, about


# ----------------------------------------------------------------- independent writers


def write_ply(path: Path, points: np.ndarray, *, colors=None, normals=None, binary=False, coord_type="double", comments=()) -> Path:
    """A PLY with ``x y z [nx ny nz] [red green blue]`` vertex properties, ascii or binary little-endian."""
    n = len(points)
    props = [(c, coord_type) for c in "xyz"]
    cols = [points]
    if normals is not None:
        props += [(c, coord_type) for c in ("nx", "ny", "nz")]
        cols.append(normals)
    if colors is not None:
        props += [(c, "uchar") for c in ("red", "green", "blue")]
        cols.append(colors)
    header = "ply\n" + f"format {'binary_little_endian' if binary else 'ascii'} 1.0\n"
    header += "".join(f"comment {c}\n" for c in comments)
    header += f"element vertex {n}\n" + "".join(f"property {t} {name}\n" for name, t in props) + "end_header\n"
    table = np.column_stack(cols)
    if binary:
        dtype = np.dtype([(name, {"double": "<f8", "float": "<f4", "uchar": "u1"}[t]) for name, t in props])
        rec = np.empty(n, dtype)
        for j, (name, _) in enumerate(props):
            rec[name] = table[:, j]
        path.write_bytes(header.encode() + rec.tobytes())
    else:
        body = "".join(" ".join(str(int(v)) if t == "uchar" else repr(float(v)) for v, (_, t) in zip(row, props)) + "\n" for row in table)
        path.write_text(header + body)
    return path


def write_pcd(path: Path, points: np.ndarray, *, binary=False, comments=(), extra_rgb=False) -> Path:
    """A PCD v0.7 with float32 x y z [rgb]; ``points`` (N, 3) or organised (H, W, 3)."""
    height, width = (points.shape[0], points.shape[1]) if points.ndim == 3 else (1, len(points))
    flat = points.reshape(-1, 3).astype(np.float32)
    fields = ["x", "y", "z"] + (["rgb"] if extra_rgb else [])
    header = "# .PCD v0.7 - written by the test\n" + "".join(f"# {c}\n" for c in comments)
    header += (
        f"VERSION 0.7\nFIELDS {' '.join(fields)}\nSIZE {' '.join('4' for _ in fields)}\nTYPE {' '.join('F' for _ in fields)}\n"
        f"COUNT {' '.join('1' for _ in fields)}\nWIDTH {width}\nHEIGHT {height}\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {width * height}\n"
        f"DATA {'binary' if binary else 'ascii'}\n"
    )
    table = np.column_stack([flat, np.full(len(flat), 4.2e-39, np.float32)]) if extra_rgb else flat
    if binary:
        path.write_bytes(header.encode() + table.astype("<f4").tobytes())
    else:
        path.write_text(header + "".join(" ".join(repr(float(v)) for v in row) + "\n" for row in table))
    return path


def write_png(path: Path, image: np.ndarray, *, bit_depth: int = 16) -> Path:
    """A PNG of an (H, W) greyscale or (H, W, 3) RGB array, filter 0, one IDAT chunk."""
    colour_type = 2 if image.ndim == 3 else 0
    data = image.astype(">u2" if bit_depth == 16 else "u1")
    raw = b"".join(b"\x00" + row.tobytes() for row in data)

    def chunk(kind: bytes, body: bytes) -> bytes:
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body) & 0xFFFFFFFF)

    ihdr = struct.pack(">IIBBBBB", image.shape[1], image.shape[0], bit_depth, colour_type, 0, 0, 0)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b""))
    return path


def back_project(counts: np.ndarray, metres_per_count: float, fx: float, fy: float, cx: float, cy: float) -> np.ndarray:
    """Reference back-projection, one pixel at a time: (row v, column u) -> camera optical frame, metres."""
    out = []
    for v in range(counts.shape[0]):
        for u in range(counts.shape[1]):
            if counts[v, u]:
                z = counts[v, u] * metres_per_count
                out.append(((u - cx) * z / fx, (v - cy) * z / fy, z))
    return np.array(out)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(SEED)


def scene(rng: np.random.Generator, n: int = 200) -> np.ndarray:
    """(n, 3) points 0.6-1.2 m ahead of the camera, metres, camera optical frame."""
    return rng.uniform([-0.3, -0.2, 0.6], [0.3, 0.2, 1.2], size=(n, 3))


# ----------------------------------------------------------------- PLY


@pytest.mark.parametrize("binary", [False, True], ids=["ascii", "binary"])
@pytest.mark.parametrize("extras", ["plain", "colours", "normals", "colours+normals"])
def test_ply_round_trip(tmp_path: Path, rng, binary: bool, extras: str) -> None:
    points = scene(rng)
    colors = rng.integers(0, 256, size=(len(points), 3)) if "colours" in extras else None
    normals = rng.normal(size=(len(points), 3)) if "normals" in extras else None
    path = write_ply(tmp_path / "scan.ply", points, colors=colors, normals=normals, binary=binary)

    data = read_cloud_file(path)

    assert isinstance(data, CloudData)
    np.testing.assert_allclose(data.points, points, atol=ATOL_M, rtol=0)
    assert data.points.dtype == np.float64 and data.points.flags.c_contiguous
    assert (data.format, data.units, data.n_read, data.n_dropped, data.organised_shape) == ("ply", None, len(points), 0, None)
    assert (data.has_colors, data.has_normals) == (colors is not None, normals is not None)
    assert data.source == str(path)


def test_ply_float32_with_units_comment_and_nan(tmp_path: Path, rng) -> None:
    points = (scene(rng) * 1e3).astype(np.float32).astype(np.float64)
    points[[3, 50]] = np.nan
    points[7] = 0.0
    path = write_ply(tmp_path / "scan_mm.ply", points, binary=True, coord_type="float", comments=["units: mm"])

    data = read_cloud_file(path)

    assert data.units == "mm"
    assert (data.n_read, data.n_dropped) == (len(points), 3)
    keep = np.all(np.isfinite(points), axis=1) & np.any(points != 0, axis=1)
    np.testing.assert_array_equal(data.points, points[keep])
    np.testing.assert_allclose(read_cloud(path, units="mm"), points[keep] * 1e-3, atol=ATOL_PARSE_M)


def test_ply_and_pcd_written_by_open3d(tmp_path: Path, rng) -> None:
    points = scene(rng)
    colors = rng.uniform(size=points.shape)
    for name in ("o3d.ply", "o3d.pcd"):
        write_cloud(tmp_path / name, points, colors=colors)
        data = read_cloud_file(tmp_path / name)
        atol = ATOL_M if name.endswith(".ply") else 1e-7  # Open3D writes PCD coordinates as float32
        np.testing.assert_allclose(data.points, points, atol=atol, rtol=0)
        assert data.has_colors and not data.has_normals


@pytest.mark.parametrize("binary", [False, True], ids=["ascii", "binary"])
def test_ply_mesh_with_elements_around_the_vertices(tmp_path: Path, rng, binary: bool) -> None:
    """An element before ``vertex`` is skipped (by lines or bytes), faces after it are ignored."""
    points = scene(rng, 12)
    header = (f"ply\nformat {'binary_little_endian' if binary else 'ascii'} 1.0\nelement sensor 2\nproperty float gain\nproperty uchar id\n"
              "element vertex 12\nproperty double x\nproperty double y\nproperty double z\n"
              "element face 2\nproperty list uchar int vertex_indices\nend_header\n").encode()
    if binary:
        body = (struct.pack("<fB", 1.5, 1) + struct.pack("<fB", 2.5, 2) + points.astype("<f8").tobytes()
                + b"".join(struct.pack("<B3i", 3, *f) for f in ((0, 1, 2), (3, 4, 5))))
    else:
        body = ("1.5 1\n2.5 2\n" + "".join(" ".join(repr(float(v)) for v in p) + "\n" for p in points) + "3 0 1 2\n3 3 4 5\n").encode()
    path = tmp_path / "mesh.ply"
    path.write_bytes(header + body)
    np.testing.assert_array_equal(read_cloud_file(path).points, points)


def test_ply_header_over_the_limit_is_refused_before_reading(tmp_path: Path) -> None:
    path = tmp_path / "big.ply"
    path.write_text("ply\nformat binary_little_endian 1.0\nelement vertex 45000000\nproperty float x\nproperty float y\nproperty float z\nend_header\n")
    with pytest.raises(InputError, match=r"cloud .*big\.ply: 45000000 points, more than the limit of 30000000 points; crop or downsample it first"):
        read_cloud_file(path)
    assert MAX_CLOUD_POINTS == 30_000_000


def test_ply_small_limit(tmp_path: Path, rng) -> None:
    path = write_ply(tmp_path / "scan.ply", scene(rng, 20))
    assert read_cloud_file(path, max_points=20).n_read == 20
    with pytest.raises(InputError, match="20 points, more than the limit of 19 points"):
        read_cloud_file(path, max_points=19)


# ----------------------------------------------------------------- PCD


@pytest.mark.parametrize("binary", [False, True], ids=["ascii", "binary"])
def test_pcd_round_trip(tmp_path: Path, rng, binary: bool) -> None:
    points = scene(rng).astype(np.float32).astype(np.float64)
    path = write_pcd(tmp_path / "scan.pcd", points, binary=binary, comments=["units: m"], extra_rgb=True)

    data = read_cloud_file(path)

    np.testing.assert_array_equal(data.points, points)
    assert (data.format, data.units, data.organised_shape, data.has_colors, data.has_normals) == ("pcd", "m", None, True, False)


@pytest.mark.parametrize("binary", [False, True], ids=["ascii", "binary"])
def test_organised_pcd_with_nan(tmp_path: Path, rng, binary: bool) -> None:
    grid = scene(rng, 4 * 5).reshape(4, 5, 3).astype(np.float32).astype(np.float64)
    grid[0, 0] = np.nan
    grid[2, 3] = [np.nan, np.nan, np.nan]
    grid[3, 4, 2] = np.inf
    path = write_pcd(tmp_path / "organised.pcd", grid, binary=binary)

    data = read_cloud_file(path)

    flat = grid.reshape(-1, 3)
    keep = np.all(np.isfinite(flat), axis=1)
    assert data.organised_shape == (4, 5)
    assert (data.n_read, data.n_dropped) == (20, 3)
    np.testing.assert_array_equal(data.points, flat[keep])  # row-major order kept


def test_pcd_written_compressed_by_open3d(tmp_path: Path, rng) -> None:
    from calib import o3d

    points = scene(rng).astype(np.float32).astype(np.float64)
    path = tmp_path / "compressed.pcd"
    o3d.io.write_point_cloud(str(path), o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points)), compressed=True)
    assert b"binary_compressed" in path.read_bytes()[:400]
    np.testing.assert_array_equal(read_cloud_file(path).points, points)


def test_pcd_header_over_the_limit_is_refused_before_reading(tmp_path: Path) -> None:
    path = tmp_path / "big.pcd"
    path.write_text("VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 2448\nHEIGHT 2048\nPOINTS 5013504\nDATA binary\n")
    with pytest.raises(InputError, match=r"big\.pcd: 5013504 points, more than the limit of 1000000 points"):
        read_cloud_file(path, max_points=1_000_000)


# ----------------------------------------------------------------- text clouds


def test_xyz_with_commas_comments_and_units(tmp_path: Path, rng) -> None:
    points = scene(rng, 50) * 1e3
    path = tmp_path / "scan.xyz"
    path.write_text("# scanner export\n# units: mm\n\n" + "".join(f"{float(x)!r}, {float(y)!r},{float(z)!r}\n" for x, y, z in points) + "   # the end\n")

    data = read_cloud_file(path)

    np.testing.assert_array_equal(data.points, points)
    assert (data.format, data.units, data.n_read) == ("xyz", "mm", 50)


def test_xyzrgb_extra_columns_are_ignored(tmp_path: Path, rng) -> None:
    points = scene(rng, 30)
    rgb = rng.integers(0, 256, size=(30, 3))
    path = tmp_path / "scan.xyzrgb"
    path.write_text("".join(f"{float(p[0])!r} {float(p[1])!r} {float(p[2])!r} {c[0]} {c[1]} {c[2]}\n" for p, c in zip(points, rgb)))

    data = read_cloud_file(path)

    np.testing.assert_array_equal(data.points, points)
    assert data.has_colors and not data.has_normals and data.format == "xyzrgb"


def test_pts_with_count_line_and_intensity(tmp_path: Path, rng) -> None:
    points = scene(rng, 40)
    path = tmp_path / "scan.pts"
    path.write_text("40\n" + "".join(f"{float(x)!r} {float(y)!r} {float(z)!r} -1024 200 100 50\n" for x, y, z in points))

    data = read_cloud_file(path)

    np.testing.assert_array_equal(data.points, points)
    assert (data.n_read, data.format) == (40, "pts")


def test_csv_with_header_of_column_names(tmp_path: Path, rng) -> None:
    points = scene(rng, 25) * 1e3
    path = tmp_path / "scan.csv"
    path.write_text("//X_mm,Y_mm,Z_mm,R,G,B,Nx,Ny,Nz\n" + "".join(f"{float(x)!r},{float(y)!r},{float(z)!r},1,2,3,0,0,1\n" for x, y, z in points))

    data = read_cloud_file(path)

    np.testing.assert_array_equal(data.points, points)
    assert (data.units, data.has_colors, data.has_normals) == ("mm", True, True)


def test_text_parsed_in_blocks_keeps_line_numbers(tmp_path: Path, rng, monkeypatch) -> None:
    monkeypatch.setattr(cloud_formats_mod, "_TEXT_BLOCK_BYTES", 200)  # a few lines a block
    points = scene(rng, 300)
    lines = [f"{float(x)!r} {float(y)!r} {float(z)!r}" for x, y, z in points]
    good = tmp_path / "blocks.xyz"
    good.write_text("# comment\n" + "\n".join(lines) + "\n")
    np.testing.assert_array_equal(read_cloud_file(good).points, points)

    lines[250] = "0.1 0.2"
    bad = tmp_path / "blocks_bad.xyz"
    bad.write_text("# comment\n" + "\n".join(lines) + "\n")
    with pytest.raises(InputError, match=r"blocks_bad\.xyz, line 252: 2 values, expected 3 like the rows before it"):
        read_cloud_file(bad)


def test_text_row_limit_stops_reading(tmp_path: Path) -> None:
    path = tmp_path / "scan.xyz"
    path.write_text("0 0 1\n" * 11)
    assert read_cloud_file(path, max_points=11).n_read == 11
    with pytest.raises(InputError, match=r"scan\.xyz: more than the limit of 10 points .*; crop or downsample it first"):
        read_cloud_file(path, max_points=10)


def test_text_size_limit_refuses_before_reading(tmp_path: Path) -> None:
    path = tmp_path / "huge.xyz"
    path.write_text("0 0 1\n" + "not numbers at all\n" * 20)  # 386 bytes > 2 points x 128 bytes
    with pytest.raises(InputError, match=r"huge\.xyz: 0 MB of text holds more than the limit of 2 points even at 128 bytes a line"):
        read_cloud_file(path, max_points=2)


@pytest.mark.parametrize(
    ("name", "text", "match"),
    [
        pytest.param("bad.xyz", "0 0 1\n0 0 2\n0 abc 3\n", r"bad\.xyz, line 3: not a number in '0 abc 3'; expected x y z", id="non-numeric"),
        pytest.param("bad.xyz", "hello world\n0 0 1\n", r"line 1: not a number in 'hello world'; no points could be read", id="garbage-first-line"),
        pytest.param("bad.xyz", "0 0 1 5\n0 0 2 5\n0 0 3\n", r"line 3: 3 values, expected 4 like the rows before it", id="inconsistent-columns"),
        pytest.param("bad.xyz", "# two columns\n0 1\n", r"line 2: 2 values, expected 3 \(x y z\) or more", id="two-columns"),
        pytest.param("bad.csv", "r,g,b,x,y,z\n1,2,3,0,0,1\n", r"line 1: columns named 'r g b x y z'; expected x y z as the first three", id="xyz-not-first"),
        pytest.param("bad.xyz", "# nothing\n\n", r"no points could be read \(only comments or blank lines\)", id="only-comments"),
        pytest.param("bad.xyz", "nan nan nan\n0 0 0\ninf 1 2\n", "every point is NaN, infinite or zero", id="all-invalid"),
        pytest.param("bad.xyz", "# units: cm\n0 0 1\n", r"line 1: unknown unit 'cm'; expected 'mm' or 'm'", id="unknown-unit"),
        pytest.param("bad.xyz", "# units: m\n0 0 1\n# units: mm\n", r"contradicting units 'm' \(line 1\), 'mm' \(line 3\)", id="contradicting-units"),
        pytest.param("bad.pts", "3\n0 0 1\n0 0 2\n7\n", r"line 4: 1 values, expected 3 like the rows before it", id="count-line-mid-file"),
    ],
)
def test_bad_text_cloud(tmp_path: Path, name: str, text: str, match: str) -> None:
    path = tmp_path / name
    path.write_text(text)
    with pytest.raises(InputError, match=match):
        read_cloud_file(path)


def test_binary_content_in_a_text_cloud(tmp_path: Path) -> None:
    path = tmp_path / "bin.xyz"
    path.write_bytes(b"0 0 1\n0 0 2\n\xff\xfe\x00\x01\n")
    with pytest.raises(InputError, match=r"bin\.xyz, line 3: binary content; expected a text file"):
        read_cloud_file(path)


# ----------------------------------------------------------------- npy


def test_npy_round_trip(tmp_path: Path, rng) -> None:
    points = scene(rng)
    np.save(tmp_path / "scan.npy", points.astype(np.float32))
    data = read_cloud_file(tmp_path / "scan.npy")
    np.testing.assert_array_equal(data.points, points.astype(np.float32).astype(np.float64))
    assert (data.format, data.organised_shape, data.units) == ("npy", None, None)


def test_organised_npy_with_nan(tmp_path: Path, rng) -> None:
    grid = scene(rng, 6 * 7).reshape(6, 7, 3)
    grid[1, 2] = np.nan
    grid[5, 6] = 0.0
    np.save(tmp_path / "organised.npy", grid)

    data = read_cloud_file(tmp_path / "organised.npy")

    flat = grid.reshape(-1, 3)
    assert (data.organised_shape, data.n_read, data.n_dropped) == ((6, 7), 42, 2)
    np.testing.assert_array_equal(data.points, np.delete(flat, [1 * 7 + 2, 41], axis=0))


@pytest.mark.parametrize(
    ("array", "match"),
    [
        pytest.param(np.ones((10, 4)), r"array of shape \(10, 4\), expected \(N, 3\) or \(H, W, 3\)", id="four-columns"),
        pytest.param(np.ones(30), r"array of shape \(30,\), expected \(N, 3\) or \(H, W, 3\)", id="flat"),
        pytest.param(np.ones((2, 3, 4)), r"array of shape \(2, 3, 4\), expected", id="hw4"),
        pytest.param(np.full((5, 3), "a"), r"array of dtype <U1, expected an \(N, 3\) or \(H, W, 3\) array of numbers", id="strings"),
        pytest.param(np.ones((5, 3), complex), r"array of dtype complex128", id="complex"),
        pytest.param(np.full((5, 3), np.nan), "every point is NaN, infinite or zero", id="all-nan"),
        pytest.param(np.empty((0, 3)), "no points could be read", id="no-rows"),
    ],
)
def test_bad_npy(tmp_path: Path, array: np.ndarray, match: str) -> None:
    np.save(tmp_path / "bad.npy", array)
    with pytest.raises(InputError, match=match):
        read_cloud_file(tmp_path / "bad.npy")


def test_npy_limit_is_checked_from_the_shape(tmp_path: Path) -> None:
    np.save(tmp_path / "grid.npy", np.ones((4, 5, 3)))
    with pytest.raises(InputError, match=r"grid\.npy: 20 points, more than the limit of 19 points"):
        read_cloud_file(tmp_path / "grid.npy", max_points=19)


def test_truncated_npy(tmp_path: Path) -> None:
    path = tmp_path / "cut.npy"
    np.save(path, np.ones((100, 3)))
    path.write_bytes(path.read_bytes()[:-100])
    with pytest.raises(InputError, match=r"cut\.npy: not a numeric numpy array file"):
        read_cloud_file(path)


# ----------------------------------------------------------------- depth PNG


INTRINSICS = {"fx": 610.5, "fy": 598.25, "cx": 3.75, "cy": 2.5, "width": 8, "height": 6}


def depth_counts(rng: np.random.Generator) -> np.ndarray:
    counts = rng.integers(1000, 3000, size=(6, 8)).astype(np.uint16)
    counts[0, 0] = counts[3, 5] = counts[5, 7] = 0  # no data
    return counts


def test_depth_png_as_capture_writes_it(tmp_path: Path, rng) -> None:
    """``cubecal capture --depth-out`` writes metres per count < 1 with its unit named."""
    from sim.cli.commands import _write_depth_png

    metres_per_count = 0.0005
    counts = depth_counts(rng)
    png = tmp_path / "depth.png"
    _write_depth_png(png, counts * metres_per_count, metres_per_count)
    (tmp_path / "depth.json").write_text(json.dumps({**INTRINSICS, "depth_scale": metres_per_count, "depth_scale_unit": "metres per count",
                                                      "frame": "camera optical (x right, y down, z forward)"}))

    data = read_cloud_file(png)

    expected = back_project(counts, metres_per_count, *(INTRINSICS[k] for k in ("fx", "fy", "cx", "cy")))
    np.testing.assert_allclose(data.points, expected, atol=ATOL_DEPTH_M, rtol=0)
    assert (data.format, data.units, data.organised_shape, data.n_read, data.n_dropped) == ("depth-png", "m", (6, 8), 48, 3)
    np.testing.assert_allclose(read_cloud(png), expected, atol=ATOL_DEPTH_M, rtol=0)


def test_depth_png_open3d_convention_and_aliases(tmp_path: Path, rng) -> None:
    """depth_scale >= 1 is counts per metre (Open3D's, 1000 = mm); *_px keys; an explicit intrinsics path."""
    counts = depth_counts(rng)
    png = write_png(tmp_path / "frame_0001.png", counts)
    intrinsics = tmp_path / "camera.json"
    intrinsics.write_text(json.dumps({f"{k}_px": v for k, v in INTRINSICS.items()} | {"depth_scale": 1000}))

    data = read_cloud_file(png, intrinsics=intrinsics)

    expected = back_project(counts, 1e-3, *(INTRINSICS[k] for k in ("fx", "fy", "cx", "cy")))
    np.testing.assert_allclose(data.points, expected, atol=ATOL_DEPTH_M, rtol=0)


def test_depth_scale_unit_overrides_the_value_rule(tmp_path: Path, rng) -> None:
    counts = depth_counts(rng)
    png = write_png(tmp_path / "depth.png", counts)
    (tmp_path / "depth.json").write_text(json.dumps({**INTRINSICS, "depth_scale": 0.5, "depth_scale_unit": "counts per meter"}))
    expected = back_project(counts, 2.0, *(INTRINSICS[k] for k in ("fx", "fy", "cx", "cy")))
    np.testing.assert_allclose(read_cloud_file(png).points, expected, atol=ATOL_DEPTH_M * 1e3, rtol=0)


@pytest.mark.parametrize(
    ("make", "match"),
    [
        pytest.param(lambda p: write_png(p, np.ones((6, 8)), bit_depth=8), r"depth\.png: 8-bit greyscale PNG, expected a single-channel 16-bit depth PNG", id="8-bit"),
        pytest.param(lambda p: write_png(p, np.ones((6, 8, 3))), r"16-bit RGB PNG, expected a single-channel 16-bit depth PNG", id="rgb"),
        pytest.param(lambda p: write_png(p, np.ones((5, 8))), r"depth\.png: 8x5 pixels but .*depth\.json says 8x6; expected the image size", id="size-mismatch"),
        pytest.param(lambda p: p.write_bytes(write_png(p, np.ones((6, 8))).read_bytes()[:-20]), r"truncated PNG", id="truncated"),
        pytest.param(lambda p: p.write_bytes(b"GIF89a" + bytes(100)), r"not a PNG file \(no PNG signature\)", id="bad-magic"),
        pytest.param(lambda p: write_png(p, np.zeros((6, 8))), "every point is NaN, infinite or zero", id="no-depth"),
    ],
)
def test_bad_depth_png(tmp_path: Path, make, match: str) -> None:
    (tmp_path / "depth.json").write_text(json.dumps({**INTRINSICS, "depth_scale": 1000}))
    make(tmp_path / "depth.png")
    with pytest.raises(InputError, match=match):
        read_cloud_file(tmp_path / "depth.png")


@pytest.mark.parametrize(
    ("intrinsics", "match"),
    [
        pytest.param({k: v for k, v in INTRINSICS.items() if k != "fx"} | {"depth_scale": 1000}, r"depth\.json: no 'fx' \(or 'fx_px'\); expected fx, fy", id="missing-fx"),
        pytest.param(INTRINSICS | {"depth_scale": -1}, r"depth_scale is -1, expected a positive number", id="negative-scale"),
        pytest.param(INTRINSICS | {"depth_scale": 1000, "fy": "600"}, r"'fy' is '600', expected a finite number", id="string-fy"),
        pytest.param(INTRINSICS | {"depth_scale": 1000, "depth_scale_unit": "furlongs"}, r"depth_scale_unit 'furlongs'; expected", id="unknown-unit"),
        pytest.param(INTRINSICS | {"depth_scale": 1000, "width": 8.5}, r"width is 8.5, expected a positive whole number", id="fractional-width"),
        pytest.param([1, 2], r"depth\.json: a JSON list, expected an object", id="list"),
        pytest.param("{'fx': 1", r"depth\.json: cannot be read as JSON \(JSONDecodeError\)", id="not-json"),
    ],
)
def test_bad_intrinsics(tmp_path: Path, intrinsics, match: str) -> None:
    write_png(tmp_path / "depth.png", np.ones((6, 8)))
    (tmp_path / "depth.json").write_text(intrinsics if isinstance(intrinsics, str) else json.dumps(intrinsics))
    with pytest.raises(InputError, match=match):
        read_cloud_file(tmp_path / "depth.png")


def test_missing_intrinsics_names_both_files(tmp_path: Path) -> None:
    write_png(tmp_path / "depth.png", np.ones((6, 8)))
    with pytest.raises(InputError, match=r"cloud .*depth\.png: its intrinsics file .*depth\.json is not found"):
        read_cloud_file(tmp_path / "depth.png")


def test_depth_png_limit(tmp_path: Path) -> None:
    write_png(tmp_path / "depth.png", np.ones((6, 8)))
    (tmp_path / "depth.json").write_text(json.dumps({**INTRINSICS, "depth_scale": 1000}))
    with pytest.raises(InputError, match="48 points, more than the limit of 47 points"):
        read_cloud_file(tmp_path / "depth.png", max_points=47)


# ----------------------------------------------------------------- refusals common to every format


@pytest.mark.parametrize(
    ("name", "content", "match"),
    [
        pytest.param("missing.ply", None, "file not found", id="missing"),
        pytest.param("empty.pcd", b"", "empty file", id="empty"),
        pytest.param("scan.las", b"LASF", r"unknown format '\.las'; expected one of \.ply, \.pcd, \.xyz, .*\.npy, \.png", id="suffix"),
        pytest.param("garbage.ply", bytes(range(256)), r"not a PLY file \(it does not start with 'ply'\)", id="ply-magic"),
        pytest.param("garbage.pcd", b"hello\nworld\n", r"not a PCD file \(no PCD header\)", id="pcd-magic"),
        pytest.param("garbage.npy", b"PK\x03\x04" + bytes(60), r"not a numeric numpy array file \(no \.npy header\)", id="npy-magic"),
        pytest.param("noend.ply", b"ply\nformat ascii 1.0\nelement vertex 3\n", r"no end of the PLY header", id="ply-no-end"),
        pytest.param("mesh.ply", b"ply\nformat ascii 1.0\nelement face 0\nproperty list uchar int vertex_indices\nend_header\n", r"has no 'element vertex'", id="ply-no-vertex"),
        pytest.param("nz.ply", b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nend_header\n1 2\n", r"vertex properties are x y; expected x, y and z", id="ply-no-z"),
        pytest.param("fmt.ply", b"ply\nformat binary_middle_endian 1.0\nelement vertex 0\nend_header\n", r"expected format ascii, binary_little_endian", id="ply-format"),
        pytest.param("nofields.pcd", b"VERSION 0.7\nFIELDS a b c\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA ascii\n1 2 3\n",
                     r"the PCD fields are a b c; expected x, y and z", id="pcd-fields"),
        pytest.param("points.pcd", b"VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 3\nHEIGHT 2\nPOINTS 5\nDATA ascii\n",
                     r"PCD POINTS 5 but WIDTH 3 x HEIGHT 2 = 6", id="pcd-points"),
    ],
)
def test_bad_cloud_file(tmp_path: Path, name: str, content: bytes | None, match: str, capfd) -> None:
    path = tmp_path / name
    if content is not None:
        path.write_bytes(content)
    with pytest.raises(InputError, match=match) as exc_info:
        read_cloud_file(path)
    assert name in str(exc_info.value) and "\n" not in str(exc_info.value)
    assert capfd.readouterr().err == ""


def test_folder_is_refused(tmp_path: Path) -> None:
    (tmp_path / "scan.ply").mkdir()
    with pytest.raises(InputError, match=r"scan\.ply: is a folder, expected a cloud file"):
        read_cloud_file(tmp_path / "scan.ply")


def test_intrinsics_only_for_png(tmp_path: Path, rng) -> None:
    np.save(tmp_path / "scan.npy", scene(rng))
    with pytest.raises(InputError, match=r"only a depth image \(\.png\) takes intrinsics"):
        read_cloud_file(tmp_path / "scan.npy", intrinsics=tmp_path / "k.json")


@pytest.mark.parametrize("kind", ["ply-binary-truncated", "ply-ascii-truncated", "ply-ascii-cut-line", "ply-ascii-garbage", "pcd-binary-truncated", "pcd-ascii-truncated"])
def test_damaged_ply_pcd_body_is_refused_silently(tmp_path: Path, rng, kind: str, capfd) -> None:
    """Open3D's readers print to stderr (RPly) or fill in zeros for these; the checks here come first."""
    points = scene(rng, 20)
    if kind.startswith("ply"):
        path = write_ply(tmp_path / "damaged.ply", points, colors=rng.integers(0, 256, size=(20, 3)), binary="binary" in kind)
    else:
        path = write_pcd(tmp_path / "damaged.pcd", points, binary="binary" in kind)
    raw = path.read_bytes()
    if kind == "ply-binary-truncated" or kind == "pcd-binary-truncated":
        path.write_bytes(raw[:-30])
        match = r"the header declares 20 points \(\d+ bytes\) but \d+ bytes follow it; expected a complete P.. file \(truncated\?\)"
    elif kind.endswith("truncated"):
        path.write_bytes(b"".join(raw.splitlines(keepends=True)[:-2]))
        match = r"the header declares 20 points but the file holds 18; expected a complete P.. file \(truncated\?\)"
    elif kind == "ply-ascii-cut-line":
        path.write_bytes(raw[:-30])
        match = r"damaged\.ply, line 30: \d values, expected 6 as the PLY header declares"
    else:
        lines = raw.decode().splitlines(keepends=True)
        lines[12] = "0.1 zero 0.3 1 2 3\n"
        path.write_text("".join(lines))
        match = r"damaged\.ply, line 13: not a number in '0\.1 zero 0\.3 1 2 3'; expected 6 numbers per point as the PLY header declares"
    with pytest.raises(InputError, match=match):
        read_cloud_file(path)
    assert capfd.readouterr().err == ""


# ----------------------------------------------------------------- read_cloud


def test_read_cloud_scales_and_checks_stated_units(tmp_path: Path, rng) -> None:
    points_mm = scene(rng, 50) * 1e3
    plain = tmp_path / "plain.npy"
    np.save(plain, points_mm)
    np.testing.assert_allclose(read_cloud(plain, units="mm"), points_mm * 1e-3, atol=ATOL_PARSE_M)
    np.testing.assert_array_equal(read_cloud(plain), points_mm)

    stated = tmp_path / "stated.xyz"
    stated.write_text("# units: mm\n" + "".join(f"{float(x)!r} {float(y)!r} {float(z)!r}\n" for x, y, z in points_mm))
    with pytest.raises(InputError, match=r"stated\.xyz: the file says its units are 'mm' but 'm' was given.*--cloud-units mm"):
        read_cloud(stated)
    with pytest.raises(InputError, match=r"cloud units 'cm': expected 'm' or 'mm'"):
        read_cloud(plain, units="cm")


# ----------------------------------------------------------------- unit detection


def test_detect_metres_and_millimetres(rng) -> None:
    cloud_m = np.concatenate([scene(rng, 2000), rng.uniform([-0.07, -0.07, 0.85], [0.07, 0.07, 0.95], size=(2000, 3))])

    units, reason = detect_cloud_units(cloud_m, target_size_m=TARGET_SIZE_M)
    assert units == "m"
    assert re.search(r"extent 0\.\d+ m and median range 0\.\d+ m fit metres; as mm the scene would be 0\.\d+ mm across, less than half the 146 mm target", reason)

    units, reason = detect_cloud_units(cloud_m * 1e3, target_size_m=TARGET_SIZE_M)
    assert units == "mm"
    assert re.search(r"fit millimetres; as m the median range would be \d+ m, beyond the 20 m a depth camera sees", reason)


def test_detect_is_robust_to_stray_points(rng) -> None:
    cloud_mm = scene(rng, 5000) * 1e3
    cloud_mm[:10] = rng.uniform(-5.0, 5.0, size=(10, 3))  # stray points near the camera, below the 1st percentile
    assert detect_cloud_units(cloud_mm, target_size_m=TARGET_SIZE_M)[0] == "mm"


@pytest.mark.parametrize(
    "points",
    [
        pytest.param(np.random.default_rng(1).uniform([-5, -5, 25], [5, 5, 35], size=(500, 3)), id="30-units-away"),
        pytest.param(np.random.default_rng(2).uniform([-0.01, -0.01, 0.9], [0.01, 0.01, 0.91], size=(500, 3)), id="too-small-for-either"),
    ],
)
def test_detect_refuses_when_neither_fits(points: np.ndarray) -> None:
    with pytest.raises(InputError, match=r"^cloud scan\.ply: the numbers fit neither metres nor millimetres \(as m, .*; as mm, .*\); pass --cloud-units m\|mm$"):
        detect_cloud_units(points, target_size_m=TARGET_SIZE_M, source="scan.ply")


def test_detect_without_finite_points() -> None:
    with pytest.raises(InputError, match="no finite points"):
        detect_cloud_units(np.full((4, 3), np.nan), target_size_m=TARGET_SIZE_M)


# ----------------------------------------------------------------- points tables


def points_file(tmp_path: Path, text: str, name: str = "p.txt") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_points_table_with_index_column(tmp_path: Path) -> None:
    path = points_file(tmp_path, "# touched\n3 100 200 300\n1.0 -1 2 3\n15 4 5 6\n")

    table = load_points_table(path)

    assert isinstance(table, PointsTable)
    np.testing.assert_allclose(table.points_m, [[0.1, 0.2, 0.3], [-1e-3, 2e-3, 3e-3], [4e-3, 5e-3, 6e-3]], atol=ATOL_PARSE_M)
    np.testing.assert_array_equal(table.ids, [3, 1, 15])
    assert table.ids.dtype.kind == "i" and (table.units, table.source) == ("mm", str(path))
    np.testing.assert_array_equal(read_points(path), table.points_m)


@pytest.mark.parametrize(
    ("text", "units", "ids", "expected_m"),
    [
        pytest.param("id,x_mm,y_mm,z_mm\n1,100,200,300\n2,1,2,3\n", "mm", [1, 2], [[0.1, 0.2, 0.3], [1e-3, 2e-3, 3e-3]], id="id-x_mm"),
        pytest.param("# units: m\nx[m] y[m] z[m]\n0.1 0.2 0.3\n", "m", None, [[0.1, 0.2, 0.3]], id="x[m]"),
        pytest.param("Vertex; X(mm); Y(mm); Z(mm)\n7; 1; 2; 3\n", "mm", [7], [[1e-3, 2e-3, 3e-3]], id="semicolons-x(mm)"),
        pytest.param("x y z\n# units: m\n1 2 3\n", "m", None, [[1.0, 2.0, 3.0]], id="plain-header-units-comment"),
        pytest.param("\ufeff1, 2, 3\r\n4,5,6\r\n", "mm", None, [[1e-3, 2e-3, 3e-3], [4e-3, 5e-3, 6e-3]], id="bom-commas-crlf"),
    ],
)
def test_points_table_headers_and_separators(tmp_path: Path, text: str, units: str, ids, expected_m) -> None:
    path = tmp_path / "p.txt"
    path.write_bytes(text.encode("utf-8"))
    table = load_points_table(path)
    assert table.units == units
    np.testing.assert_allclose(table.points_m, expected_m, atol=ATOL_PARSE_M)
    if ids is None:
        assert table.ids is None
    else:
        np.testing.assert_array_equal(table.ids, ids)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        pytest.param("1 2 3\n4 5 6\n7 8 9\nabc 1 2\n", r"p\.txt, line 4: not a number in 'abc 1 2'", id="non-numeric"),
        pytest.param("1 2 3\nx y z\n", r"line 2: not a number in 'x y z'", id="late-header"),
        pytest.param("1 2 3 4 5\n", r"line 1: 5 values, expected 3 \(x y z\) or 4 \(index x y z\)", id="five-columns"),
        pytest.param("1 2 3 4\n2 5 6\n", r"line 2: 3 values, expected 4 like line 1", id="wrong-columns"),
        pytest.param("id x y z\n1 2 3\n", r"line 2: 3 values, expected 4 as the header on line 1 names", id="header-mismatch"),
        pytest.param("x z y\n1 2 3\n", r"line 1: column header 'x z y'; expected 'x y z' or 'index x y z'", id="header-order"),
        pytest.param("x_mm y_m z\n1 2 3\n", r"mixes units", id="header-mixed-units"),
        pytest.param("# units: m\nx_mm y_mm z_mm\n1 2 3\n", r"line 2: column header says 'mm' but line 1 says units 'm'", id="header-vs-comment"),
        pytest.param("# units: m\n1 2 3\n# units: mm\n", r"line 3: units 'mm' contradict 'm' on line 1", id="two-units"),
        pytest.param("1 0 0 1\n2.5 0 0 2\n", r"line 2: index '2\.5' is not a whole number >= 1", id="fractional-index"),
        pytest.param("0 0 0 1\n", r"line 1: index '0' is not a whole number >= 1", id="zero-index"),
        pytest.param("1 1 2 3\n2 4 5 6\n1 7 8 9\n", r"p\.txt: id 1 on lines 1 and 3; each vertex id may appear once", id="duplicate-ids"),
        pytest.param("# a\n1 2 3\n10 20 30\n4 5 6\n7 8 9\n0 0 1\n10 20 30.0000001\n",
                     r"p\.txt: lines 3 and 7 hold the same point \(0\.000 mm apart\); each vertex is touched once", id="duplicate-points"),
        pytest.param("1 2 3\ninf 0 0\n", r"line 2: NaN or infinite value", id="inf"),
        pytest.param("# units: mm\n\n", r"no data rows \(empty file\?\)", id="only-comments"),
        pytest.param("id x y z\n", r"no data rows \(empty file\?\)", id="header-only"),
    ],
)
def test_bad_points_table(tmp_path: Path, text: str, match: str) -> None:
    path = points_file(tmp_path, text)
    with pytest.raises(InputError, match=match) as exc_info:
        load_points_table(path)
    assert "\n" not in str(exc_info.value)


def test_points_table_size_limit(tmp_path: Path) -> None:
    path = points_file(tmp_path, "1 2 3\n" * 200_000, "big.txt")
    with pytest.raises(InputError, match=r"points file .*big\.txt: 1\.2 MB; a points file holds at most a few hundred rows \(limit 1 MiB\)"):
        load_points_table(path)


def test_points_table_missing_and_folder(tmp_path: Path) -> None:
    with pytest.raises(InputError, match=r"points file .*nope\.txt: file not found"):
        load_points_table(tmp_path / "nope.txt")
    (tmp_path / "dir.txt").mkdir()
    with pytest.raises(InputError, match="is a folder"):
        load_points_table(tmp_path / "dir.txt")


def test_duplicate_search_matches_brute_force(rng) -> None:
    for trial in range(20):
        points = rng.uniform(-0.5, 0.5, size=(int(rng.integers(2, 60)), 3))
        points[rng.integers(0, len(points), size=3)] = points[int(rng.integers(0, len(points)))] + rng.uniform(-3e-7, 3e-7, size=3)
        dist = np.linalg.norm(points[:, None] - points[None], axis=-1)
        pairs = [(i, j) for i in range(len(points)) for j in range(i + 1, len(points)) if dist[i, j] < points_mod.DUPLICATE_POINT_TOL_M]
        found = points_mod._first_duplicate_pair(points, points_mod.DUPLICATE_POINT_TOL_M)
        assert (found[:2] if found else None) == (min(pairs) if pairs else None), trial

