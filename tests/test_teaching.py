"""The demo for a class: its recording's layout and step texts, read back with Rerun's own reader; its summary picture;
``cubecal view``'s refusals. (The browser itself: ``tests/test_browser.py``.)"""

from __future__ import annotations

import subprocess
import sys
import uuid
from pathlib import Path

import numpy as np
import pytest

from sim.cli import main

from _refusal import assert_refusal  # noqa: E402
from sim.twin.recording import METHOD_STEPS, VIEW_NAMES

from _twin_cache import NOISE_FREE_KINECT_DEMO, demo_run

KINDS = {1: "Tabs", 2: "Horizontal", 3: "Vertical", 4: "Grid"}


@pytest.fixture(scope="module")
def demo() -> Path:
    """``cubecal demo --camera kinect360 --no-noise --recording-points 5000``'s folder, read only (one run per session,
    shared with tests/test_golden.py and tests/test_twin.py: tests/_twin_cache.py)."""
    run = demo_run(*NOISE_FREE_KINECT_DEMO, record=True)
    assert run.code == 0, run.err
    return run.folder


def _latest(store) -> dict:
    """{entity: {component: last value}} of a store whose entities are each written once (a blueprint)."""
    out: dict[str, dict] = {}
    for chunk in store.stream():
        rb = chunk.to_record_batch()
        skip = set(chunk.timeline_names) | {"rerun.controls.RowId"}
        comp = out.setdefault(chunk.entity_path, {})
        for name in rb.schema.names:
            if name not in skip:
                comp[name] = rb.column(name).to_pylist()[-1]
    return out


def _layout(bp: dict, entity: str) -> tuple:
    c = bp[entity]
    if entity.startswith("/container/"):
        return (KINDS[c["ContainerBlueprint:container_kind"][0]], tuple(_layout(bp, "/" + child.lstrip("/")) for child in c["ContainerBlueprint:contents"]))
    return (c["ViewBlueprint:class_identifier"][0], c["ViewBlueprint:display_name"][0], c["ViewBlueprint:space_origin"][0])


def test_the_recording_carries_its_layout(demo: Path) -> None:
    import rerun as rr

    reader = rr.chunk.RrdReader(str(demo / "recording.rrd"))
    assert len(reader.recordings()) == 1 and len(reader.blueprints()) == 1
    bp = _latest(reader.store(store=reader.blueprints()[0]))
    root = uuid.UUID(bytes=bytes(bp["/viewport"]["ViewportBlueprint:root_container"][0]))
    layout = _layout(bp, f"/container/{root}")
    names = list(VIEW_NAMES)
    view = {n: (kind, n, origin) for n, (kind, origin) in VIEW_NAMES.items()}
    assert layout == ("Horizontal", (("Vertical", (view[names[0]], view[names[1]])),
                                     ("Vertical", (view[names[2]], view[names[3]], ("Horizontal", (view[names[4]], view[names[5]]))))))
    assert bp["/time_panel"]["TimePanelBlueprint:timeline"] == ["step"]
    # The cloud view shows the camera frame's cloud, faces and vertices, not the depth image's frustum.
    cloud_view = next(e for e, c in bp.items() if c.get("ViewBlueprint:display_name") == [names[1]])
    assert set(bp[cloud_view + "/ViewContents"]["ViewContents:query"]) == {"$origin/cloud", "$origin/planes/**", "$origin/vertices_detected"}


def test_the_steps_come_in_the_method_order_with_their_texts(demo: Path) -> None:
    import rerun as rr

    store = rr.chunk.RrdReader(str(demo / "recording.rrd")).store()
    rows = []
    for chunk in store.stream().filter(content="/explain"):
        rb = chunk.to_record_batch()
        rows += list(zip(rb.column("step").to_pylist(), (t[0] for t in rb.column("TextDocument:text").to_pylist())))
    rows.sort()
    headings = [text.splitlines()[0] for _, text in rows]
    order = [next(k for k, (_, title) in enumerate(METHOD_STEPS) if h == f"## Step {k + 1} of 6: {title}") for h in headings]
    assert order == sorted(order) and set(order) == set(range(6)), headings  # every step, in the method's order
    texts = {k: text for k, (_, text) in zip(order, rows)}
    # Each says what happens, with this run's own numbers.
    assert "Touch 15 of 15" in rows[order.index(1) - 1][1]
    assert "KinectFusion" not in texts[1] and "single shot" in texts[1]  # noise-free: one frame
    assert "RANSAC" in texts[2] and "points" in texts[2]
    assert "Vertex 15" in texts[3]
    assert "Kabsch" in texts[4] and "mm RMS" in texts[4]
    assert "deg** off" in texts[5] and "poses the fit never saw" in texts[5]
    # One text per face measured, and one per vertex.
    faces = [t for k, t in zip(order, (r[1] for r in rows)) if k == 2]
    vertices = [t for k, t in zip(order, (r[1] for r in rows)) if k == 3]
    assert len(vertices) == 15 and len(faces) >= 9
    paths = {p.lstrip("/") for p in store.schema().entity_paths()}
    assert {"residuals/per_vertex/kabsch_mm", "residuals/per_vertex/true_error_mm", "world/vertices_estimated"} <= paths
    assert sum(p.startswith("residuals/faces/") for p in paths) >= 9


def test_the_demo_writes_its_summary_picture(demo: Path) -> None:
    from PIL import Image

    img = np.asarray(Image.open(demo / "summary.png").convert("L")).astype(float)
    assert img.shape[0] > 400 and img.shape[1] > 1200
    assert img.std() > 10.0  # not blank
    # Three panels: each third of the picture has drawing in it.
    for third in np.array_split(img, 3, axis=1):
        assert (third < 200).mean() > 0.01


def test_view_refuses_what_it_cannot_open(tmp_path: Path, monkeypatch, capfd) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert main(["view", str(tmp_path / "none.rrd"), "--web"]) == 2
    assert "no such file" in capfd.readouterr().err
    (tmp_path / "bad.rrd").write_text("not a recording")
    assert main(["view", str(tmp_path / "bad.rrd"), "--web"]) == 2
    assert "not a Rerun recording" in capfd.readouterr().err
    assert main(["view", str(tmp_path / "bad.rrd"), "--web", "--port", "0"]) == 2
    assert "1..65535" in capfd.readouterr().err


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the display check is Linux's (DISPLAY / WAYLAND_DISPLAY)")
def test_view_without_a_display_says_what_to_do(demo: Path, no_display, capfd) -> None:
    assert main(["view", str(demo / "recording.rrd")]) == 2
    text = assert_refusal(capfd.readouterr().err, prog="cubecal view")
    assert "no display" in text.splitlines()[0] and "--web" in text.splitlines()[0] and f"rerun {demo / 'recording.rrd'}" in text


def _free_ports(n: int) -> list[int]:
    import socket

    ports = []
    for _ in range(n):
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            ports.append(s.getsockname()[1])
    return ports


def _lines_until_url(proc) -> list[str]:
    """The server's output up to the line with the URL (the last one returned)."""
    lines = []
    for line in proc.stdout:
        lines.append(line)
        if line.strip().startswith("http://"):
            break
    return lines


@pytest.mark.parametrize("stop", ["SIGTERM", "SIGINT"])
def test_view_web_serves_and_stops_cleanly(demo: Path, stop: str) -> None:
    """The servers answer, the viewer's page comes from the installed wheel, and SIGTERM or Ctrl-C (SIGINT) stops it with exit 0."""
    import signal
    import time
    import urllib.request

    ports = _free_ports(2)
    # The child's SIGINT as a terminal gives it (a shell's background job would inherit it ignored).
    proc = subprocess.Popen([sys.executable, "-m", "sim.cli", "view", str(demo / "recording.rrd"), "--web", "--port", str(ports[0]), "--grpc-port", str(ports[1])],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        lines = _lines_until_url(proc)
        url = lines[-1].strip()
        assert url.startswith(f"http://127.0.0.1:{ports[0]}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{ports[1]}%2Fproxy"), lines
        for _ in range(50):
            try:
                page = urllib.request.urlopen(f"http://127.0.0.1:{ports[0]}/", timeout=5).read().decode()
                break
            except OSError:
                time.sleep(0.2)
        assert "re_viewer" in page
        wasm = urllib.request.urlopen(f"http://127.0.0.1:{ports[0]}/re_viewer_bg.wasm", timeout=30).read()
        assert wasm[:4] == b"\x00asm"
    finally:
        proc.send_signal(getattr(signal, stop))
        tail = proc.communicate(timeout=20)[0]
    assert proc.returncode == 0 and f"stopped ({'SIGTERM' if stop == 'SIGTERM' else 'Ctrl-C'})" in tail, tail


def test_demo_serve_prints_the_url(tmp_path: Path) -> None:
    """``cubecal demo --serve``: the demo's report, then the URL of its recording; SIGTERM stops it."""
    import signal

    web, grpc = _free_ports(2)
    proc = subprocess.Popen([sys.executable, "-m", "sim.cli", "demo", "--no-noise", "--recording-points", "2000", "--out", str(tmp_path / "d"), "--serve",
                             "--port", str(web), "--grpc-port", str(grpc)], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        lines = _lines_until_url(proc)
        assert any("rotation of base_from_camera" in line for line in lines), lines
        assert lines[-1].strip().startswith(f"http://127.0.0.1:{web}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{grpc}%2Fproxy&renderer=webgl"), lines
    finally:
        proc.send_signal(signal.SIGTERM)
        tail = proc.communicate(timeout=60)[0]
    assert proc.returncode == 0 and "stopped (SIGTERM)" in tail, tail
    assert (tmp_path / "d" / "summary.png").is_file()
