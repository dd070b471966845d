"""The demo's recording served by ``cubecal view --web`` and opened in a real browser: headless Chromium (Debian's
``chromium-headless-shell`` or ``chromium``, which ``.ci/run`` installs with apt) driven by Playwright, WebGL on
SwiftShader.

It checks what the issue asks: the viewer started and holds the recording (``window._handle`` is set and the
viewer's state names the recording as the active one; ``get_active_recording_id()`` is gone in rerun-sdk 0.46.1, see
``tests/_rerun_web.py``), it shows the recording's own layout, it has not panicked, and a screenshot of the 3D view
is not blank. The screenshot is kept in ``ci-artifacts/`` (``CUBECAL_ARTIFACTS`` to move it).

Without Chromium the test says so and is skipped, unless ``CUBECAL_REQUIRE_BROWSER=1`` (``.ci/run`` sets it), where
a missing browser fails it. The first frame under SwiftShader costs 20-40 s on this 2-core machine; hence ``slow``.
"""

from __future__ import annotations

import io
import os
import queue
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from _rerun_web import GET_BLUEPRINT_REQUEST, blueprint_json, viewer_state
from _twin_cache import NOISE_FREE_KINECT_DEMO, demo_run

ROOT = Path(__file__).resolve().parents[1]
CANDIDATES = ("/usr/lib/chromium/chromium-headless-shell", "/usr/lib/chromium/chromium", "chromium-headless-shell", "chromium")
READY_TIMEOUT_S = 300.0
URL_TIMEOUT_S = 120.0
ANSWER_TIMEOUT_MS = 60_000  # page.evaluate has no timeout of its own: a promise the viewer never settles is raced against this

pytestmark = pytest.mark.slow


def _chromium() -> str | None:
    env = os.environ.get("CUBECAL_CHROMIUM")
    for c in ((env,) if env else CANDIDATES):
        path = c if os.path.isabs(c) else shutil.which(c)
        if path and os.path.isfile(path) and os.access(path, os.X_OK):
            return path
    return None


def _need(what: str, why: str):
    if os.environ.get("CUBECAL_REQUIRE_BROWSER") == "1":
        pytest.fail(f"{what} is missing ({why}), and CUBECAL_REQUIRE_BROWSER=1 says this run must have it")
    pytest.skip(f"{what} is missing: {why}")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_the_served_demo_opens_in_headless_chromium(tmp_path: Path) -> None:
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        _need("Playwright", "pip install -c requirements.lock -e '.[twin,test]' installs it")
    exe = _chromium()
    if exe is None:
        _need("Chromium", "no pip package can download a browser here; install Debian's: apt-get install --no-install-recommends chromium-headless-shell")
    from PIL import Image

    import rerun as rr

    from sim.twin.recording import VIEW_NAMES

    # The noise-free Kinect demo's recording, with a light cloud: the one the teaching tests read (made once per run).
    run = demo_run(*NOISE_FREE_KINECT_DEMO, record=True)
    assert run.code == 0, run.err
    rrd = run.folder / "recording.rrd"
    recording_id = rr.chunk.RrdReader(str(rrd)).recordings()[0].recording_id

    web, grpc = _free_port(), _free_port()
    server = subprocess.Popen([sys.executable, "-m", "sim.cli", "view", str(rrd), "--web", "--port", str(web), "--grpc-port", str(grpc)],
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=tmp_path)
    # The server's output is read by a thread, so that a server which neither prints its URL nor exits fails the test in time.
    lines: queue.Queue = queue.Queue()

    def pump() -> None:
        for x in iter(server.stdout.readline, ""):
            lines.put(x)
        lines.put(None)

    pumped = threading.Thread(target=pump, daemon=True)
    pumped.start()
    try:
        url, said, deadline = None, [], time.monotonic() + URL_TIMEOUT_S
        while url is None and time.monotonic() < deadline:
            try:
                line = lines.get(timeout=max(0.1, deadline - time.monotonic()))
            except queue.Empty:
                break
            if line is None:  # the server exited
                break
            said.append(line)
            if line.strip().startswith("http://127.0.0.1:"):
                url = line.strip()
        assert url is not None, f"cubecal view --web printed no URL within {URL_TIMEOUT_S:.0f} s; it said {''.join(said)[-500:]!r}"
        assert "renderer=webgl" in url
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=exe, headless=True, args=["--use-angle=swiftshader", "--enable-unsafe-swiftshader"])
            page = browser.new_page(viewport={"width": 1000, "height": 640})
            console: list[str] = []
            page.on("console", lambda m: console.append(m.text) if m.type in ("error", "warning") else None)
            # Nothing leaves this machine: the viewer's files and the recording come from the two local servers; the page's web font
            # and any other outside request are refused at once.
            local = (f"http://127.0.0.1:{web}/", f"http://127.0.0.1:{grpc}/")
            page.route("**/*", lambda route: route.continue_() if route.request.url.startswith(local) else route.abort())
            page.goto(url + "&persist=0", wait_until="load", timeout=120_000)

            deadline = time.monotonic() + READY_TIMEOUT_S
            expected_store = f"Recording:cubecal:{recording_id}"
            state = None
            while time.monotonic() < deadline:
                got = page.evaluate("() => window._handle ? {panicked: window._handle.has_panicked(), state: Array.from(window._handle.viewer_state())} : null")
                if got is not None:
                    assert not got["panicked"], page.evaluate("() => window._handle.panic_message()")
                    state = viewer_state(got["state"])
                    names = {v.get("name") for v in state["views"]}
                    if state["active_store_id"] == expected_store and not state["loading"] and set(VIEW_NAMES) <= names:
                        break
                time.sleep(0.5)
            else:
                pytest.fail(f"the viewer did not show the recording within {READY_TIMEOUT_S:.0f} s; last state {state}, console {console[-5:]}")

            # The layout is the recording's: every view with its kind and origin, and no view reports an error.
            views = {v["name"]: (v.get("class"), v.get("origin")) for v in state["views"]}
            for name, (kind, origin) in VIEW_NAMES.items():
                assert views[name] == (kind, origin), (name, views[name])
            assert not [r for v in state["views"] for r in v["reports"] if "rror" in str(r)], state["views"]
            # The next frame's answer: the active blueprint, whose time panel is on the method's timeline.
            answer = page.evaluate(f"""async () => Array.from(await Promise.race([
                window._handle.viewer_control(new Uint8Array({GET_BLUEPRINT_REQUEST})),
                new Promise((_, no) => setTimeout(() => no(new Error("no get_blueprint answer within {ANSWER_TIMEOUT_MS} ms")), {ANSWER_TIMEOUT_MS}))]))""")
            active = blueprint_json(answer)
            assert any(v.get("TimePanelBlueprint", {}).get("timeline") == "step" for v in active.values()), sorted(active)

            png = page.screenshot(timeout=180_000)
            artifacts = Path(os.environ.get("CUBECAL_ARTIFACTS", ROOT / "ci-artifacts"))
            artifacts.mkdir(parents=True, exist_ok=True)
            (artifacts / "browser_viewer.png").write_bytes(png)
            assert not page.evaluate("() => window._handle.has_panicked()")
            assert "Rerun has crashed" not in page.evaluate("() => document.body.innerText")
            assert not [c for c in console if "panicked" in c or "Rerun has crashed" in c or "Failed to start" in c], console
            browser.close()

        # The 3D view of the cell (top left: 3/5 of the width, 3/5 of the left column) is not blank.
        img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(float)
        h, w, _ = img.shape
        cell = img[int(0.08 * h):int(0.5 * h), int(0.02 * w):int(0.58 * w)]
        grey = cell.mean(axis=2)
        assert grey.std() > 8.0, f"the 3D view looks blank: grey std {grey.std():.2f} (screenshot in {artifacts / 'browser_viewer.png'})"
    finally:
        server.send_signal(signal.SIGTERM)
        try:
            server.wait(timeout=20)
        except subprocess.TimeoutExpired:
            server.kill()
            raise
        pumped.join(timeout=10)
        tail = "".join(x for x in list(lines.queue) if x is not None)
        assert server.returncode == 0 and "stopped (SIGTERM)" in tail, tail
