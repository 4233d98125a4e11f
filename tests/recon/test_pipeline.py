"""The whole pipeline on analytic scenes: accuracy, contract, progress, cancel, bad input."""

from __future__ import annotations

import threading

import cv2
import numpy as np
import pytest

from bctscan.errors import Cancelled, InputError, ReconstructionError
from bctscan.recon import STAGES, Reconstruction, ReconstructionParams, reconstruct
from tests.recon.recon_synth import SynthRig, calibration_for, render, surface_distance


@pytest.fixture(scope="module")
def torso_result(synth_torso):
    stages = []
    rec = reconstruct(
        synth_torso.left,
        synth_torso.right,
        synth_torso.calib,
        progress=lambda s, f: stages.append((s, f)),
        debug=True,
    )
    return rec, stages


def test_torso_accuracy_with_exact_calibration(synth_torso, torso_result):
    rec, _ = torso_result
    d = surface_distance(synth_torso.rig, synth_torso.surfaces, rec.vertices)
    assert rec.vertices.shape[0] > 20000
    assert d.mean() < 0.12
    assert np.percentile(d, 95) < 0.35
    assert (d > 5).sum() == 0


def test_torso_covers_the_lit_surface(synth_torso, torso_result):
    from scipy.spatial import cKDTree

    rec, _ = torso_result
    pts = synth_torso.truth["points"][::4, ::4].reshape(-1, 3)
    pts = pts[np.isfinite(pts).all(1)]
    # only what the right camera sees too: project into the right camera
    cal = synth_torso.calib
    uv, _ = cv2.projectPoints(pts, cv2.Rodrigues(cal.R)[0], cal.T, cal.K2, cal.D2)
    uv = uv.reshape(-1, 2)
    inside = (
        (uv[:, 0] > 20)
        & (uv[:, 0] < synth_torso.rig.width - 20)
        & (uv[:, 1] > 20)
        & (uv[:, 1] < synth_torso.rig.height - 20)
    )
    d, _ = cKDTree(rec.vertices).query(pts[inside], distance_upper_bound=3.0)
    # creases at 84 degrees and occlusions all round both spheres: the analytic torso is harsher
    # than a body; the sim scenes' coverage is tested in test_accuracy.py
    assert np.isfinite(d).mean() > 0.72


def test_result_contract(torso_result):
    rec, stages = torso_result
    assert isinstance(rec, Reconstruction)
    assert rec.vertices.dtype == np.float64 and rec.vertices.shape[1] == 3
    assert rec.faces.dtype == np.int32 and rec.faces.max() < rec.vertices.shape[0]
    assert (
        rec.vertices[:, 2].min() > 1000 and rec.vertices[:, 2].max() < 1700
    )  # mm, in front of the left camera
    for k in (
        "stripes_left",
        "stripes_right",
        "landmark_confidence_left",
        "landmark_confidence_right",
        "rows_matched_fraction",
        "points",
        "warnings",
    ):
        assert k in rec.qa
    # above the level at which the QA warns of a weak landmark (0.6); the spheres' occlusion
    # gaps are landmark-like candidates that lower it a little
    assert rec.qa["landmark_confidence_left"] > 0.7 and rec.qa["rows_matched_fraction"] > 0.8
    assert not any("landmark is weak" in w for w in rec.qa["warnings"])
    from bctscan.recon import ReconstructionQA

    assert isinstance(rec.report, ReconstructionQA) and rec.qa == rec.report.as_dict()
    # the analytic torso's 84-degree creases miscount ~10% of the points: they are dropped, and
    # the verdict says so in words
    expect_check = rec.report.off_plane_fraction > 0.1 or rec.report.rows_matched_fraction < 0.5
    assert (rec.report.verdict == "check") == expect_check
    assert all(r in rec.report.warnings or "rows" in r for r in rec.report.verdict_reasons)
    assert set(STAGES) <= set(rec.timings) and rec.timings["total"] > 0
    names = [s for s, _ in stages]
    assert names[0] == "load" and names[-1] == "done"
    assert [s for s in names if s != "done"] == list(STAGES)
    fr = [f for _, f in stages]
    assert fr[0] == 0.0 and fr[-1] == 1.0 and all(b > a for a, b in zip(fr, fr[1:]))
    # every stage has words for the operator, none of them an internal name
    from bctscan.recon import STAGE_WORDS

    assert set(STAGE_WORDS) == set(STAGES) and all(
        w[0].isupper() and "_" not in w for w in STAGE_WORDS.values()
    )
    for k in (
        "1_bias_left",
        "2_highpass_left",
        "3_gabor_left",
        "3_mask_left",
        "5_rectified_pair_labelled",
        "7_depth_map",
    ):
        assert rec.debug[k].dtype == np.uint8


def test_points_are_in_the_original_left_frame(synth_torso, torso_result):
    rec, _ = torso_result
    cal = synth_torso.calib
    uv, _ = cv2.projectPoints(
        np.ascontiguousarray(rec.vertices[::50]), np.zeros(3), np.zeros(3), cal.K1, cal.D1
    )
    uv = uv.reshape(-1, 2)
    c = np.round(uv).astype(int)
    truth = synth_torso.truth["points"][c[:, 1], c[:, 0]]
    ok = np.isfinite(truth).all(1)
    # the vertex and the true point seen by the same left pixel agree within a pixel's footprint
    assert np.median(np.linalg.norm(truth[ok] - rec.vertices[::50][ok], axis=1)) < 0.6


def test_save_ply_roundtrip(tmp_path, torso_result):
    import trimesh

    rec, _ = torso_result
    f = tmp_path / "s.ply"
    rec.save_ply(f)
    m = trimesh.load(f, process=False)
    assert np.allclose(m.vertices, rec.vertices, atol=1e-3)
    assert (m.faces == rec.faces).all()


def test_cancel_between_stages(synth_plane):
    ev = threading.Event()

    def progress(stage, fraction):
        if stage == "landmark":
            ev.set()

    with pytest.raises(Cancelled, match="before stage 'labels'"):
        reconstruct(
            synth_plane.left, synth_plane.right, synth_plane.calib, progress=progress, cancel=ev
        )


def test_colour_and_16_bit_inputs(synth_plane):
    l16 = synth_plane.left.astype(np.uint16) * 257
    r16 = synth_plane.right.astype(np.uint16) * 257
    a = reconstruct(l16, r16, synth_plane.calib)
    b = reconstruct(
        cv2.cvtColor(synth_plane.left, cv2.COLOR_GRAY2BGR),
        cv2.cvtColor(synth_plane.right, cv2.COLOR_GRAY2BGR),
        synth_plane.calib,
    )
    assert abs(a.n_points - b.n_points) < 0.02 * b.n_points
    d = surface_distance(synth_plane.rig, synth_plane.surfaces, a.vertices)
    assert d.mean() < 0.1


# ------------------------------------------------------------------ bad input
def test_swapped_left_right(synth_plane):
    with pytest.raises(InputError, match="swapped"):
        reconstruct(synth_plane.right, synth_plane.left, synth_plane.calib)


def test_sizes_differ(synth_plane):
    with pytest.raises(InputError, match="differ in size"):
        reconstruct(synth_plane.left, synth_plane.right[:-2], synth_plane.calib)


def test_calibration_for_another_size(synth_plane):
    small = cv2.resize(synth_plane.left, None, fx=0.5, fy=0.5)
    with pytest.raises(InputError, match="calibration is for"):
        reconstruct(small, small, synth_plane.calib)


def test_no_stripes(synth_plane):
    rng = np.random.default_rng(0)
    blank = (40 + rng.normal(0, 3, synth_plane.left.shape)).clip(0, 255).astype(np.uint8)
    with pytest.raises(ReconstructionError, match="no stripes"):
        reconstruct(blank, blank, synth_plane.calib)


def test_over_exposed(synth_plane):
    hot = np.clip(synth_plane.left.astype(np.int32) * 4, 0, 255).astype(np.uint8)
    with pytest.raises(InputError, match="over-exposed"):
        reconstruct(hot, synth_plane.right, synth_plane.calib)


def test_landmark_missing_in_one_image():
    rig = SynthRig(width=800, height=500, focal_px=2000.0)
    from tests.recon.recon_synth import plane_scene

    scene = plane_scene(rig)
    left, right, _ = render(rig, scene)
    no_lm = SynthRig(width=800, height=500, focal_px=2000.0, landmark=False)
    _, right_plain, _ = render(no_lm, scene)
    with pytest.raises(ReconstructionError, match="landmark.*right"):
        reconstruct(left, right_plain, calibration_for(rig))


def test_not_a_calibration(synth_plane):
    with pytest.raises(InputError):
        reconstruct(synth_plane.left, synth_plane.right, {"K1": 1})  # type: ignore[arg-type]


def test_params_are_used(synth_plane):
    rec = reconstruct(
        synth_plane.left,
        synth_plane.right,
        synth_plane.calib,
        params=ReconstructionParams(mesh_row_step=4),
    )
    ref = reconstruct(synth_plane.left, synth_plane.right, synth_plane.calib)
    assert rec.params.mesh_row_step == 4
    assert 0.35 * ref.n_points < rec.n_points < 0.65 * ref.n_points


@pytest.mark.parametrize("blur_px", [0.7, 1.2])
def test_no_offset_on_a_plane_rendered_independently(blur_px):
    """A convention check outside the virtual rig: the analytic renderer of these tests (its
    own ray caster, OpenCV pixel centres, sRGB tone curve) and its exact calibration. A pixel
    convention or edge bias of 0.1 px would shift the plane by ~0.1 mm; the mean signed
    distance must stay within 0.01 mm, at two blurs."""
    from tests.recon.recon_synth import make_scene

    scene = make_scene("plane", focal_px=2600.0, projector_fov_deg=26.0, camera_blur_px=blur_px)
    rec = reconstruct(scene.left, scene.right, scene.calib)
    plane = scene.surfaces[0]
    n = np.asarray(plane.normal, float)
    n /= np.linalg.norm(n)
    (cl, rl, _, _), _ = scene.rig.cameras()
    world = rec.points @ rl.T + cl
    signed = (world - np.asarray(plane.point, float)) @ n
    assert rec.points.shape[0] > 50000
    assert abs(float(np.mean(signed))) < 0.01


def test_every_stage_record_is_frozen():
    """A stage's result cannot be changed by a later stage (the runner keeps them as given)."""
    import dataclasses

    from bctscan.recon import _image_stages, _pair_stages

    records = [
        c
        for mod in (_image_stages, _pair_stages)
        for c in vars(mod).values()
        if isinstance(c, type) and dataclasses.is_dataclass(c) and c.__module__ == mod.__name__
    ]
    assert len(records) >= 12
    assert [c.__name__ for c in records if not c.__dataclass_params__.frozen] == []
