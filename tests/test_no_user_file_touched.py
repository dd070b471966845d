"""No user file is ever changed (issue 26, item 3): every command that writes refuses, before any work, a folder holding
files it did not write, or an existing output file without ``--force``; what cubecal writes is listed in the folder's
``cubecal-manifest.json`` with its sha256.

Each refusal is checked against the sha256 of every file in the folder before and after (hashed here with hashlib),
with and without ``--force``. The refusals happen before any twin work, so these run in milliseconds; the success
paths use ``cubecal calibrate`` on ``assets/examples`` (about a second a run), a sweep whose trials are made up (the
manifest is under test, not the twin), and the output API itself. The existing twin runs of ``cubecal demo``
(test_cli_polish) and ``cubecal study robot-repeatability`` (test_studies) check their folders' manifests too.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

import calib
from calib import InputError, append_output, check_output_folder, output_folder, recording_into, replace_output, write_json, write_text
from sim.cli import main

from _manifest import MANIFEST, assert_manifest_lists_every_file, hashes, sha256_of

EXAMPLES = Path(__file__).resolve().parents[1] / "assets" / "examples"
EXIT_REFUSED = 2


def user_folder(tmp_path: Path, *names: str) -> Path:
    """A folder of the user's: files of the given names (outputs' names among them), and one in a subfolder."""
    folder = tmp_path / "mine"
    (folder / "notes").mkdir(parents=True)
    for name in names:
        (folder / name).write_text(f"the user's {name}\n")
    (folder / "notes" / "cell.txt").write_text("the user's notes\n")
    return folder


def run(capfd, *argv: str | Path) -> tuple[int, str]:
    code = main([str(a) for a in argv])
    return code, capfd.readouterr().err


def assert_refused(code: int, err: str, *, names: list[str], command: str, folder: Path) -> str:
    """Exit 2 and one line naming ``names``; the message, the folder's path aside, fits 200 characters."""
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == EXIT_REFUSED, err
    assert len(lines) == 1 and lines[0].startswith(f"cubecal {command}: error: "), err
    assert len(lines[0].removeprefix(f"cubecal {command}: error: ").replace(str(folder), "DIR")) <= 200, lines[0]
    for name in names:
        assert name in lines[0], (name, lines[0])
    return lines[0]


# ----------------------------------------------------------------- folder commands: refused before any work, --force or not

FOLDER_COMMANDS = {  # command line (the folder last), an output's name to plant, the message's command
    "demo": (["demo", "--out"], "report.json", "demo"),
    "demo (matrix)": (["demo", "--out"], "base_from_camera.txt", "demo"),
    "make-examples": (["make-examples", "--out"], "points.txt", "make-examples"),
    "study robot-repeatability": (["study", "robot-repeatability", "--out"], "robot_repeatability.csv", "study"),
    "study trust": (["study", "trust", "--out"], "trust.jsonl", "study"),
    "study all": (["study", "all", "--out"], "compare_cameras.md", "study"),
    "sweep": (["sweep", "--trials", "1", "--out"], "trials.jsonl", "sweep"),
}


@pytest.mark.parametrize("case", sorted(FOLDER_COMMANDS))
@pytest.mark.parametrize("force", [False, True], ids=["plain", "force"])
def test_a_folder_command_refuses_a_folder_of_user_files_and_leaves_every_byte(case: str, force: bool, tmp_path: Path, capfd) -> None:
    argv, output_name, command = FOLDER_COMMANDS[case]
    folder = user_folder(tmp_path, output_name, "calibration.txt")
    before = hashes(folder)
    force_flag = ["--force"] if force and command != "study" else []  # (a study has no --force)

    code, err = run(capfd, *argv, folder, *force_flag)

    message = assert_refused(code, err, names=[output_name, "calibration.txt"], command=command, folder=folder)
    assert "3 files cubecal did not write" in message  # notes/cell.txt too: the subfolders count
    assert hashes(folder) == before
    assert not (folder / MANIFEST).exists()


def test_an_output_from_before_the_manifests_is_the_users_and_the_message_says_how_to_go_on(tmp_path: Path, capfd) -> None:
    folder = user_folder(tmp_path, "report.json", "points.txt", "cloud.ply")
    before = hashes(folder)

    code, err = run(capfd, "demo", "--out", folder, "--force")

    message = assert_refused(code, err, names=["cloud.ply", "notes/cell.txt"], command="demo", folder=folder)
    assert "move them away or choose another --out" in message and "outputs of cubecal before it kept manifests count as yours" in message
    assert hashes(folder) == before


def test_a_listed_file_changed_since_counts_as_the_users(tmp_path: Path) -> None:
    folder = tmp_path / "out"
    with output_folder(folder, command="cubecal demo"):
        folder.mkdir()
        write_text(folder / "report.json", "{}\n")
    check_output_folder(folder, command="cubecal demo")  # cubecal's own: fine
    (folder / "report.json").write_text('{"edited": true}\n')
    before = hashes(folder)
    with pytest.raises(InputError, match=r"holds 1 file cubecal did not write: report\.json \(changed since cubecal wrote it\)"):
        check_output_folder(folder, command="cubecal demo", force=True)
    assert hashes(folder) == before


def test_a_file_named_like_the_manifest_that_cubecal_did_not_write_is_the_users(tmp_path: Path, capfd) -> None:
    folder = tmp_path / "out"
    folder.mkdir()
    (folder / MANIFEST).write_text('{"files": {"x.txt": "mine"}}\n')
    before = hashes(folder)

    code, err = run(capfd, "sweep", "--out", folder, "--force")

    assert_refused(code, err, names=[MANIFEST], command="sweep", folder=folder)
    assert "is not a cubecal manifest" in err
    assert hashes(folder) == before


def test_the_demo_replaces_another_commands_files_only_with_force(tmp_path: Path, capfd) -> None:
    folder = tmp_path / "cell"
    with output_folder(folder, command="cubecal calibrate"):
        folder.mkdir()
        write_text(folder / "base_from_camera.txt", "# cubecal's matrix\n")
    before = hashes(folder)

    code, err = run(capfd, "demo", "--out", folder)

    message = assert_refused(code, err, names=["base_from_camera.txt"], command="demo", folder=folder)
    assert "written by cubecal calibrate; pass --force to replace them" in message
    assert hashes(folder) == before
    check_output_folder(folder, command="cubecal demo", force=True, writes=("base_from_camera.txt",))  # --force: the demo would run


def test_make_examples_replaces_its_own_files_only_with_force(tmp_path: Path) -> None:
    folder = tmp_path / "ex"
    with output_folder(folder, command="cubecal make-examples"):
        folder.mkdir()
        write_text(folder / "points.txt", "1 2 3\n")
    with pytest.raises(InputError, match=r"already holds points\.txt, written by cubecal make-examples; pass --force"):
        check_output_folder(folder, command="cubecal make-examples", writes=("points.txt",), own_need_force=True)
    check_output_folder(folder, command="cubecal make-examples", force=True, writes=("points.txt",), own_need_force=True)


def test_missing_and_empty_folders_are_fine_and_a_file_is_not_a_folder(tmp_path: Path) -> None:
    check_output_folder(tmp_path / "new", command="cubecal demo")
    (tmp_path / "empty").mkdir()
    check_output_folder(tmp_path / "empty", command="cubecal demo")
    (tmp_path / "f").write_text("x")
    with pytest.raises(InputError, match="exists and is not a folder"):
        check_output_folder(tmp_path / "f", command="cubecal demo")


# ----------------------------------------------------------------- single output files


def _single_output_cases(folder: Path) -> dict[str, tuple[list, Path, str]]:
    """command line, the user's file it would replace, the message's command."""
    m = folder / "m.txt"
    points, cloud = EXAMPLES / "points.txt", EXAMPLES / "cloud_mm.ply"
    calibrate = ["calibrate", "--points", points, "--cloud", cloud]
    return {
        "calibrate --out": (calibrate + ["--out", folder / "base_from_camera.txt"], folder / "base_from_camera.txt", "calibrate"),
        "calibrate --report": (calibrate + ["--out", folder / "new.txt", "--report", folder / "report.json"], folder / "report.json", "calibrate"),
        "calibrate --format": (calibrate + ["--out", folder / "new.txt", "--format", "yaml"], folder / "new.yaml", "calibrate"),
        "calibrate --mount-out": (calibrate + ["--robot", "lrmate200id", "--joints", EXAMPLES / "joints.txt", "--out", folder / "new.txt",
                                               "--mount-out", folder / "mount.txt"], folder / "mount.txt", "calibrate"),
        "verify --report": (["verify", "--matrix", m, "--points", points, "--cloud", cloud, "--report", folder / "report.json"], folder / "report.json", "verify"),
        "camera-pose --out": (["camera-pose", "--mount", m, "--robot", "lrmate200id", "--joints=0,0,0,0,0,0", "--out", folder / "pose.txt"], folder / "pose.txt", "camera-pose"),
        "camera-pose --report": (["camera-pose", "--mount", m, "--robot", "lrmate200id", "--joints=0,0,0,0,0,0", "--report", folder / "pose.json"],
                                 folder / "pose.json", "camera-pose"),
        "transform": (["transform", "--matrix", m, cloud, folder / "cloud_base.ply"], folder / "cloud_base.ply", "transform"),
        "capture --out": (["capture", "--camera", "kinect360", "--no-fusion", "--out", folder / "c.ply"], folder / "c.ply", "capture"),
        "capture --truth-out": (["capture", "--camera", "kinect360", "--no-fusion", "--out", folder / "new.ply", "--truth-out", folder / "truth.json"],
                                folder / "truth.json", "capture"),
        "target --figure": (["target", "--figure", folder / "target.png"], folder / "target.png", "target"),
        "target --design": (["target", "--design", "podium", "--out", folder / "design.json"], folder / "design.json", "target"),
    }


@pytest.mark.parametrize("case", sorted(_single_output_cases(Path("."))))
def test_an_existing_output_file_is_refused_without_force_saying_cubecal_did_not_write_it(case: str, tmp_path: Path, capfd) -> None:
    folder = tmp_path / "cell"
    folder.mkdir()
    argv, user_file, command = _single_output_cases(folder)[case]
    user_file.write_text("the user's file\n")
    (folder / "m.txt").write_text("1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n")
    before = hashes(folder)

    code, err = run(capfd, *argv)

    message = assert_refused(code, err, names=[user_file.name], command=command, folder=folder)
    assert "already exists; pass --force to replace it (cubecal did not write it)" in message
    assert hashes(folder) == before


def test_calibrate_records_its_outputs_replaces_them_with_force_and_refuses_an_edited_one(tmp_path: Path, capfd) -> None:
    cell = tmp_path / "cell"
    cell.mkdir()
    shutil.copy(EXAMPLES / "points.txt", cell / "points.txt")  # the user's files, beside the outputs
    (cell / "notes.txt").write_text("the user's notes\n")
    users = {n: sha256_of(cell / n) for n in ("points.txt", "notes.txt")}
    argv = ["calibrate", "--points", cell / "points.txt", "--cloud", EXAMPLES / "cloud_mm.ply", "--out", cell / "base_from_camera.txt",
            "--report", cell / "report.json", "--format", "json"]
    outputs = {"base_from_camera.txt", "report.json", "base_from_camera.json"}

    assert run(capfd, *argv)[0] == 0
    doc = json.loads((cell / MANIFEST).read_text())
    assert set(doc["files"]) == outputs  # the user's files are not listed
    for name, entry in doc["files"].items():
        assert entry["sha256"] == sha256_of(cell / name) and entry["command"] == "cubecal calibrate" and "previous_sha256" not in entry
    assert calib.file_owner(cell / "report.json") == "cubecal calibrate" and calib.file_owner(cell / "points.txt") is None

    before = hashes(cell)
    code, err = run(capfd, *argv)  # again, without --force: refused, naming who wrote it
    assert "already exists; pass --force to replace it (written by cubecal calibrate)" in assert_refused(code, err, names=["base_from_camera.txt"], command="calibrate", folder=cell)
    assert hashes(cell) == before

    assert run(capfd, *argv, "--force")[0] == 0  # --force replaces cubecal's own outputs
    doc = json.loads((cell / MANIFEST).read_text())
    assert set(doc["files"]) == outputs
    assert all(e["sha256"] == sha256_of(cell / n) and "previous_sha256" not in e for n, e in doc["files"].items())
    assert {n: sha256_of(cell / n) for n in users} == users

    (cell / "report.json").write_text('{"edited by": "the user"}\n')
    before = hashes(cell)
    code, err = run(capfd, *argv[:5], "--out", cell / "new.txt", "--report", cell / "report.json")
    assert "(changed since cubecal wrote it)" in assert_refused(code, err, names=["report.json"], command="calibrate", folder=cell)
    assert hashes(cell) == before

    code, err = run(capfd, "demo", "--out", cell, "--force")  # a folder command: the user's files, and the edited report, stop it
    assert_refused(code, err, names=["notes.txt", "points.txt", "report.json"], command="demo", folder=cell)
    assert hashes(cell) == before


# ----------------------------------------------------------------- the output API


def test_every_write_in_an_output_folder_is_listed_with_its_hash(tmp_path: Path) -> None:
    out = tmp_path / "out"
    with output_folder(out, command="cubecal study x"):
        (out / "sub").mkdir(parents=True)
        write_json(out / "summary.json", {"a": 1})
        calib.write_points(out / "sub" / "points.txt", np.eye(3))
        calib.atomic_write(out / "table.npy", lambda tmp: np.save(tmp, np.arange(4)))
        append_output(out / "rows.jsonl", '{"trial": 0}\n')
        append_output(out / "rows.jsonl", '{"trial": 1}\n')
        staging = out / ".staging"
        staging.mkdir()
        (staging / "big.bin").write_bytes(b"\0" * 1000)  # staged (a recorder writing its own file), then moved into place
        replace_output(staging / "big.bin", out / "big.bin")
        staging.rmdir()
    entries = assert_manifest_lists_every_file(out, command="cubecal study x")
    assert entries["rows.jsonl"]["log"] is True
    assert (out / "rows.jsonl").read_text() == '{"trial": 0}\n{"trial": 1}\n'
    with output_folder(out, command="cubecal study x"):  # a second run replaces its own files and appends to its log
        write_json(out / "summary.json", {"a": 2})
        append_output(out / "rows.jsonl", '{"trial": 2}\n')
    assert_manifest_lists_every_file(out, command="cubecal study x")


def test_a_crash_between_the_manifest_and_the_rename_leaves_the_old_file_cubecals(tmp_path: Path, monkeypatch) -> None:
    import os

    out = tmp_path / "out"
    with output_folder(out, command="cubecal demo"):
        out.mkdir()
        write_text(out / "a.txt", "one\n")
    real_replace = os.replace

    def crash_on_a(src, dst):
        if Path(dst).name == "a.txt":
            raise OSError("power cut")
        real_replace(src, dst)

    monkeypatch.setattr(os, "replace", crash_on_a)
    with pytest.raises(OSError, match="power cut"), output_folder(out, command="cubecal demo"):
        write_text(out / "a.txt", "two\n")
    monkeypatch.undo()
    assert (out / "a.txt").read_text() == "one\n"
    entry = json.loads((out / MANIFEST).read_text())["files"]["a.txt"]
    assert entry["previous_sha256"] == sha256_of(out / "a.txt")  # the new content's entry was written first, the old one kept
    check_output_folder(out, command="cubecal demo")  # so the file is still cubecal's
    assert sorted(p.name for p in out.iterdir()) == sorted([MANIFEST, "a.txt"])  # no temporary file left


def test_an_interrupted_append_leaves_the_log_cubecals_but_an_edit_does_not(tmp_path: Path) -> None:
    out = tmp_path / "out"
    with output_folder(out, command="cubecal sweep"):
        out.mkdir()
        append_output(out / "trials.jsonl", '{"trial": 0}\n')
    with open(out / "trials.jsonl", "a") as fh:  # an append the manifest never heard of (cut by an interruption)
        fh.write('{"tri')
    check_output_folder(out, command="cubecal sweep")
    with output_folder(out, command="cubecal sweep"):  # the resumed run appends after it and lists it all
        append_output(out / "trials.jsonl", '\n{"trial": 1}\n')
    assert_manifest_lists_every_file(out, command="cubecal sweep")
    (out / "trials.jsonl").write_text('{"trial": 9}\n' + (out / "trials.jsonl").read_text()[13:])
    with pytest.raises(InputError, match=r"trials\.jsonl \(changed since cubecal wrote it\)"):
        check_output_folder(out, command="cubecal sweep", force=True)


def test_a_writer_that_bypasses_atomic_write_is_a_bug(tmp_path: Path) -> None:
    out = tmp_path / "out"
    with pytest.raises(RuntimeError, match=r"stray\.png written without calib\.atomic_write"), output_folder(out, command="cubecal study x"):
        out.mkdir()
        (out / "stray.png").write_bytes(b"png")


def test_a_cache_folder_keeps_its_own_manifest(tmp_path: Path) -> None:
    out = tmp_path / "sweep"
    with output_folder(out, command="cubecal sweep"):
        (out / "capture-cache").mkdir(parents=True)
        write_json(out / "sweep.json", {})
        with recording_into(out / "capture-cache", command="cubecal capture cache"):  # as a worker process writes it
            calib.atomic_write(out / "capture-cache" / "capture-1.pkl", lambda tmp: tmp.write_bytes(b"pickle"))
    assert set(json.loads((out / MANIFEST).read_text())["files"]) == {"sweep.json"}
    assert_manifest_lists_every_file(out / "capture-cache", command="cubecal capture cache")
    check_output_folder(out, command="cubecal sweep")
    (out / "capture-cache" / "capture-2.pkl").write_bytes(b"the user's pickle")
    with pytest.raises(InputError, match=r"capture-cache/capture-2\.pkl"):
        check_output_folder(out, command="cubecal sweep", force=True)


def test_a_sweep_lists_what_it_wrote_resumes_and_refuses_a_user_file(tmp_path: Path, capfd, monkeypatch) -> None:
    """``cubecal sweep`` with made-up trials (its executor replaced): every file it writes is listed; run again, it resumes."""
    import sim.sweeps.sweep as sweep_module
    from sim.sweeps.trial import trial_key

    ran = []

    def fake_trials(specs, **_):
        for s in specs:
            ran.append(s["trial"])
            e = 0.1 + 0.01 * s["trial"]
            yield {**s["cell"], "trial": s["trial"], "seed": s["seed"], "vertex_ids": "all", "status": "ok", "rotation_error_deg": e / 10,
                   "translation_error_mm": e * 4, "work_volume_rms_mm": e, "work_volume_max_mm": 2 * e, "target_max_mm": e,
                   "error_at_working_point_mm": e, "residual_rms_mm": e, "residual_max_mm": e, "predicted_sigma_mm": e, "predicted_bound95_mm": 3 * e,
                   "predicted_rotation_sigma_deg": e / 10, "within_bound95": True, "verdict": "ok", "vertices_used": 15, "excluded": "", "wall_s": 1.0,
                   "_key": trial_key(s["cell"], s["trial"])}

    monkeypatch.setattr(sweep_module, "executor_map", fake_trials)
    out = tmp_path / "sweep"
    argv = ["sweep", "--touch-sigma-mm", "0,0.1", "--trials", "2", "--csv", "--out", out]
    assert run(capfd, *argv)[0] == 0
    entries = assert_manifest_lists_every_file(out, command="cubecal sweep")
    assert {"trials.jsonl", "trials.csv", "sweep.json", "summary.json", "summary.md", "sweep_touch_sigma_mm.png"} == set(entries)
    assert len(ran) == 4
    assert run(capfd, *argv)[0] == 0  # resumed: nothing to run, its own files rewritten
    assert len(ran) == 4
    assert_manifest_lists_every_file(out, command="cubecal sweep")
    (out / "my_plot.png").write_bytes(b"the user's figure")
    before = hashes(out)
    code, err = run(capfd, *argv, "--force")
    assert_refused(code, err, names=["my_plot.png"], command="sweep", folder=out)
    assert hashes(out) == before
