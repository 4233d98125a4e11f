"""Follow-up between two visits on the virtual rig: known changes recovered."""

from __future__ import annotations

import json

import numpy as np
import pytest

from bctscan.assess import MeshQuery, detect_landmarks
from bctscan.assess._followup import followup
from bctscan.cli import main
from bctscan.report import export_mesh
from bctscan.sim import DefectParams, named_scene
from tests.virtual_torso import camera_torso

RES = {"n_around": 340, "n_rows": 190}
BASE = named_scene("default")
POSE = {"pose_yaw_deg": 2.0, "pose_offset_mm": (8.0, -5.0, 12.0)}  # the patient stands differently


def _cfg(depth=8.0, left_scale=1.0, pose=None):
    mp = BASE.mannequin.model_copy(
        update={
            "defect": DefectParams(side="left", depth_mm=depth, radius_mm=28.0),
            "left": BASE.mannequin.left.model_copy(
                update={"projection_mm": BASE.mannequin.left.projection_mm * left_scale}
            ),
        }
    )
    return BASE.model_copy(update={"mannequin": mp, **(pose or {})})


@pytest.fixture(scope="module")
def visit1():
    v, f, _, m = camera_torso(_cfg(), **RES)
    return v, f, m, detect_landmarks(v, f)


def _run(visit1, cfg):
    v1, f1, m1, lm1 = visit1
    v2, f2, _, m2 = camera_torso(cfg, **RES)
    r = followup(
        v1,
        f1,
        v2,
        f2,
        landmarks_previous=lm1,
        landmarks_current=detect_landmarks(v2, f2),
        treated="left",
    )
    return r, (m2.trimesh().volume - m1.trimesh().volume) / 1000.0, (v2, f2, m2)


def test_unchanged_torso_moved_is_within_measurement_error(visit1):
    r, true_ml, _ = _run(visit1, _cfg(pose=POSE))
    assert true_ml == 0.0 and r.stable_rms_mm < 0.1
    for s in ("left", "right"):
        c = r.sides[s]
        assert (
            abs(c.volume_change_percent) < 0.5 and c.volume_within_error and c.surface_within_error
        )
    assert "within measurement error" in r.format()


def test_defect_deepened_by_5mm(visit1):
    r, true_ml, (v2, f2, m2) = _run(visit1, _cfg(depth=13.0, pose=POSE))
    left, right = r.sides["left"], r.sides["right"]
    # the dent's centre moves 5 mm along the generator's growth direction
    assert left.most_inward_mm == pytest.approx(-5.0, abs=1.0)
    # and exactly as far as the true surfaces are apart there (registration error < 0.3 mm)
    v1, f1, _, _ = visit1
    centre = np.argmin(r.signed[np.isfinite(r.signed)])
    idx = np.flatnonzero(np.isfinite(r.signed))[centre]
    v2c, _, _, _ = camera_torso(_cfg(depth=13.0), **RES)  # visit 2 placed like visit 1: exact truth
    true_perp = MeshQuery(v1, f1).closest(v2c[idx][None]).distance[0]
    assert abs(-left.most_inward_mm - true_perp) < 0.3
    assert left.volume_change_ml == pytest.approx(true_ml, abs=0.02 * left.volume_previous_ml)
    assert left.volume_change_ml == pytest.approx(true_ml, rel=0.05)
    assert (
        not left.surface_within_error and right.surface_within_error and right.volume_within_error
    )


def test_breast_volume_up_5_percent(visit1):
    r, true_ml, _ = _run(visit1, _cfg(left_scale=1.05, pose=POSE))
    left = r.sides["left"]
    assert true_ml > 25.0
    # within 2 % of the breast's volume (the target); the front height field also counts the
    # space under the lower pole, which grows with the breast: +34.5 ml here against +30.3 ml
    # of skin-enclosed volume (on reconstructions, which see no underside, +31.0 ml)
    assert left.volume_change_ml == pytest.approx(true_ml, abs=0.02 * left.volume_previous_ml)
    assert true_ml < left.volume_change_ml < 1.2 * true_ml
    assert not left.volume_within_error and r.sides["right"].volume_within_error


def test_followup_cli(visit1, tmp_path, capsys):
    v1, f1, _, _ = visit1
    v2, f2, _, _ = camera_torso(_cfg(depth=13.0, pose=POSE), **RES)
    a, b = tmp_path / "v1.ply", tmp_path / "v2.ply"
    export_mesh(a, v1, f1)
    export_mesh(b, v2, f2)
    assert (
        main(
            [
                "followup",
                str(a),
                str(b),
                "--treated",
                "left",
                "--json",
                "--plots",
                str(tmp_path / "p"),
            ]
        )
        == 0
    )
    out = json.loads(capsys.readouterr().out)
    assert out["left"]["distance_mm"]["most_inward"] == pytest.approx(-5.0, abs=1.0)
    assert out["right"]["volume_verdict"] == "within measurement error" and out["treated"] == "left"
    png = (tmp_path / "p" / "change_map.png").read_bytes()
    assert png.startswith(b"\x89PNG") and len(png) > 5000
    assert main(["followup", str(a), str(tmp_path / "none.ply")]) != 0
    assert "does not exist" in capsys.readouterr().err
