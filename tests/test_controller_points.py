"""Points files as robot controllers and spreadsheets export them (``tests/data/controller_exports``), against the plain example.

Each export holds the example's touched vertices (``assets/examples/points.txt``) in one controller's layout: header
names in any case with units in brackets, an id column (rows in another order), orientation columns, separators, a
decimal comma, a byte-order mark, CRLF, UTF-16. Every one must read to the plain file's numbers, matched by id; three
must calibrate to the plain file's matrix; and the bad cases must be refused with the line, the column and what was
expected.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import re
from pathlib import Path

import numpy as np
import pytest

import calib
from calib import InputError
from calib.io import PointsLayout, load_points_table
from sim.cli import main

ROOT = Path(__file__).resolve().parents[1]
EXPORTS = ROOT / "tests" / "data" / "controller_exports"
EXAMPLES = ROOT / "assets" / "examples"
PLAIN = EXAMPLES / "points.txt"

# The same decimal digits give the same float (the reader converts a decimal comma to a point, then mm to m by one product).
ATOL_SAME_DIGITS_M = 0.0
# A file in metres with 9 decimals holds the plain file's 6 mm decimals; the two products (x 1e-3 against none) differ by an ulp.
ATOL_METRES_FILE_M = 1e-15
# The FANUC and KUKA exports keep 3 decimals of mm, as their pendants show: half of 0.001 mm.
ATOL_3_DECIMALS_M = 0.5e-6
# Calibrations on the same numbers in another row order: the sums differ in their last bits only (rotation unitless, translation m).
ATOL_MATRIX = 1e-9
MAX_FIRST_LINE = 200  # a refusal's first line, with the path written as p.csv

ORIENTATION_NOTE = "ignored: a touch gives a position only"


def _plain_mm() -> np.ndarray:
    """(15, 3) the plain example's numbers as written, mm, vertex 1 first (read by numpy, not by the reader under test)."""
    return np.loadtxt(PLAIN, comments="#")


# file, units, separator, decimal comma, encoding, id column, orientation columns, other columns read past, decimals kept (mm)
LAYOUTS = [
    pytest.param("fanuc_pr.csv", "mm", "comma", False, "UTF-8", "No", ("W", "P", "R"), ("Comment",), 3, id="fanuc"),
    pytest.param("abb_robotstudio.csv", "mm", "semicolon", True, "UTF-8", "Name", ("q1", "q2", "q3", "q4"), (), 6, id="abb"),
    pytest.param("kuka.csv", "mm", "semicolon", False, "UTF-8", "Point", ("A", "B", "C"), ("S", "T"), 3, id="kuka"),
    pytest.param("ur_metres.csv", "m", "comma", False, "UTF-8", "id", ("rx", "ry", "rz"), (), 6, id="ur"),
    pytest.param("spreadsheet.txt", "mm", "tab", True, "UTF-8 with a byte-order mark", "Vertex", (), (), 6, id="spreadsheet"),
    pytest.param("excel_unicode.txt", "mm", "tab", True, "UTF-16", "No.", (), (), 6, id="excel-utf16"),
    pytest.param("whitespace.txt", "mm", "whitespace", False, "UTF-8", "Point", ("Rx (deg)", "Ry (deg)", "Rz (deg)"), (), 6, id="whitespace"),
]


@pytest.mark.parametrize(("name", "units", "separator", "decimal_comma", "encoding", "id_column", "orientation", "other", "decimals"), LAYOUTS)
def test_each_export_reads_as_the_plain_file(name, units, separator, decimal_comma, encoding, id_column, orientation, other, decimals) -> None:
    plain_m = load_points_table(PLAIN).points_m
    touched = calib.load_touched(EXPORTS / name)

    assert touched.units == units and touched.ids_from == "column"
    ids = np.array(touched.vertex_ids)
    assert sorted(ids.tolist()) == list(range(1, 16))
    lay = touched.layout
    assert (lay.separator, lay.decimal_comma, lay.encoding, lay.id_column) == (separator, decimal_comma, encoding, id_column)
    assert (lay.orientation_columns, lay.ignored_columns) == (orientation, other)

    # Number by number against the plain file, row i of the export being vertex ids[i].
    expected_m = plain_m[ids - 1]
    if decimals == 3:
        np.testing.assert_allclose(touched.points_m, expected_m, atol=ATOL_3_DECIMALS_M, rtol=0)
        rounded_m = np.array([[float(f"{v:.3f}") for v in row] for row in _plain_mm()[ids - 1]]) * 1e-3
        np.testing.assert_allclose(touched.points_m, rounded_m, atol=ATOL_SAME_DIGITS_M, rtol=0)  # exact: the file's digits
    elif units == "m":
        np.testing.assert_allclose(touched.points_m, expected_m, atol=ATOL_METRES_FILE_M, rtol=0)
    else:
        np.testing.assert_allclose(touched.points_m, expected_m, atol=ATOL_SAME_DIGITS_M, rtol=0)


def test_shuffled_exports_really_are_shuffled_and_are_matched_by_id() -> None:
    """The reordered files differ from the plain order, so the id match above is what makes them agree."""
    plain_m = load_points_table(PLAIN).points_m
    for name in ("abb_robotstudio.csv", "kuka.csv", "ur_metres.csv", "excel_unicode.txt", "whitespace.txt"):
        touched = calib.load_touched(EXPORTS / name)
        assert list(touched.vertex_ids) != sorted(touched.vertex_ids), name
        assert np.abs(touched.points_m - plain_m).max() > 0.01, name  # in file order, rows are other vertices (centimetres apart)


def test_the_layout_notes_and_report_fields() -> None:
    touched = calib.load_touched(EXPORTS / "fanuc_pr.csv")
    assert touched.layout.notes == ("orientation columns W, P, R " + ORIENTATION_NOTE, 'column "Comment" ignored: not a position')
    info = touched.info()
    assert info["points_separator"] == "comma" and info["points_decimal_comma"] is False and info["points_ids"] == 'vertex ids from column "No"'
    assert info["points_orientation_columns"] == ["W", "P", "R"] and info["points_notes"] == list(touched.layout.notes)
    assert info["points_units_how"] == "not stated; mm assumed"

    ur = calib.load_touched(EXPORTS / "ur_metres.csv").info()
    assert ur["points_units"] == "m" and ur["points_units_how"] == 'stated by the header, "x[m]"'

    plain = calib.load_touched(PLAIN)
    assert plain.layout == PointsLayout(units_how='stated on line 2, "# units: mm"') and plain.layout.notes == ()
    assert plain.info()["points_ids"] == "rows in touch order (vertex 1 first)"


def test_the_test_set_is_made_again_identically(tmp_path: Path, monkeypatch) -> None:
    spec = importlib.util.spec_from_file_location("make_controller_exports", EXPORTS / "make.py")
    make = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(make)
    monkeypatch.setattr(make, "HERE", tmp_path)
    make.main()
    made = sorted(p.name for p in tmp_path.iterdir())
    committed = sorted(p.name for p in EXPORTS.iterdir() if p.name != "make.py" and p.is_file())
    assert made == committed
    for name in made:
        assert hashlib.sha256((tmp_path / name).read_bytes()).hexdigest() == hashlib.sha256((EXPORTS / name).read_bytes()).hexdigest(), name


# ----------------------------------------------------------------- through the CLI


def _calibrate(folder: Path, points: Path, capfd) -> tuple[np.ndarray, str, dict]:
    out, report = folder / f"{points.stem}_m.txt", folder / f"{points.stem}_report.json"
    code = main(["calibrate", "--points", str(points), "--cloud", str(EXAMPLES / "cloud_mm.ply"), "--out", str(out), "--report", str(report)])
    stdout, err = capfd.readouterr() if capfd is not None else ("", "")
    assert code == 0, err
    return calib.read_matrix(out), stdout, json.loads(report.read_text())


@pytest.fixture(scope="module")
def plain_run(tmp_path_factory) -> tuple[Path, np.ndarray]:
    folder = tmp_path_factory.mktemp("plain")
    out = folder / "m.txt"
    assert main(["calibrate", "--points", str(PLAIN), "--cloud", str(EXAMPLES / "cloud_mm.ply"), "--out", str(out)]) == 0
    return out, calib.read_matrix(out)


@pytest.mark.parametrize(
    ("name", "points_line", "notes"),
    [
        pytest.param("abb_robotstudio.csv", 'points: 15 rows read, units mm (not stated; mm assumed), semicolon-separated, decimal comma, vertex ids from column "Name"',
                     ["points: orientation columns q1, q2, q3, q4 " + ORIENTATION_NOTE], id="abb"),
        pytest.param("ur_metres.csv", 'points: 15 rows read, units m (stated by the header, "x[m]"), comma-separated, vertex ids from column "id"',
                     ["points: orientation columns rx, ry, rz " + ORIENTATION_NOTE], id="ur"),
        pytest.param("spreadsheet.txt", 'points: 15 rows read, units mm (stated by the header, "X (mm)"), tab-separated, decimal comma, vertex ids from column "Vertex"',
                     [], id="spreadsheet"),
    ],
)
def test_calibrate_on_an_export_gives_the_plain_files_matrix(plain_run, tmp_path: Path, capfd, name: str, points_line: str, notes: list[str]) -> None:
    matrix, stdout, report = _calibrate(tmp_path, EXPORTS / name, capfd)

    np.testing.assert_allclose(matrix, plain_run[1], atol=ATOL_MATRIX, rtol=0)
    lines = stdout.splitlines()
    at = lines.index(points_line)  # the points line, then one line per group of columns read past, then the cloud's
    assert lines[at + 1:at + 1 + len(notes)] == notes and lines[at + 1 + len(notes)].startswith("cloud: ")
    assert report["points_notes"] == [n.removeprefix("points: ") for n in notes]
    assert f", {report['points_separator']}-separated" in points_line
    assert report["points_decimal_comma"] is ("decimal comma" in points_line) and report["points_rows"] == 15


def test_the_plain_file_prints_its_points_line(plain_run, tmp_path: Path, capfd) -> None:
    _, stdout, report = _calibrate(tmp_path, PLAIN, capfd)
    assert 'points: 15 rows read, units mm (stated on line 2, "# units: mm"), whitespace-separated, rows in touch order (vertex 1 first)' in stdout.splitlines()
    assert report["points_notes"] == [] and report["points_units"] == "mm"


def test_verify_and_transform_read_an_export(plain_run, tmp_path: Path, capfd) -> None:
    matrix_file, base_from_camera = plain_run
    code = main(["verify", "--matrix", str(matrix_file), "--points", str(EXPORTS / "kuka.csv"), "--cloud", str(EXAMPLES / "cloud_mm.ply"),
                 "--report", str(tmp_path / "v.json")])
    stdout, err = capfd.readouterr()
    assert code == 0, err
    assert 'points: 15 rows read, units mm (not stated; mm assumed), semicolon-separated, vertex ids from column "Point"' in stdout
    assert "points: orientation columns A, B, C " + ORIENTATION_NOTE in stdout and 'points: columns "S", "T" ignored: not a position' in stdout
    report = json.loads((tmp_path / "v.json").read_text())
    assert report["points_orientation_columns"] == ["A", "B", "C"] and report["points_ignored_columns"] == ["S", "T"]
    # Each row compared with the vertex its id names (rows in the file's order).
    assert [r["vertex"] for r in report["points"]] == list(calib.load_touched(EXPORTS / "kuka.csv").vertex_ids)

    # transform maps the rows in the file's order and writes them back in the file's unit (metres here).
    out = tmp_path / "camera.txt"
    assert main(["transform", "--matrix", str(matrix_file), "--inverse", str(EXPORTS / "ur_metres.csv"), str(out)]) == 0
    capfd.readouterr()
    assert "# units: m" in out.read_text().splitlines()
    ur = calib.load_touched(EXPORTS / "ur_metres.csv")
    expected = calib.apply_transform(calib.invert_transform(base_from_camera), ur.points_m)
    np.testing.assert_allclose(calib.read_points(out), expected, atol=1e-9, rtol=0)  # 1 nm: the 9 decimals write_points keeps in m


def test_a_bad_export_is_refused_by_calibrate_on_one_line(tmp_path: Path, capfd) -> None:
    lines = (EXPORTS / "abb_robotstudio.csv").read_text().splitlines()
    row = next(i for i, line in enumerate(lines) if line.startswith("Vertex_13;"))
    fields = lines[row].split(";")
    fields[2] = "-133,434.369"
    lines[row] = ";".join(fields)
    bad = tmp_path / "abb_bad.csv"
    bad.write_text("\n".join(lines) + "\n")
    before = sorted(p.name for p in tmp_path.iterdir())
    code = main(["calibrate", "--points", str(bad), "--cloud", str(EXAMPLES / "cloud_mm.ply"), "--out", str(tmp_path / "m.txt")])
    stdout, err = capfd.readouterr()
    assert code == 2 and stdout == "" and len(err.strip().splitlines()) == 1
    assert f'abb_bad.csv, line {row + 1}, column "Y": "-133,434.369" has both "," and "."' in err
    assert sorted(p.name for p in tmp_path.iterdir()) == before


# ----------------------------------------------------------------- refusals


@pytest.mark.parametrize(
    ("text", "match"),
    [
        pytest.param("No,X (mm),Y (mm),Z (mm)\n1,1,2,3\n2,4,5,6\n3,7,1.2.3,9\n",
                     r'p\.csv, line 4, column "Y \(mm\)": "1\.2\.3" is not a number; expected a coordinate in mm$', id="bad-number"),
        pytest.param("Name;X;Y;Z\nV1;1,5;2,5;3,5\nV2;4,5;abc;6\n",
                     r'line 3, column "Y": "abc" is not a number; expected a coordinate in mm with a decimal comma$', id="bad-number-decimal-comma"),
        pytest.param("No;X;Y;Z\n1;;2;3\n", r'line 2, column "X": empty; expected a coordinate in mm$', id="empty-value"),
        pytest.param("X (cm);Y (cm);Z (cm)\n1;2;3\n", r"""line 1, column "X \(cm\)": unknown unit 'cm'; expected 'mm' or 'm'$""", id="unknown-unit-cm"),
        pytest.param("id x[in] y[in] z[in]\n1 1 2 3\n", r"""line 1, column "x\[in\]": unknown unit 'in'; expected 'mm' or 'm'$""", id="unknown-unit-inch"),
        pytest.param("X (mm);Y (m);Z (mm)\n1;2;3\n", r"line 1: column header 'X \(mm\) Y \(m\) Z \(mm\)' mixes units \['m', 'mm'\]; expected one unit$", id="two-units"),
        pytest.param("# units: m\nNo,X (mm),Y (mm),Z (mm)\n1,1,2,3\n", r"line 2: column header says 'mm' but line 1 says units 'm'; expected one unit$",
                     id="header-against-units-line"),
        pytest.param("Name;X;Y;Z\nVertex_3;1;2;3\nP1;4;5;6\nV3;7;8;9\n",
                     r'p\.csv: id 3 on lines 2 and 4; each vertex id may appear once \(column "Name": "Vertex_3" and "V3"\)$', id="duplicate-ids"),
        pytest.param("Name;X;Y;Z\nCorner;1;2;3\n", r'line 2, column "Name": "Corner" names no vertex number; expected a number, alone or after P, V', id="id-without-number"),
        pytest.param("Name;X;Y;Z\nCube2_V3;1;2;3\n", r'line 2, column "Name": "Cube2_V3" holds 2 numbers; expected one vertex number', id="id-two-numbers"),
        pytest.param("Name;X;Y;Z\nTarget_10;1;2;3\n", r'line 2, column "Name": "Target_10" is not a vertex name', id="id-other-word"),
        pytest.param("No;X;Y;Z\n2.5;1;2;3\n", r'line 2, column "No": "2\.5" is not a whole number >= 1$', id="fractional-id"),
        pytest.param('x,y,z\n"1,5","2,5","3,5"\n',
                     r"""line 2, column "x": "1,5" has a decimal comma, ambiguous in a comma-separated file; separate the columns with ';' or tabs""",
                     id="decimal-comma-quoted-in-commas"),
        pytest.param("x,y,z\n1,5,2,5,3,5\n", r"line 2: 6 values, expected 3 as the header on line 1 names; a decimal comma needs ';' or tab separators$",
                     id="decimal-comma-with-commas"),
        pytest.param("1,5,2,5,3,5\n", r"line 1: 6 values, expected 3 \(x y z\) or 4 \(index x y z\) .*; a decimal comma needs ';' or tab separators",
                     id="decimal-comma-with-commas-headerless"),
        pytest.param("X;Y;Z\n1,5;2.5;3\n", r'line 2, column "Y": "2\.5" has a decimal point, but "1,5" on line 2 has a decimal comma; expected one decimal mark$',
                     id="two-decimal-marks"),
        pytest.param("X;Y;Z\n1.000,5;2;3\n", r'line 2, column "X": "1\.000,5" has both "," and "."; expected one decimal mark and no thousands separator$',
                     id="thousands-separator"),
        pytest.param("No;X;Y;Z\n1;2;3\n", r"line 2: 3 values, expected 4 as the header on line 1 names$", id="too-few-columns"),
        pytest.param("No,X,Y\n1,2,3\n", r"line 1: column header 'No X Y'; expected 'x y z' or 'index x y z'", id="no-z-column"),
        pytest.param("Foo;X;Y;Z\n1;2;3;4\n", r'line 1, column "Foo": unknown column; expected x y z \(unit in brackets\), an id', id="unknown-column"),
        pytest.param("P;X;Y;Z;W\n1;1;2;3;180\n", r'line 1, column "P": an orientation name before x y z; expected orientation after them', id="orientation-before-xyz"),
        pytest.param("No;Name;X;Y;Z\n1;V1;1;2;3\n", r'line 1: columns "No" and "Name" both look like the vertex id; expected one such column', id="two-id-columns"),
        pytest.param("No,UF,X,Y,Z\n1,0,1,2,3\n2,3,4,5,6\n", r'line 3, column "UF": user frame "3"; expected 0, the robot base frame', id="user-frame"),
        pytest.param("vertex x y z\nvertex 3 1 2 3\n", r"line 2: 5 values, expected 4 as the header on line 1 names; an id with a space in it \('vertex 3'\) needs",
                     id="id-with-space-in-whitespace-file"),
        pytest.param("1 2 3 4 5 6 7\n", r"line 1: 7 values, expected 3 \(x y z\) or 4 \(index x y z\) .*; more columns need a header line", id="seven-columns-headerless"),
    ],
)
def test_bad_exports_are_refused_naming_line_column_and_expectation(tmp_path: Path, text: str, match: str) -> None:
    path = tmp_path / "p.csv"
    path.write_text(text)
    with pytest.raises(InputError, match=match) as exc_info:
        load_points_table(path)
    message = str(exc_info.value)
    assert "\n" not in message and message.startswith(f"points file {path}")
    assert len(message.replace(str(path), "p.csv")) <= MAX_FIRST_LINE, message


@pytest.mark.parametrize(
    ("text", "ids", "expected_mm"),
    [
        pytest.param("P[3],1,2,3\nPR[1],4,5,6\nvertex_2,7,8,9\n", [3, 1, 2], [[1, 2, 3], [4, 5, 6], [7, 8, 9]], id="headerless-names"),
        pytest.param("Point\tX (mm)\tY (mm)\tZ (mm)\tNote\r\nXP7\t1,25\t-2\t3e1\t\r\n V02 \t4\t5\t6\tretouched\r\n", [7, 2], [[1.25, -2, 30], [4, 5, 6]],
                     id="tab-kuka-xp-padded-empty-note"),
        pytest.param("X;Y;Z;\n1;2;3;\n4;5;6\n", None, [[1, 2, 3], [4, 5, 6]], id="trailing-separator"),
        pytest.param("POS_X [MM], POS_Y [MM], POS_Z [MM], UF\n1, 2, 3, 0\n", None, [[1, 2, 3]], id="upper-case-prefix-user-frame-0"),
    ],
)
def test_more_layouts_are_read(tmp_path: Path, text: str, ids, expected_mm) -> None:
    path = tmp_path / "p.csv"
    path.write_text(text, newline="")
    table = load_points_table(path)
    np.testing.assert_allclose(table.points_m, np.array(expected_mm, float) * 1e-3, atol=ATOL_SAME_DIGITS_M, rtol=0)
    assert (None if table.ids is None else table.ids.tolist()) == ids


def test_a_windows_1252_file_is_read(tmp_path: Path) -> None:
    """Excel's plain 'Text' export is Windows-1252, not UTF-8: a degree sign in the header must not stop the reader."""
    path = tmp_path / "p.txt"
    path.write_bytes("Name\tX (mm)\tY (mm)\tZ (mm)\tRz (°)\nV1\t1,5\t2\t3\t90\n".encode("cp1252"))
    table = load_points_table(path)
    assert table.layout.encoding == "Windows-1252" and table.layout.orientation_columns == ("Rz (°)",)
    np.testing.assert_allclose(table.points_m, [[1.5e-3, 2e-3, 3e-3]], atol=ATOL_SAME_DIGITS_M, rtol=0)


def test_vertex_ids_must_agree_with_an_export_id_column(tmp_path: Path) -> None:
    path = EXPORTS / "ur_metres.csv"
    ids = calib.load_touched(path).vertex_ids
    assert calib.load_touched(path, vertex_ids=list(ids)).vertex_ids == ids
    with pytest.raises(InputError, match=re.escape('--vertex-ids 1,2,3,4,5,6,7,8,9,10,11,12,13,14,15 disagrees with the column "id" of points file')):
        calib.load_touched(path, vertex_ids=list(range(1, 16)))
