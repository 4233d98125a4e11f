"""Offline reprocessing: every capture under a folder, results keyed, history never overwritten."""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from bctscan.batch import find_jobs, read_result, result_key, run_dask, run_local
from bctscan.batch._jobs import RESULT_SCHEMA_VERSION
from bctscan.cli import main
from bctscan.errors import InputError


@pytest.fixture
def study_dir(tmp_path, sim_small):
    """Two visits' capture folders (copies of the small virtual capture) and one damaged one."""
    root = tmp_path / "study"
    for name in ("BCT-001-preop", "BCT-001-followup"):
        shutil.copytree(sim_small, root / name, ignore=shutil.ignore_patterns("calib", "truth"))
    return root


@pytest.fixture
def calib_file(tmp_path, calib_small):
    path = tmp_path / "calib.json"
    calib_small.save(path)
    return path


def test_batch_reconstructs_every_capture_and_reuses_results(
    study_dir, calib_file, tmp_path, capsys
):
    out = tmp_path / "results"
    assert main(["batch", str(study_dir), "--calibration", str(calib_file), "-o", str(out)]) == 0
    meshes = sorted(out.glob("*/*/mesh.ply"))
    assert [m.parents[1].name for m in meshes] == ["BCT-001-followup", "BCT-001-preop"]
    info = json.loads((meshes[0].parent / "result.json").read_text())
    assert info["points"] > 10_000 and info["bctscan_version"]
    assert info["schema_version"] == RESULT_SCHEMA_VERSION
    # the app's surface check: these copies have a side photograph but no truth and no
    # calibrated side camera, so the check says why there is no contour error
    no_contour = "The side camera is not calibrated, so no contour error for this scan."
    assert info["check"] == {"metrics": {}, "summary": "", "note": no_contour}
    first = capsys.readouterr().out
    assert first.count("ok ") == 2 and first.count(no_contour) == 2
    # a second run finds the same keys and reuses them instead of recomputing
    assert main(["batch", str(study_dir), "--calibration", str(calib_file), "-o", str(out)]) == 0
    assert capsys.readouterr().out.count("reused") == 2


def test_new_params_add_a_result_beside_the_old_one(study_dir, calib_file, tmp_path):
    out = tmp_path / "results"
    jobs = find_jobs(study_dir, calib_file)
    run_local(jobs[:1], str(out))
    params = tmp_path / "params.json"
    from bctscan.recon import ReconstructionParams

    changed = ReconstructionParams().model_dump(mode="json")
    changed["mesh_row_step"] = changed["mesh_row_step"] + 1  # any change of params changes the key
    params.write_text(json.dumps(changed))
    jobs2 = find_jobs(study_dir, calib_file, params)
    assert result_key(jobs2[0]) != result_key(jobs[0])
    run_local(jobs2[:1], str(out))
    assert len(list((out / jobs[0].name).glob("*/result.json"))) == 2


def test_a_damaged_capture_fails_alone_with_a_reason(study_dir, calib_file, tmp_path, capsys):
    bad = study_dir / "BCT-002-damaged"
    shutil.copytree(study_dir / "BCT-001-preop", bad)
    left = bad / "left.jpg"
    left.chmod(0o644)
    left.write_bytes(left.read_bytes()[:5000])  # truncated, as after a failed card copy
    out = tmp_path / "results"
    assert main(["batch", str(study_dir), "--calibration", str(calib_file), "-o", str(out)]) == 1
    text = capsys.readouterr().out
    assert "FAIL  BCT-002-damaged" in text and "truncated" in text
    assert text.count("ok ") == 2
    assert not list((out / "BCT-002-damaged").glob("*/result.json"))


def test_a_result_of_a_newer_schema_is_refused_not_reused_or_overwritten(
    study_dir, calib_file, tmp_path, capsys
):
    out = tmp_path / "results"
    jobs = find_jobs(study_dir, calib_file)[:1]
    (first,) = run_local(jobs, str(out))
    done = tmp_path / "results" / jobs[0].name / first.key / "result.json"
    doc = read_result(done)
    done.chmod(0o644)
    done.write_text(json.dumps({**doc, "schema_version": RESULT_SCHEMA_VERSION + 1}))
    before = done.read_bytes()
    (again,) = run_local(jobs, str(out))
    assert not again.ok and not again.skipped
    assert f"batch result {done} has schema version {RESULT_SCHEMA_VERSION + 1}" in again.message
    assert "update bctscan" in again.message
    assert done.read_bytes() == before
    done.write_text("{not json")
    (damaged,) = run_local(jobs, str(out))
    assert not damaged.ok and "is not JSON; delete its folder" in damaged.message
    with pytest.raises(InputError, match="is not JSON"):
        read_result(done)


@pytest.mark.slow
def test_batch_checks_a_virtual_capture_against_its_truth_as_the_app_does(
    sim_small, calib_file, tmp_path
):
    import trimesh

    from bctscan.assess import check_surface
    from bctscan.sim import load_truth

    root = tmp_path / "study"
    shutil.copytree(sim_small, root / "virtual", ignore=shutil.ignore_patterns("calib"))
    (res,) = run_local(find_jobs(root, calib_file), str(tmp_path / "results"))
    assert res.ok, res.message
    check = read_result(Path(res.output) / "result.json")["check"]
    assert check["summary"].startswith("Against the true surface: mean ")
    assert check["summary"] in res.note and check["note"] == ""
    assert set(check["metrics"]) == {"accuracy", "contour"}
    # the numbers the app's check gives the same surface (read back from the PLY: float32)
    mesh = trimesh.load(Path(res.output) / "mesh.ply", process=False)
    app = check_surface(
        np.asarray(mesh.vertices, np.float64),
        np.asarray(mesh.faces),
        truth=load_truth(sim_small),
        side_image=root / "virtual" / "side.jpg",
    )
    for part in ("accuracy", "contour"):
        for k in ("mean", "max_roi"):
            assert check["metrics"][part][k] == pytest.approx(app.metrics[part][k], abs=0.05)
    assert check["metrics"]["accuracy"]["mean"] < 1.0  # mm


def test_a_damaged_truth_is_left_out_of_the_check_as_in_the_app(tmp_path, caplog):
    from bctscan.batch import check_capture_surface

    (tmp_path / "truth").mkdir()
    (tmp_path / "truth" / "truth.npz").write_bytes(b"not a zip file")
    v = np.array([[0.0, 0, 1000], [10, 0, 1000], [0, 10, 1000]])
    check = check_capture_surface(v, np.array([[0, 1, 2]]), tmp_path)
    assert check == {
        "metrics": {},
        "summary": "",
        "note": "No side view or reference for this scan, so no contour error.",
    }
    assert "could not read the ground truth" in caplog.text


def test_batch_on_a_folder_without_captures_is_a_clear_error(tmp_path, calib_file, capsys):
    (tmp_path / "empty").mkdir()
    assert (
        main(
            [
                "batch",
                str(tmp_path / "empty"),
                "--calibration",
                str(calib_file),
                "-o",
                str(tmp_path / "o"),
            ]
        )
        == 3
    )
    assert "no capture folders" in capsys.readouterr().err


@pytest.mark.slow
def test_dask_local_cluster_gives_the_same_result(study_dir, calib_file, tmp_path):
    jobs = find_jobs(study_dir, calib_file)[:1]
    local = run_local(jobs, str(tmp_path / "a"))
    distributed = run_dask(jobs, str(tmp_path / "b"), workers=1)
    assert distributed[0].ok and distributed[0].key == local[0].key
    assert distributed[0].points == local[0].points
