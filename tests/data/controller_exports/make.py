"""Write the controller-export test set from ``assets/examples/points.txt``: one small file per layout.

Run from the repository root: ``python tests/data/controller_exports/make.py``. The files are committed; rerun
this after changing it (``tests/test_controller_points.py`` reads them and checks them against the plain file).

Each file imitates how one controller or tool writes a list of touched points, with that layout's quirks: header
names, units in the header, an id column, orientation columns (made up but consistent: one rotation per row, written
in each controller's own convention), separators, a decimal comma, a byte-order mark, CRLF line ends, rows in
another order. The positions are the example's, written with the digits the layout keeps (3 decimals on FANUC and
KUKA pendants, the example's 6 elsewhere; metres with 9). The first comment lines of each file say what it imitates;
real exports have no ``#`` lines, which the reader skips.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
PLAIN = HERE.parents[2] / "assets" / "examples" / "points.txt"
ORDER = [7, 2, 13, 1, 10, 15, 4, 9, 12, 3, 6, 14, 8, 5, 11]  # the shuffled files' vertex order, fixed so the files do not change


def plain_mm() -> np.ndarray:
    """(15, 3) the example's touched vertices, mm, robot base frame, vertex 1 first."""
    return np.loadtxt(PLAIN, comments="#")


def wpr_deg(i: int) -> tuple[float, float, float]:
    """A probe pointing down, tilted a little and turned about the vertical, for vertex ``i`` (1-based): FANUC W, P, R in degrees."""
    return 175.0 + 2.5 * (i % 3), -5.0 + 0.75 * i, -150.0 + 21.0 * i


def matrix_from_wpr(w: float, p: float, r: float) -> np.ndarray:
    """Rotation of FANUC W P R (degrees): about the fixed x, then y, then z axes, R = Rz(r) Ry(p) Rx(w); KUKA A B C = R P W."""
    w, p, r = np.radians([w, p, r])
    rx = np.array([[1, 0, 0], [0, math.cos(w), -math.sin(w)], [0, math.sin(w), math.cos(w)]])
    ry = np.array([[math.cos(p), 0, math.sin(p)], [0, 1, 0], [-math.sin(p), 0, math.cos(p)]])
    rz = np.array([[math.cos(r), -math.sin(r), 0], [math.sin(r), math.cos(r), 0], [0, 0, 1]])
    return rz @ ry @ rx


def quat_wxyz_from_matrix(m: np.ndarray) -> np.ndarray:
    """ABB's q1 q2 q3 q4: the unit quaternion w x y z, w >= 0 (Shepperd's method)."""
    t = np.trace(m)
    k = int(np.argmax([t, m[0, 0], m[1, 1], m[2, 2]]))
    if k == 0:
        s = 2.0 * math.sqrt(1.0 + t)
        q = [s / 4, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    elif k == 1:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = [(m[2, 1] - m[1, 2]) / s, s / 4, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
    elif k == 2:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, s / 4, (m[1, 2] + m[2, 1]) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, s / 4]
    q = np.array(q)
    return q if q[0] >= 0 else -q


def rotvec_from_matrix(m: np.ndarray) -> np.ndarray:
    """UR's rx ry rz: the rotation vector (axis times angle, radians)."""
    q = quat_wxyz_from_matrix(m)
    angle = 2.0 * math.atan2(np.linalg.norm(q[1:]), q[0])
    return q[1:] / np.linalg.norm(q[1:]) * angle


def comma(text: str) -> str:
    return text.replace(".", ",")


def write(name: str, text: str, *, bom: bool = False, crlf: bool = False) -> None:
    data = text.replace("\n", "\r\n") if crlf else text
    (HERE / name).write_bytes(("\ufeff" if bom else "").encode() + data.encode("utf-8"))


def main() -> None:
    xyz = plain_mm()
    rot = {i: matrix_from_wpr(*wpr_deg(i)) for i in range(1, 16)}

    lines = ["# Imitates a FANUC position-register list saved as CSV (PR[1]..PR[15], user frame 0, the probe's tool frame):",
             "# No = the register number, here the vertex number; Comment = the register comment; X Y Z in mm and W P R in degrees,",
             "# 3 decimals as the teach pendant shows them; no unit in the header (mm is the default).",
             "No,Comment,X,Y,Z,W,P,R"]
    for i in range(1, 16):
        x, y, z = xyz[i - 1]
        w, p, r = wpr_deg(i)
        lines.append(f'{i},"VERTEX {i}",{x:.3f},{y:.3f},{z:.3f},{w:.3f},{p:.3f},{r:.3f}')
    write("fanuc_pr.csv", "\n".join(lines) + "\n")

    lines = ["# Imitates a RobotStudio target list copied to a spreadsheet in a European locale and saved as CSV:",
             "# ';' between the columns, a decimal comma, robtarget names Vertex_<n>, X Y Z in mm, the orientation as the quaternion",
             "# q1..q4 (w x y z); the targets in the order they were listed, not the vertex order.",
             "Name;X;Y;Z;q1;q2;q3;q4"]
    for i in ORDER:
        x, y, z = xyz[i - 1]
        q = quat_wxyz_from_matrix(rot[i])
        lines.append(";".join([f"Vertex_{i}", *(comma(f"{v:.6f}") for v in (x, y, z)), *(comma(f"{v:.6f}") for v in q)]))
    write("abb_robotstudio.csv", "\n".join(lines) + "\n")

    lines = ["# Imitates a KUKA point list (the E6POS of a .dat file, XP<n>, tabulated by WorkVisual or by hand): ';' between the",
             "# columns, a decimal point, points named P<n>, X Y Z in mm, A B C in degrees (about z, y, x), status S and turn T;",
             "# 3 decimals; rows in another order."]
    lines.append("Point;X;Y;Z;A;B;C;S;T")
    for i in ORDER[::-1]:
        x, y, z = xyz[i - 1]
        w, p, r = wpr_deg(i)
        lines.append(f"P{i};{x:.3f};{y:.3f};{z:.3f};{r:.3f};{p:.3f};{w:.3f};2;{35 + i % 2}")
    write("kuka.csv", "\n".join(lines) + "\n")

    lines = ["# Imitates a UR (Universal Robots) waypoint list written by a URScript or RTDE logger: ',' between the columns,",
             "# positions in metres (the unit in brackets, x[m]), the orientation as the rotation vector rx ry rz in radians,",
             "# a numeric id; rows in another order."]
    lines.append("id,x[m],y[m],z[m],rx,ry,rz")
    for i in ORDER:
        x, y, z = xyz[i - 1] * 1e-3
        rv = rotvec_from_matrix(rot[i])
        lines.append(f"{i},{x:.9f},{y:.9f},{z:.9f},{rv[0]:.6f},{rv[1]:.6f},{rv[2]:.6f}")
    write("ur_metres.csv", "\n".join(lines) + "\n")

    lines = ["# Imitates a spreadsheet (LibreOffice Calc, European locale) saved as tab-separated UTF-8 text: a byte-order mark,",
             "# CRLF line ends, tabs between the columns, a decimal comma, units in the header as X (mm), ids written as 'vertex <n>'."]
    lines.append("Vertex\tX (mm)\tY (mm)\tZ (mm)")
    for i in range(1, 16):
        x, y, z = xyz[i - 1]
        lines.append("\t".join([f"vertex {i}", *(comma(f"{v:.6f}") for v in (x, y, z))]))
    write("spreadsheet.txt", "\n".join(lines) + "\n", bom=True, crlf=True)

    lines = ["# Imitates Excel's 'Unicode Text' export (European locale): UTF-16 little-endian with a byte-order mark, CRLF line",
             "# ends, tabs, a decimal comma, ids as plain numbers in a column 'No.', units in brackets as X [mm]; rows in another order."]
    lines.append("No.\tX [mm]\tY [mm]\tZ [mm]")
    for i in ORDER[::-1]:
        x, y, z = xyz[i - 1]
        lines.append("\t".join([str(i), *(comma(f"{v:.6f}") for v in (x, y, z))]))
    (HERE / "excel_unicode.txt").write_bytes("\ufeff".encode("utf-16-le") + ("\r\n".join(lines) + "\r\n").encode("utf-16-le"))

    lines = ["# Imitates a fixed-width report printed by an offline-programming tool: columns aligned with spaces, names V<n>,",
             "# units in the header as X (mm) and Rx (deg) (fixed-axis x, y, z angles); rows in another order."]
    lines.append(f"{'Point':<6}{'X (mm)':>14}{'Y (mm)':>14}{'Z (mm)':>14}{'Rx (deg)':>10}{'Ry (deg)':>10}{'Rz (deg)':>10}")
    for i in ORDER[3:] + ORDER[:3]:
        x, y, z = xyz[i - 1]
        w, p, r = wpr_deg(i)
        lines.append(f"{'V' + str(i):<6}{x:>14.6f}{y:>14.6f}{z:>14.6f}{w:>10.2f}{p:>10.2f}{r:>10.2f}")
    write("whitespace.txt", "\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
