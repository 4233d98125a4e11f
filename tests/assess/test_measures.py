"""Breast volume, asymmetry, distances and pBRA on the virtual rig's torsos (exact truth)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from bctscan.assess import bra, detect_landmarks, measure_torso
from bctscan.cli import main
from bctscan.report import export_mesh
from bctscan.sim import DefectParams, named_scene
from tests.virtual_torso import camera_torso

RES = {"n_around": 340, "n_rows": 190}


def _cfg(defect=None, **pose):
    base = named_scene("default")
    if defect is not None:
        base = base.model_copy(
            update={"mannequin": base.mannequin.model_copy(update={"defect": defect})}
        )
    return base.model_copy(update=pose) if pose else base


@pytest.fixture(scope="module")
def plain():
    v, f, truth, m = camera_torso(_cfg(), **RES)
    return v, f, truth, m, measure_torso(v, f, detect_landmarks(v, f))


def test_lumpectomy_defect_volume_recovered(plain):
    """The same torso with a lumpectomy dent: the left breast loses the dent's volume."""
    v0, f0, _, m0, r0 = plain
    v1, f1, _, m1 = camera_torso(
        _cfg(DefectParams(side="left", depth_mm=8.0, radius_mm=28.0)), **RES
    )
    r1 = measure_torso(v1, f1, detect_landmarks(v1, f1))
    true_ml = (m0.trimesh().volume - m1.trimesh().volume) / 1000.0  # closed meshes: exact
    lost = r0.volume_ml["left"] - r1.volume_ml["left"]
    assert true_ml == pytest.approx(11.68, abs=0.05)
    assert lost == pytest.approx(true_ml, rel=0.10)
    assert abs(r1.volume_ml["right"] - r0.volume_ml["right"]) < 0.02 * r0.volume_ml["right"]
    assert r1.asymmetry_mean_mm > r0.asymmetry_mean_mm


def test_same_torso_moved_gives_the_same_volumes(plain):
    _, _, _, _, r0 = plain
    v, f, _, _ = camera_torso(_cfg(pose_yaw_deg=3.0, pose_offset_mm=(10.0, -6.0, 15.0)), **RES)
    r1 = measure_torso(v, f, detect_landmarks(v, f))
    for s in ("left", "right"):
        assert r1.volume_ml[s] == pytest.approx(r0.volume_ml[s], rel=0.02)
    assert r1.pbra == pytest.approx(r0.pbra, abs=1.5)


def test_distances_and_pbra_from_the_truth(plain):
    v, f, truth, _, r = plain
    d = r.distances_mm
    for s in ("left", "right"):
        want = np.linalg.norm(truth[f"nipple_{s}"] - truth["sternal_notch"])
        assert d["sternal_notch_to_nipple"][s] == pytest.approx(want, abs=8.0)
        assert d["nipple_to_fold"][s] == pytest.approx(
            np.linalg.norm(truth[f"nipple_{s}"] - truth[f"imf_{s}"]), abs=8.0
        )
        assert (
            85 < d["nipple_to_midline"][s] < 110
        )  # 86 mm nominal, plus the breast's outward growth
    # the default torso's right nipple is 2 mm further out and 3 mm lower (+ 2 mm more ptosis)
    assert 1.0 < r.bra_mm < 10.0 and r.pbra == pytest.approx(100 * r.bra_mm / 180, rel=0.4)
    # a breast raised by 20 mm gives BRA close to 20
    lm = r.landmarks
    raised = lm.with_overrides({"nipple_left": lm["nipple_left"] + 20.0 * lm.up_axis})
    b, pb, ref = bra(raised, treated="left")
    assert b == pytest.approx(20.0, abs=r.bra_mm + 0.5) and ref == "untreated right side"
    assert pb == pytest.approx(
        100
        * b
        / np.hypot(
            d["nipple_to_midline"]["right"],
            lm.body(lm["sternal_notch"][None])[0][1] - lm.body(lm["nipple_right"][None])[0][1],
        ),
        rel=1e-6,
    )


def test_measure_cli_json_and_landmark_override(plain, tmp_path, capsys):
    v, f, truth, _, r = plain
    mesh = tmp_path / "torso.ply"
    export_mesh(mesh, v, f)
    lmf = tmp_path / "lm.json"
    assert main(["measure", str(mesh), "--json", "--save-landmarks", str(lmf)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) >= {
        "landmarks",
        "volume_ml",
        "volume_ratio",
        "asymmetry_mm",
        "distances_mm",
        "pbra",
    }
    assert out["volume_ml"]["left"] == pytest.approx(r.volume_ml["left"], abs=0.05)
    assert out["volume_ratio"] == pytest.approx(
        r.volume_ml["left"] / r.volume_ml["right"], rel=1e-3
    )
    assert (
        set(out["asymmetry_mm"]) == {"mean", "p95"}
        and out["asymmetry_mm"]["p95"] >= out["asymmetry_mm"]["mean"]
    )
    assert (
        out["landmarks"]["nipple_left"][0] > out["landmarks"]["nipple_right"][0]
    )  # her left: image right
    # override the left nipple with the generator's truth
    (tmp_path / "ov.json").write_text(json.dumps({"nipple_left": truth["nipple_left"].tolist()}))
    assert main(["measure", str(mesh), "--json", "--landmarks", str(tmp_path / "ov.json")]) == 0
    out2 = json.loads(capsys.readouterr().out)
    np.testing.assert_allclose(out2["landmarks"]["nipple_left"], truth["nipple_left"], atol=1e-3)
    assert out2["landmark_source"]["nipple_left"] == "manual"
    # the saved file reproduces the run without detection
    assert main(["measure", str(mesh), "--landmarks", str(lmf)]) == 0
    table = capsys.readouterr().out
    assert "breast volume (ml)" in table and "pBRA" in table and "image's right" in table


def test_measure_cli_errors(tmp_path, capsys):
    assert main(["measure", str(tmp_path / "none.ply")]) != 0
    assert "does not exist" in capsys.readouterr().err
    v = np.array([[0, 0, 0], [10, 0, 0], [0, 10, 0.0]])
    export_mesh(tmp_path / "tiny.ply", v, np.array([[0, 1, 2]]))
    assert main(["measure", str(tmp_path / "tiny.ply")]) != 0
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "torso" in err


def test_shared_torsos_volumes_are_consistent(shared_data):
    """The CC0 torsos: a finer subdivision of the same body gives the same volumes; a larger
    cup gives larger breasts; the bodies are symmetric."""
    import trimesh

    d = shared_data / "mannequin"
    names = ["torso_cup0.5_sub1.ply", "torso_cup0.5_sub2.ply", "torso_cup1.0_sub1.ply"]
    if not all((d / n).is_file() for n in names):
        pytest.skip("shared torso meshes missing")
    res = {}
    for n in names:
        m = trimesh.load(str(d / n), process=False)
        res[n] = measure_torso(
            m.vertices,
            m.faces,
            detect_landmarks(m.vertices, m.faces, up=(0, 1, 0), anterior=(0, 0, 1)),
        )
    a, b, big = (res[n] for n in names)
    for s in ("left", "right"):
        assert b.volume_ml[s] == pytest.approx(a.volume_ml[s], rel=0.02)
        assert big.volume_ml[s] > 2.0 * a.volume_ml[s]
        assert 100.0 < a.volume_ml[s] < 1500.0
    for r in res.values():
        assert (
            r.volume_ratio == pytest.approx(1.0, abs=0.03)
            and r.asymmetry_mean_mm < 1.0
            and r.pbra < 3.0
        )
