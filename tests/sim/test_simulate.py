"""The capture folder the virtual rig writes: contract, determinism, truth, CLI, devices."""

from __future__ import annotations

import json

import numpy as np
import pytest

from bctscan.cli import main
from bctscan.errors import InputError
from bctscan.rig import Camera, CaptureFolder, Projector
from bctscan.sim import SceneConfig, load_scene, load_truth, named_scene, simulate

TINY = 0.25


def _tiny_scene(name="default", views=2) -> SceneConfig:
    cfg = named_scene(name)
    return cfg.model_copy(
        update={"calibration": cfg.calibration.model_copy(update={"views": views})}
    )


def test_contract_files_and_truth_fields(sim_small):
    cap = CaptureFolder(sim_small)
    assert cap.verify() == []
    extras = cap.meta["extra_files"]
    for rel in ("calib/board.json", "truth/truth.npz", "truth/mesh.ply"):
        assert rel in extras
    assert (
        sum(k.startswith("calib/left_") for k in extras)
        == sum(k.startswith("calib/right_") for k in extras)
        >= 10
    )
    board = json.loads((sim_small / "calib/board.json").read_text())
    assert (board["cols"], board["rows"], board["square_mm"]) == (9, 6, 30.0)
    prof = cap.profile()
    assert (prof.left.width, prof.left.height) == (1504, 1000)
    img = cap.read("left")
    assert img.shape == (1000, 1504)
    t = load_truth(sim_small)
    assert t.vertices.dtype == np.float64 and t.vertices.shape[1] == 3
    assert (
        t.faces.dtype == np.int32
        and t.face_roi.shape == (len(t.faces),)
        and t.face_roi.dtype == bool
    )
    assert t.visible.shape == (1000, 1504) and t.visible.dtype == bool
    assert t.points.shape == (1000, 1504, 3) and t.points.dtype == np.float32
    for name in ("K1", "K2", "R", "side_K", "side_R"):
        assert getattr(t, name).shape == (3, 3)
    for name in ("D1", "D2"):
        assert getattr(t, name).shape == (5,)
    assert t.T.shape == (3,) and abs(t.baseline_mm - 400.0) < 1e-9
    # R is a rotation; x_right = R x_left + T puts the right camera 400 mm to the right,
    # toed in: both optical axes converge at the 1.3 m standoff
    assert np.allclose(t.R @ t.R.T, np.eye(3), atol=1e-12)
    c_right_in_left = -t.R.T @ t.T
    toe = np.arctan2(200.0, 1300.0)
    assert np.allclose(c_right_in_left, [400 * np.cos(toe), 0.0, 400 * np.sin(toe)], atol=1e-6)
    # truth mesh is watertight and in the left frame, in front of the camera at ~1.3 m
    tm = t.trimesh()
    assert tm.is_watertight
    assert 1100 < np.median(t.vertices[t.faces[t.face_roi].ravel(), 2]) < 1500
    import trimesh

    ply = trimesh.load(sim_small / "truth/mesh.ply", process=False)
    assert np.allclose(ply.vertices, t.vertices) and np.array_equal(ply.faces, t.faces)


def test_truth_mask_is_sane(sim_small):
    t = load_truth(sim_small)
    has = np.isfinite(t.points[..., 0])
    assert not (t.visible & ~has).any(), "visible pixels must have a surface point"
    frac = t.visible.sum() / has.sum()
    assert 0.6 < frac < 0.98, frac
    # the visible points lie on the true mesh
    import trimesh

    rows, cols = np.nonzero(t.visible)
    sel = np.random.default_rng(0).choice(len(rows), 2000, replace=False)
    P = t.points[rows[sel], cols[sel]].astype(np.float64)
    _, dist, _ = trimesh.proximity.closest_point(t.trimesh(), P)
    assert dist.max() < 0.01
    # the fold: mesh skin just under each breast is hidden behind it in the left view
    import cv2

    tm = t.trimesh()
    V, vn = t.vertices, tm.vertex_normals
    for side in ("left", "right"):
        near = np.flatnonzero(np.linalg.norm(V - t.landmarks[f"imf_{side}"], axis=1) < 20.0)
        uv, _ = cv2.projectPoints(V[near], np.zeros(3), np.zeros(3), t.K1, t.D1)
        c = np.rint(uv.reshape(-1, 2)).astype(int)
        z_seen = t.points[c[:, 1], c[:, 0], 2]
        facing = np.einsum("ij,ij->i", vn[near], -V[near]) > 0
        occluded = facing & (z_seen < V[near, 2] - 2.0)
        assert occluded.sum() > 0.05 * len(near), (
            f"nothing hidden by the fold under the {side} breast"
        )
        # while the breast front (around the nipple) is seen
        pts = t.points.reshape(-1, 3).astype(np.float64)
        nip = np.linalg.norm(pts - t.landmarks[f"nipple_{side}"], axis=1) < 25.0
        assert t.visible.ravel()[nip].mean() > 0.95
    # ROI faces lie between the notch and 4 cm below the fold (left frame: y down)
    roi_v = t.vertices[np.unique(t.faces[t.face_roi])]
    notch_y = t.landmarks["sternal_notch"][1]
    imf_y = max(t.landmarks["imf_left"][1], t.landmarks["imf_right"][1])
    assert roi_v[:, 1].min() >= notch_y - 1.0
    assert roi_v[:, 1].max() <= imf_y + 45.0


def test_same_seed_same_bytes(tmp_path):
    cfg = _tiny_scene()
    a = simulate(cfg, tmp_path / "a", seed=5, scale=TINY)
    b = simulate(cfg, tmp_path / "b", seed=5, scale=TINY)
    c = simulate(cfg, tmp_path / "c", seed=6, scale=TINY)
    files = [
        "left.jpg",
        "right.jpg",
        "side.jpg",
        "rig.json",
        "scene.json",
        "truth/truth.npz",
        "truth/mesh.ply",
        "calib/left_00.jpg",
        "calib/right_01.jpg",
        "calib/board.json",
    ]
    for f in files:
        assert (a.path / f).read_bytes() == (b.path / f).read_bytes(), f
    assert (a.path / "left.jpg").read_bytes() != (c.path / "left.jpg").read_bytes()
    assert a.meta["frames"]["left"]["sha256"] == b.meta["frames"]["left"]["sha256"]


def test_scale_halves_image_and_focal(tmp_path):
    cfg = _tiny_scene(views=0)
    cap = simulate(cfg, tmp_path / "s", scale=0.5, calibration=False)
    t = load_truth(cap.path)
    assert t.image_size == (1504, 1000)
    assert t.K1[0, 0] == pytest.approx(0.5 * 35.0e3 / 7.88)
    assert not (cap.path / "calib").exists()


def test_virtual_devices_satisfy_protocols():
    from bctscan.sim._virtual_rig import virtual_rig

    rig = virtual_rig(_tiny_scene(views=0), 0, scale=0.1 / 0.4 * 0.4)
    assert (
        isinstance(rig.left, Camera)
        and isinstance(rig.right, Camera)
        and isinstance(rig.side, Camera)
    )
    assert isinstance(rig.projector, Projector)
    assert rig.missing() == []
    shot = rig.capture()
    assert shot.skew_s < 5.0
    grey_stripes = shot.left.decode()
    rig.projector.black()
    dark = rig.left.capture().decode()
    rig.projector.white()
    white = rig.left.capture().decode()
    # the stripes are there with the slide, gone in black and white
    assert grey_stripes.std() > dark.std()
    assert white.mean() > grey_stripes.mean() > dark.mean()
    assert rig.left.status().connected


def test_scene_config_round_trip(tmp_path):
    cfg = named_scene("hard")
    for suffix in (".json", ".yaml"):
        p = tmp_path / f"scene{suffix}"
        cfg.save(p)
        assert load_scene(p) == cfg
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"skin": {"tone": 3}}))
    with pytest.raises(InputError, match="skin.tone"):
        load_scene(bad)
    with pytest.raises(InputError, match="unknown scene"):
        named_scene("nope")
    assert set(["default", "hard", "ptotic", "plane"]) <= set(
        __import__("bctscan.sim", fromlist=["SCENES"]).SCENES
    )


def test_cli_sim(tmp_path, capsys):
    cfg_path = tmp_path / "tiny.yaml"
    _tiny_scene("hard", views=0).save(cfg_path)
    out = tmp_path / "cap"
    assert (
        main(
            ["sim", "-o", str(out), "--config", str(cfg_path), "--scale", str(TINY), "--seed", "2"]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert "wrote virtual capture" in text and "truth" in text and " s" in text
    assert CaptureFolder(out).verify() == []
    # bad config -> one line, exit 2
    bad = tmp_path / "bad.yaml"
    bad.write_text("mannequin:\n  n_rows: -4\n")
    assert main(["sim", "-o", str(tmp_path / "x"), "--config", str(bad)]) == 3
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "n_rows" in err
    assert main(["sim", "-o", str(tmp_path / "y"), "--scene", "nope"]) == 3
    assert "unknown scene" in capsys.readouterr().err
    # existing folder is never overwritten
    assert main(["sim", "-o", str(out), "--config", str(cfg_path), "--scale", str(TINY)]) == 3
