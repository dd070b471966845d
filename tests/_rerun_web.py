"""Reading the Rerun web viewer's state in a browser test (rerun-sdk 0.46.1).

``window._handle.viewer_state()`` returns the Viewer Control API's ``GetViewerStateResponse`` (protobuf,
``rerun/v1alpha1/viewer_control.proto``) as bytes; ``window._handle.viewer_control(request)`` answers a
``ViewerControlRequest``. The proto is ``v1alpha1``, with no compatibility promise: the field numbers below are those
of rerun-sdk 0.46.1 (the lock's), checked against its running viewer. The wire format is decoded here in a few lines,
so the test needs no protobuf package. (``get_active_recording_id()``, which older viewers had, is not in 0.46.1.)
"""

from __future__ import annotations

import json

#: ``ViewerControlRequest{get_blueprint = 12: {}}``: answered on the viewer's next frame with the active blueprint as JSON.
GET_BLUEPRINT_REQUEST = [0x62, 0x00]


def _varint(b: bytes, i: int) -> tuple[int, int]:
    x = s = 0
    while True:
        c = b[i]
        i += 1
        x |= (c & 0x7F) << s
        s += 7
        if c < 0x80:
            return x, i


def fields(b: bytes) -> list[tuple[int, int | bytes]]:
    """A protobuf message's fields in order: (number, value); an int for varints, bytes for length-delimited ones."""
    out, i = [], 0
    while i < len(b):
        key, i = _varint(b, i)
        number, wire = key >> 3, key & 7
        if wire == 0:
            value, i = _varint(b, i)
        elif wire == 2:
            n, i = _varint(b, i)
            value = bytes(b[i:i + n])
            i += n
        elif wire == 1:
            value, i = bytes(b[i:i + 8]), i + 8
        elif wire == 5:
            value, i = bytes(b[i:i + 4]), i + 4
        else:
            raise ValueError(f"protobuf wire type {wire} is not handled")
        out.append((number, value))
    return out


def viewer_state(raw) -> dict:
    """``GetViewerStateResponse``: 2 active_store_id, 3 recordings (1 store_id), 5 views (1 id, 2 class, 3 name, 4 origin,
    5 visible, 6 reports: 1 severity, 2 summary), 6 viewer_version, 7 loading (1 source)."""
    st = {"active_store_id": None, "recordings": [], "views": [], "viewer_version": None, "loading": []}
    for number, value in fields(bytes(raw)):
        if number == 2:
            st["active_store_id"] = value.decode()
        elif number == 3:
            st["recordings"].append(dict(fields(value)).get(1, b"").decode())
        elif number == 5:
            view = {"reports": []}
            for k, x in fields(value):
                if k in (1, 2, 3, 4):
                    view[{1: "id", 2: "class", 3: "name", 4: "origin"}[k]] = x.decode()
                elif k == 5:
                    view["visible"] = bool(x)
                elif k == 6:
                    view["reports"].append({kk: (xx.decode() if isinstance(xx, bytes) else xx) for kk, xx in fields(x)})
            st["views"].append(view)
        elif number == 6:
            st["viewer_version"] = value.decode()
        elif number == 7:
            st["loading"].append(dict(fields(value)).get(1, b"").decode())
    return st


def blueprint_json(raw) -> dict:
    """The ``get_blueprint`` answer: field 12 (GetBlueprintResponse) -> 2 (json)."""
    answer = dict(fields(bytes(raw)))[12]
    return json.loads(dict(fields(answer))[2].decode())
