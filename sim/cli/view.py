"""``cubecal view RECORDING [--web] [--port N]``: open a recording in Rerun's viewer, native or in a browser.

``--web`` serves it with the web viewer of the installed ``rerun-sdk`` (its files ship inside the wheel; nothing is
downloaded): a gRPC server holds the recording (``RecordingStream.serve_grpc``) and a small HTTP server hands out the
viewer (``rerun.serve_web_viewer``). The command prints the URL to open and serves until Ctrl-C (or SIGTERM). Both
servers listen on every interface, so another machine opens the URL with this host's name in place of 127.0.0.1.
"""

from __future__ import annotations

import os
import signal
import sys
import time
from pathlib import Path
from urllib.parse import quote

from calib import CalibrationError, InputError

__all__ = ["add_view_command", "add_port_options", "MAX_POINTS_HELP", "serve_recording", "viewer_url", "has_display", "DEFAULT_WEB_PORT", "DEFAULT_GRPC_PORT"]

#: The web viewer's HTTP port and the recording's gRPC port by default (Rerun's own defaults).
DEFAULT_WEB_PORT = 9090
DEFAULT_GRPC_PORT = 9876
MAX_POINTS_HELP = ("at most this many cloud points in the recording (default 300000); fewer make a lighter recording, "
                   "for a browser on a slow machine")


def has_display() -> bool:
    """Whether a native window can open here (on Linux: ``DISPLAY`` or ``WAYLAND_DISPLAY`` is set)."""
    return not sys.platform.startswith("linux") or bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def viewer_url(web_port: int, grpc_url: str) -> str:
    """The browser URL of the web viewer on ``web_port`` connected to ``grpc_url``.

    ``renderer=webgl`` works everywhere, including software rendering without a GPU (WebGPU canvases stay blank there);
    ``hide_welcome_screen`` skips the welcome page, which would fetch its examples from the internet.
    """
    return f"http://127.0.0.1:{web_port}/?url={quote(grpc_url, safe='')}&renderer=webgl&hide_welcome_screen"


def _recording_ids(path: Path) -> tuple[str, str]:
    import rerun as rr

    if not path.is_file():
        raise InputError(f"recording {path}: no such file; expected a Rerun .rrd file (cubecal demo writes recording.rrd)")
    try:
        stores = rr.chunk.RrdReader(str(path)).recordings()
    except RuntimeError as exc:  # rerun's reader: not an RRD file, or a damaged one
        raise InputError(f"recording {path}: not a Rerun recording ({str(exc).splitlines()[0]}); expected an .rrd file") from None
    if not stores:
        raise InputError(f"recording {path}: holds no recording (only a layout?); expected the .rrd cubecal demo writes")
    return stores[0].application_id, stores[0].recording_id


def serve_recording(path: str | Path, *, web_port: int = DEFAULT_WEB_PORT, grpc_port: int = DEFAULT_GRPC_PORT, out=None) -> int:
    """Serve the recording at ``path`` to web browsers until Ctrl-C or SIGTERM; returns 0.

    The recording is sent with its own application and recording ids, so the viewer shows it with the layout it carries.

    Raises
    ------
    calib.InputError
        ``path`` is not a Rerun recording, or a port is not in 1..65535.
    calib.CalibrationError
        A port is taken (the message names it and the option that changes it).
    """
    import rerun as rr

    out = sys.stdout if out is None else out
    path = Path(path)
    for name, port in (("--port", web_port), ("--grpc-port", grpc_port)):
        if not 1 <= int(port) <= 65535:
            raise InputError(f"{name} {port}: expected a TCP port 1..65535")
    if web_port == grpc_port:
        raise InputError(f"--port and --grpc-port are both {web_port}; expected two different ports")
    app_id, recording_id = _recording_ids(path)
    rec = rr.RecordingStream(app_id, recording_id=recording_id, send_properties=False)
    try:
        grpc_url = rec.serve_grpc(grpc_port=grpc_port, server_memory_limit=f"{max(1, 2 * path.stat().st_size // 2**30 + 1)}GiB")
    except RuntimeError as exc:  # the gRPC port is taken
        raise CalibrationError(f"cannot serve the recording on port {grpc_port} ({str(exc).splitlines()[0]}); pass --grpc-port N for another") from None
    rec.log_file_from_path(path)  # every store of the file, its layout included
    try:
        rr.serve_web_viewer(web_port=web_port, open_browser=False, connect_to=grpc_url)
    except RuntimeError as exc:  # the web port is taken
        rec.disconnect()
        raise CalibrationError(f"cannot serve the web viewer on port {web_port} ({str(exc).splitlines()[0]}); pass --port N for another") from None
    stopping: list[str] = []
    previous = signal.signal(signal.SIGTERM, lambda *_: stopping.append("SIGTERM"))  # before the URL: whoever reads it may stop us at once
    try:
        print(f"serving {path} with Rerun's web viewer; open this URL in a browser (from another machine, put this host's name for 127.0.0.1):", file=out)
        print(f"  {viewer_url(web_port, grpc_url)}", file=out)
        print("press Ctrl-C to stop", file=out, flush=True)
        while not stopping:
            time.sleep(0.2)
    except KeyboardInterrupt:
        stopping.append("Ctrl-C")
    finally:
        signal.signal(signal.SIGTERM, previous)
        rec.disconnect()  # stops the gRPC server; the web viewer's server ends with the process
    print(f"stopped ({stopping[0]})", file=out, flush=True)
    return 0


def _run_view(args) -> int:
    path = Path(args.recording)
    if args.web:
        return serve_recording(path, web_port=args.port, grpc_port=args.grpc_port)
    _recording_ids(path)  # a bad file is refused before any viewer starts
    if not has_display():
        raise CalibrationError(f"no display here (neither DISPLAY nor WAYLAND_DISPLAY is set), so the native viewer cannot open; use --web\n"
                               f"run 'cubecal view {path} --web' and open the URL it prints in any browser, or copy {path} to a machine with a display "
                               f"and run 'rerun {path}' there")
    import subprocess

    # The rerun-sdk wheel ships the native viewer; `python -m rerun FILE` opens it on the recording.
    subprocess.Popen([sys.executable, "-m", "rerun", str(path)])
    print(f"opened {path} in Rerun's viewer")
    return 0


def add_view_command(sub) -> None:
    """The ``view`` subcommand."""
    p = sub.add_parser("view", help="open a recording in Rerun's viewer: native, or in a browser with --web",
                       description="Open a Rerun recording (cubecal demo's recording.rrd) in the viewer. --web serves it with the web viewer shipped in "
                                   "rerun-sdk and prints the URL; any browser then shows it, with no Rerun installed there. Ctrl-C stops it.")
    p.add_argument("recording", help="the .rrd file (cubecal demo writes recording.rrd)")
    p.add_argument("--web", action="store_true", help="serve it to web browsers instead of opening the native viewer")
    add_port_options(p)
    p.set_defaults(func=_run_view)


def add_port_options(p) -> None:
    """``--port`` and ``--grpc-port`` (for ``view --web`` and ``demo --serve``)."""
    p.add_argument("--port", type=int, default=DEFAULT_WEB_PORT, help=f"the web viewer's HTTP port (default {DEFAULT_WEB_PORT})")
    p.add_argument("--grpc-port", type=int, default=DEFAULT_GRPC_PORT, help=f"the port the recording is served on (default {DEFAULT_GRPC_PORT})")
