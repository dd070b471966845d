"""One writer per export format: the base- and mount-parented public names are thin over it.

Each format (tf2 JSON, easy_handeye YAML, URDF joint) has one builder and one writer that take the kind
(``base_from_camera``, valid at the capture pose, or ``mount_from_camera``, valid at every pose) and the frames.
Every public name must write the same bytes as the one writer called with that kind and those frames, and those
bytes must be the ones the two separate writers wrote before they were merged (SHA-256 of each file, pinned from
the code at 308f811, with the package version in ``written by`` replaced by ``V``). Each reader reads both kinds
back to ``ATOL_FILE``; the URDF origin is checked against scipy's fixed-axis (xyz) Euler angles. The generated
public names keep the signatures they had as hand-written functions (``SIGNATURES``, from f0b0766) and have a numpydoc
docstring that documents every parameter.
"""

from __future__ import annotations

import hashlib
import inspect
import json
import pathlib
import re

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import calib
from calib import exports
from calib.io import written_by

ATOL_FILE = 1e-12  # 4x4 entries recovered from a written file (translations printed to 1e-12 m, angles to 1e-15)


def transform() -> np.ndarray:
    """A fixed rigid transform (metres) with a rotation far from the identity and a sub-micrometre component."""
    t = np.eye(4)
    t[:3, :3] = Rotation.from_euler("xyz", [0.3, -1.1, 2.4]).as_matrix()
    t[:3, 3] = [0.123456789, -0.5, 1.25e-7]
    return t


B, M = exports.BASE_FROM_CAMERA, exports.MOUNT_FROM_CAMERA

#: (file name, public writer, its keywords, the one writer, its keywords, SHA-256 of the file before the merge)
CASES = [
    ("t1.json", calib.write_transform_json, {}, exports.write_export_json, {"kind": B, "parent_frame": "base"},
     "f2079535f93ace10ac594ba5d8617f62090064be1a4633719e231725e15bd7ba"),
    ("t2.json", calib.write_transform_json,
     {"parent_frame": "world", "child_frame": "cam_opt", "extra": {"a": 1}, "capture_pose_only": False, "program": "prog x"},
     exports.write_export_json,
     {"kind": B, "parent_frame": "world", "child_frame": "cam_opt", "extra": {"a": 1}, "capture_pose_only": False, "program": "prog x"},
     "d6aeff1e1c986c8532d90243ab3f99ef046b4e1cda229cba2e176ba82acc64a1"),
    ("m1.json", calib.write_mount_transform_json, {"mount_link": "link_3"},
     exports.write_export_json, {"kind": M, "parent_frame": "link_3"}, "554699beb2b46c929a23b123d3e09f1889fd9b7a1db631876edc2cd3f09368ce"),
    ("m2.json", calib.write_mount_transform_json,
     {"mount_link": "forearm_link", "child_frame": "cam/opt", "replaces_joint": "camera_mount-camera_optical",
      "extra": {"b": [1, 2]}, "program": "prog y"},
     exports.write_export_json,
     {"kind": M, "parent_frame": "forearm_link", "child_frame": "cam/opt", "replaces_joint": "camera_mount-camera_optical",
      "extra": {"b": [1, 2]}, "program": "prog y"}, "c066e456d782787e75675fa0bbe5ff8fe4b96f3fa7347abf687a1b2b26076e02"),
    ("e1.yaml", calib.write_easy_handeye_yaml, {}, exports.write_export_yaml, {"kind": B, "parent_frame": "base"}, "43c7492f1f14f2cf904e010682b546147037c9d6307a4b87af6b47d2c9f61c5c"),
    ("e2.yaml", calib.write_easy_handeye_yaml,
     {"parent_frame": "tool0", "child_frame": "cam", "eye_on_hand": True, "namespace": "ns/x", "capture_pose_only": False,
      "program": "p"},
     exports.write_export_yaml,
     {"kind": B, "parent_frame": "tool0", "child_frame": "cam", "eye_on_hand": True, "namespace": "ns/x",
      "capture_pose_only": False, "program": "p"}, "48e1de241d0d5c66a2a5f69b80f19f5571c4de3e6aec932ac19e2c2922fcb204"),
    ("e3.yaml", calib.write_easy_handeye_yaml, {"parent_frame": "world", "program": "p"},
     exports.write_export_yaml, {"kind": B, "parent_frame": "world", "program": "p"}, "3fc69847a29368391c902d3c5fe8b87456802177656f32887787535e79a7a97f"),
    ("me1.yaml", calib.write_mount_easy_handeye_yaml, {"mount_link": "link_3"},
     exports.write_export_yaml, {"kind": M, "parent_frame": "link_3"}, "33aae4499d2d83b14ff0c73f55181dfbec183340ff12609596da33df860c4a64"),
    ("me2.yaml", calib.write_mount_easy_handeye_yaml,
     {"mount_link": "forearm_link", "child_frame": "cam", "replaces_joint": "j_cam", "namespace": "calns", "program": "prog z",
      "note": "line one\nline two: joints read"},
     exports.write_export_yaml,
     {"kind": M, "parent_frame": "forearm_link", "child_frame": "cam", "replaces_joint": "j_cam", "namespace": "calns",
      "program": "prog z", "note": "line one\nline two: joints read"}, "0c2eb32860acffccd4b81bdfafdbcd221a9a4079db28a7df78183e593acdc207"),
    ("u1.urdf", calib.write_urdf_snippet, {}, exports.write_export_urdf, {"kind": B, "parent_frame": "base"}, "f420f48a3733174398a0d7ddb8c6ec9bb6e923966650d284b9746ff865aa886b"),
    ("u2.urdf", calib.write_urdf_snippet,
     {"parent_frame": "world", "child_frame": "cam", "joint_name": "jj", "capture_pose_only": False, "program": "p q"},
     exports.write_export_urdf,
     {"kind": B, "parent_frame": "world", "child_frame": "cam", "joint_name": "jj", "capture_pose_only": False,
      "program": "p q"}, "fa9eb69f927b4bc41579abb8f36f3fd8fb55715f64c6d9081ec6fab651ea079a"),
    ("mu1.urdf", calib.write_mount_urdf_snippet, {"mount_link": "link_3", "replaces_joint": "camera_mount-camera_optical"},
     exports.write_export_urdf, {"kind": M, "parent_frame": "link_3", "replaces_joint": "camera_mount-camera_optical"}, "25dee93b5ab5445bf78c1024be4c556c30822633d06027a876d45aedf6902917"),
    ("mu2.urdf", calib.write_mount_urdf_snippet,
     {"mount_link": "forearm_link", "child_frame": "cam", "replaces_joint": "jc", "program": "pp", "note": "n1\nn2"},
     exports.write_export_urdf,
     {"kind": M, "parent_frame": "forearm_link", "child_frame": "cam", "replaces_joint": "jc", "program": "pp",
      "note": "n1\nn2"}, "a988443a2f8f5f570e598d7e5049a96c17a17a7e0ca39df80800fee1314ed433"),
]


def normalised_sha256(data: bytes) -> str:
    """SHA-256 of a file's bytes with the package version in ``written by`` replaced by ``V``."""
    version_suffix = written_by("x")[len("x"):]  # ", cubecal 0.1.0"
    return hashlib.sha256(data.replace(version_suffix.encode(), b", cubecal V")).hexdigest()


@pytest.mark.parametrize("name, public, public_kw, one, one_kw, sha256", CASES, ids=[c[0] for c in CASES])
def test_public_names_write_the_one_writers_bytes(tmp_path: pathlib.Path, name, public, public_kw, one, one_kw, sha256) -> None:
    (tmp_path / "public").mkdir()
    (tmp_path / "one").mkdir()
    public(tmp_path / "public" / name, transform(), **public_kw)
    one(tmp_path / "one" / name, transform(), **one_kw)
    written = (tmp_path / "public" / name).read_bytes()
    assert written == (tmp_path / "one" / name).read_bytes()
    assert normalised_sha256(written) == sha256


def test_text_builders_are_the_one_builders() -> None:
    t = transform()
    assert calib.exports.transform_json_dict(t, parent_frame="w", program="x") == exports.export_json_dict(
        t, kind=B, parent_frame="w", program="x")
    assert calib.mount_transform_json_dict(t, mount_link="l3", replaces_joint="rj") == exports.export_json_dict(
        t, kind=M, parent_frame="l3", replaces_joint="rj")
    assert exports.easy_handeye_yaml(t, namespace="q") == exports.export_yaml_text(t, kind=B, parent_frame="base", namespace="q")
    assert calib.mount_easy_handeye_yaml(t, mount_link="l3", note="zz") == exports.export_yaml_text(
        t, kind=M, parent_frame="l3", note="zz")
    assert calib.urdf_origin_snippet(t, joint_name="k") == exports.export_urdf_text(t, kind=B, parent_frame="base", joint_name="k")
    assert calib.mount_urdf_joint_snippet(t, mount_link="l3", replaces_joint="r", note="nn") == exports.export_urdf_text(
        t, kind=M, parent_frame="l3", replaces_joint="r", note="nn")


def test_the_kinds_differ_where_they_should() -> None:
    t = transform()
    base = exports.export_json_dict(t, kind=B, parent_frame="link_3")
    mount = exports.export_json_dict(t, kind=M, parent_frame="link_3")
    assert (base["kind"], mount["kind"]) == (B, M)
    assert base["valid_at_capture_pose_only"] is True and "warning" in base
    assert mount["valid_at_capture_pose_only"] is False and mount["moves_with_joints"] is True and "warning" not in mount
    assert "eye_on_hand: true" in exports.export_yaml_text(t, kind=M, parent_frame="link_3")
    assert "eye_on_hand: false" in exports.export_yaml_text(t, kind=B, parent_frame="link_3")
    assert "VALID AT THE CAPTURE POSE ONLY" in exports.export_urdf_text(t, kind=B, parent_frame="link_3")
    assert "VALID AT THE CAPTURE POSE ONLY" not in exports.export_urdf_text(t, kind=M, parent_frame="link_3", replaces_joint="j")


@pytest.mark.parametrize("kind", [B, M])
def test_readers_read_back_both_kinds(tmp_path: pathlib.Path, kind: str) -> None:
    t = transform()
    frames = {"kind": kind, "parent_frame": "link_3", "child_frame": "cam"}
    exports.write_export_json(tmp_path / "c.json", t, **frames)
    exports.write_export_yaml(tmp_path / "c.yaml", t, **frames)
    exports.write_export_urdf(tmp_path / "c.urdf", t, **frames, replaces_joint="j" if kind == M else None)
    np.testing.assert_allclose(calib.read_transform_json(tmp_path / "c.json", **frames), t, rtol=0, atol=ATOL_FILE)
    np.testing.assert_allclose(calib.read_easy_handeye_yaml(tmp_path / "c.yaml", **frames), t, rtol=0, atol=ATOL_FILE)
    origin = re.search(r'<origin xyz="([^"]+)" rpy="([^"]+)"/>', (tmp_path / "c.urdf").read_text())
    from_urdf = np.eye(4)
    from_urdf[:3, :3] = Rotation.from_euler("xyz", [float(v) for v in origin.group(2).split()]).as_matrix()
    from_urdf[:3, 3] = [float(v) for v in origin.group(1).split()]
    np.testing.assert_allclose(from_urdf, t, rtol=0, atol=ATOL_FILE)
    other = M if kind == B else B
    with pytest.raises(calib.InputError, match=f"holds {kind}, but {other} was expected"):
        calib.read_transform_json(tmp_path / "c.json", kind=other)
    with pytest.raises(calib.InputError, match=f"holds {kind}, but {other} was expected"):
        calib.read_easy_handeye_yaml(tmp_path / "c.yaml", kind=other)
    assert json.loads((tmp_path / "c.json").read_text())["kind"] == kind


def test_one_writer_refuses_what_the_kind_forbids(tmp_path: pathlib.Path) -> None:
    t = transform()
    with pytest.raises(calib.InputError, match="kind 'camera_from_base': expected one of base_from_camera, mount_from_camera"):
        exports.write_export_json(tmp_path / "x.json", t, kind="camera_from_base", parent_frame="base")
    with pytest.raises(calib.InputError, match="mount_link 'cam' is the child_frame too"):
        exports.write_export_yaml(tmp_path / "x.yaml", t, kind=M, parent_frame="cam", child_frame="cam")
    with pytest.raises(calib.InputError, match="replaces_joint is missing"):
        exports.write_export_urdf(tmp_path / "x.urdf", t, kind=M, parent_frame="link_3")
    with pytest.raises(calib.InputError, match="a mount_from_camera joint is named as the joint it replaces"):
        exports.write_export_urdf(tmp_path / "x.urdf", t, kind=M, parent_frame="link_3", replaces_joint="j", joint_name="k")
    assert list(tmp_path.iterdir()) == []


#: Every export function's signature at f0b0766, before the public names were generated from the one builders and
#: writers (``str(inspect.signature(f))``); the order of keyword-only parameters is free, the rest must be the same.
SIGNATURES = {
    "export_json_dict": "(parent_from_child: 'np.ndarray', *, kind: 'str', parent_frame: 'str', child_frame: 'str' = 'camera_optical', capture_pose_only: 'bool' = True, replaces_joint: 'str | None' = None, program: 'str' = 'calib (Python)') -> 'dict'",
    "write_export_json": "(path: 'str | Path', parent_from_child: 'np.ndarray', *, kind: 'str', parent_frame: 'str', child_frame: 'str' = 'camera_optical', capture_pose_only: 'bool' = True, replaces_joint: 'str | None' = None, extra: 'dict | None' = None, program: 'str' = 'calib (Python)') -> 'None'",
    "export_yaml_text": "(parent_from_child: 'np.ndarray', *, kind: 'str', parent_frame: 'str', child_frame: 'str' = 'camera_optical', eye_on_hand: 'bool' = False, namespace: 'str | None' = None, capture_pose_only: 'bool' = True, replaces_joint: 'str | None' = None, program: 'str' = 'calib (Python)', note: 'str' = '') -> 'str'",
    "write_export_yaml": "(path: 'str | Path', parent_from_child: 'np.ndarray', *, kind: 'str', parent_frame: 'str', child_frame: 'str' = 'camera_optical', eye_on_hand: 'bool' = False, namespace: 'str | None' = None, capture_pose_only: 'bool' = True, replaces_joint: 'str | None' = None, program: 'str' = 'calib (Python)', note: 'str' = '') -> 'None'",
    "export_urdf_text": "(parent_from_child: 'np.ndarray', *, kind: 'str', parent_frame: 'str', child_frame: 'str' = 'camera_optical', joint_name: 'str | None' = None, capture_pose_only: 'bool' = True, replaces_joint: 'str | None' = None, program: 'str' = 'calib (Python)', note: 'str' = '') -> 'str'",
    "write_export_urdf": "(path: 'str | Path', parent_from_child: 'np.ndarray', *, kind: 'str', parent_frame: 'str', child_frame: 'str' = 'camera_optical', joint_name: 'str | None' = None, capture_pose_only: 'bool' = True, replaces_joint: 'str | None' = None, program: 'str' = 'calib (Python)', note: 'str' = '') -> 'None'",
    "transform_json_dict": "(base_from_camera: 'np.ndarray', *, parent_frame: 'str' = 'base', child_frame: 'str' = 'camera_optical', capture_pose_only: 'bool' = True, program: 'str' = 'calib (Python)') -> 'dict'",
    "write_transform_json": "(path: 'str | Path', base_from_camera: 'np.ndarray', *, parent_frame: 'str' = 'base', child_frame: 'str' = 'camera_optical', extra: 'dict | None' = None, capture_pose_only: 'bool' = True, program: 'str' = 'calib (Python)') -> 'None'",
    "mount_transform_json_dict": "(mount_from_camera: 'np.ndarray', *, mount_link: 'str', child_frame: 'str' = 'camera_optical', replaces_joint: 'str | None' = None, program: 'str' = 'calib (Python)') -> 'dict'",
    "write_mount_transform_json": "(path: 'str | Path', mount_from_camera: 'np.ndarray', *, mount_link: 'str', child_frame: 'str' = 'camera_optical', replaces_joint: 'str | None' = None, extra: 'dict | None' = None, program: 'str' = 'calib (Python)') -> 'None'",
    "easy_handeye_yaml": "(base_from_camera: 'np.ndarray', *, parent_frame: 'str' = 'base', child_frame: 'str' = 'camera_optical', eye_on_hand: 'bool' = False, namespace: 'str' = 'cubecal_eye_on_base', capture_pose_only: 'bool' = True, program: 'str' = 'calib (Python)') -> 'str'",
    "write_easy_handeye_yaml": "(path: 'str | Path', base_from_camera: 'np.ndarray', *, parent_frame: 'str' = 'base', child_frame: 'str' = 'camera_optical', eye_on_hand: 'bool' = False, namespace: 'str | None' = None, capture_pose_only: 'bool' = True, program: 'str' = 'calib (Python)') -> 'None'",
    "mount_easy_handeye_yaml": "(mount_from_camera: 'np.ndarray', *, mount_link: 'str', child_frame: 'str' = 'camera_optical', replaces_joint: 'str | None' = None, namespace: 'str' = 'cubecal_eye_on_mount', program: 'str' = 'calib (Python)', note: 'str' = '') -> 'str'",
    "write_mount_easy_handeye_yaml": "(path: 'str | Path', mount_from_camera: 'np.ndarray', *, mount_link: 'str', child_frame: 'str' = 'camera_optical', replaces_joint: 'str | None' = None, namespace: 'str | None' = None, program: 'str' = 'calib (Python)', note: 'str' = '') -> 'None'",
    "urdf_origin_snippet": "(base_from_camera: 'np.ndarray', *, parent_frame: 'str' = 'base', child_frame: 'str' = 'camera_optical', joint_name: 'str' = 'base_to_camera_optical', capture_pose_only: 'bool' = True, program: 'str' = 'calib (Python)') -> 'str'",
    "write_urdf_snippet": "(path: 'str | Path', base_from_camera: 'np.ndarray', *, parent_frame: 'str' = 'base', child_frame: 'str' = 'camera_optical', joint_name: 'str' = 'base_to_camera_optical', capture_pose_only: 'bool' = True, program: 'str' = 'calib (Python)') -> 'None'",
    "mount_urdf_joint_snippet": "(mount_from_camera: 'np.ndarray', *, mount_link: 'str', child_frame: 'str' = 'camera_optical', replaces_joint: 'str', program: 'str' = 'calib (Python)', note: 'str' = '') -> 'str'",
    "write_mount_urdf_snippet": "(path: 'str | Path', mount_from_camera: 'np.ndarray', *, mount_link: 'str', child_frame: 'str' = 'camera_optical', replaces_joint: 'str', program: 'str' = 'calib (Python)', note: 'str' = '') -> 'None'",
}


def signature_parts(text: str) -> tuple[list[str], set[str], str]:
    """(positional parameters in order, keyword-only parameters, return annotation) of a signature's text."""
    head, _, returns = text.rpartition(" -> ")
    parameters = head[1:-1].split(", ")
    star = parameters.index("*")
    return parameters[:star], set(parameters[star + 1:]), returns


@pytest.mark.parametrize("name", sorted(SIGNATURES))
def test_public_functions_keep_their_names_signatures_and_numpydoc(name: str) -> None:
    function = getattr(exports, name)
    signature = inspect.signature(function)
    assert signature_parts(str(signature)) == signature_parts(SIGNATURES[name])
    assert function.__name__ == function.__qualname__ == name and function.__module__.startswith("calib.exports.")
    doc = inspect.getdoc(function)
    sections = re.findall(r"^(\w+)\n-+$", doc, re.M)
    assert sections == (["Parameters", "Raises"] if name.startswith("write") else ["Parameters", "Returns", "Raises"])
    entries = re.findall(r"^(\w+) : (.+)$", doc.partition("Parameters\n----------\n")[2].partition("\n\n")[0], re.M)
    assert [n for n, _ in entries] == list(signature.parameters)  # every parameter, in order, once
    for parameter_name, type_text in entries:
        optional = signature.parameters[parameter_name].default is None
        assert type_text.endswith(", optional") == optional, (parameter_name, type_text)
    transform = next(n for n in signature.parameters if n.endswith("_from_camera") or n == "parent_from_child")
    body = doc.partition(f"\n{transform} : ")[2]
    assert body.startswith("(4, 4) float array\n") and "Translation in metres." in " ".join(body.partition("\n\n")[0].split())
    child = " ".join(doc.partition("\nchild_frame : ")[2].partition("\n\n")[0].split())
    assert "the camera optical frame (x right, y down, z forward)" in child
    raises = " ".join(doc.partition("Raises\n------\n")[2].split())  # the section, its lines joined
    assert raises.startswith("InputError ") and ("Nothing is written then." in raises) == name.startswith("write")


def test_wrong_calls_are_type_errors_that_name_the_function(tmp_path: pathlib.Path) -> None:
    t = transform()
    with pytest.raises(TypeError, match=r"^urdf_origin_snippet\(\): got an unexpected keyword argument 'mount_link'$"):
        calib.urdf_origin_snippet(t, mount_link="link_3")
    with pytest.raises(TypeError, match=r"^write_mount_urdf_snippet\(\): missing a required argument: 'replaces_joint'$"):
        calib.write_mount_urdf_snippet(tmp_path / "x.urdf", t, mount_link="link_3")
    with pytest.raises(TypeError, match=r"^write_export_yaml\(\): got an unexpected keyword argument 'joint_name'$"):
        exports.write_export_yaml(tmp_path / "x.yaml", t, kind=B, parent_frame="base", joint_name="j")
    with pytest.raises(TypeError, match=r"^mount_transform_json_dict\(\): too many positional arguments$"):
        calib.mount_transform_json_dict(t, "link_3")
    assert list(tmp_path.iterdir()) == []
