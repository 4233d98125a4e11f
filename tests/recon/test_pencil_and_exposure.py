"""The label check that does not use the labels (light-plane pencil), and the picture checks."""

from __future__ import annotations

import numpy as np
import pytest

from bctscan.errors import InputError
from bctscan.recon import ReconstructionParams, reconstruct
from bctscan.recon._exposure import check_picture, linear_image, linearise
from bctscan.recon._pencil import fit_pencil


def _pencil_scene(rng, roll_deg: float = 0.0, n_edges: int = 60):
    """Points on the light planes of a pinhole projector at the origin, on a surface ~1.3 m away.

    Returns (edge_id, points, plane of each point's true edge as an angle); stripes of the
    slide are columns u = 6 * edge (px), focal 2600 px; the surface is a bumpy wall.
    """
    ids = np.array([k for k in range(-n_edges, n_edges + 1) if k not in (0, 1)])
    f, roll = 2600.0, np.radians(roll_deg)
    rows = np.linspace(-400, 400, 120)
    E, P = [], []
    for k in ids:
        u = 6.0 * k
        for v in rows:
            # slide point (u, v) -> ray, rolled about the projector's axis
            x, y = u * np.cos(roll) - v * np.sin(roll), u * np.sin(roll) + v * np.cos(roll)
            d = np.array([x / f, y / f, 1.0])
            z = 1300.0 + 30.0 * np.sin(x / 90.0) + 20.0 * np.cos(y / 70.0)
            P.append(d * z / d[2])
            E.append(k)
    P = np.array(P) + rng.normal(0, 0.05, (len(P), 3))
    return np.array(E), P


def test_pencil_finds_the_shared_axis_and_flags_a_miscounted_region():
    rng = np.random.default_rng(1)
    e, pts = _pencil_scene(rng)
    wrong = (e >= 30) & (e <= 40) & (pts[:, 1] > 0)  # a patch counted one stripe too far
    e2 = e.copy()
    e2[wrong] += 2
    pen = fit_pencil(e2, pts)
    assert pen is not None
    assert abs(abs(pen.direction[1]) - 1.0) < 1e-3  # the projector's columns are vertical
    res = pen.residual_periods(e2, pts)
    assert np.percentile(res[~wrong], 99.9) < 0.05
    assert res[wrong].min() > 0.5  # a whole period off, caught without trusting the labels


def test_pencil_follows_a_rolled_projector():
    rng = np.random.default_rng(2)
    e, pts = _pencil_scene(rng, roll_deg=10.0)
    pen = fit_pencil(e, pts)
    assert pen is not None
    assert np.percentile(pen.residual_periods(e, pts), 99) < 0.05


def test_pencil_refuses_a_phantom_surface():
    """Points that do not share any projector axis (e.g. a pair matched with shifted counts)
    get no model beyond what the landmark's neighbours prove."""
    rng = np.random.default_rng(3)
    e, pts = _pencil_scene(rng)
    phantom = np.abs(e) > 40
    pts = pts.copy()
    # moved along the left camera's rays (as a wrong disparity moves them), by a depth that
    # grows with the count: these points lie on no light plane of this projector
    ray = pts[phantom] - np.array([-200.0, 0.0, 0.0])
    ray /= np.linalg.norm(ray, axis=1, keepdims=True)
    pts[phantom] -= ray * (40.0 + 10.0 * (np.abs(e[phantom]) - 40))[:, None]
    pen = fit_pencil(e, pts)
    res = pen.residual_periods(e, pts)
    assert np.mean(res[phantom] > 0.12) > 0.9
    assert np.mean(res[~phantom] <= 0.12) > 0.95


def test_tone_curves_round_trip():
    x = np.linspace(0, 1, 1001, dtype=np.float32)
    encode = {
        "srgb": lambda v: np.where(v <= 0.0031308, 12.92 * v, 1.055 * v ** (1 / 2.4) - 0.055),
        "gamma2.2": lambda v: v ** (1 / 2.2),
        "linear": lambda v: v,
    }
    for curve in ("srgb", "gamma2.2", "linear"):
        assert np.allclose(encode[curve](linearise(x, curve)), x, atol=2e-3)
    assert abs(float(linearise(np.float32([0.5]), "srgb")[0]) - 0.2140) < 1e-3
    twelve = np.array([[0, 4095]], np.uint16)
    assert linear_image(twelve, "linear").tolist() == [[0.0, 1.0]]  # 12-bit data reaches full scale


@pytest.mark.parametrize("value,word", [(0, "black"), (255, "white"), (128, "blank")])
def test_flat_pictures_are_refused_with_their_cause(value, word):
    img = np.full((200, 300), value, np.uint8)
    with pytest.raises(InputError, match=f"left image is {word}"):
        check_picture(img, "left")


def test_grey_pair_is_a_clear_error_not_a_traceback(synth_torso):
    grey = np.full_like(synth_torso.left, 120)
    with pytest.raises(InputError, match="right image is blank"):
        reconstruct(synth_torso.left, grey, synth_torso.calib)


def test_saturation_off_the_stripes_is_ignored_and_on_them_refused(synth_torso):
    left = synth_torso.left.copy()
    h, w = left.shape
    # a white lamp in a corner, away from the striped torso: not the subject
    left[: h // 8, : w // 8] = 255
    rec = reconstruct(left, synth_torso.right, synth_torso.calib)
    assert rec.vertices.shape[0] > 10000
    # clip the stripes themselves over most of the image: the subject is over-exposed
    over = np.clip(synth_torso.left.astype(np.int32) * 4, 0, 255).astype(np.uint8)
    with pytest.raises(InputError, match="subject is over-exposed in the left image"):
        reconstruct(over, synth_torso.right, synth_torso.calib, params=ReconstructionParams())


def test_every_vertex_has_a_confidence_saved_with_the_mesh(synth_torso, tmp_path):
    import trimesh

    rec = reconstruct(synth_torso.left, synth_torso.right, synth_torso.calib)
    assert rec.confidence.shape == (rec.vertices.shape[0],)
    assert rec.confidence.min() >= 0.0 and rec.confidence.max() <= 1.0
    assert np.median(rec.confidence) > 0.5  # a clean scene sits on its light planes
    rec.save_ply(tmp_path / "m.ply")
    m = trimesh.load(tmp_path / "m.ply", process=False)
    assert np.allclose(m.metadata["_ply_raw"]["vertex"]["data"]["quality"], rec.confidence)
    assert np.allclose(m.vertices, rec.vertices, atol=1e-3)


def test_a_slide_without_landmark_is_refused_with_where_to_look(synth_torso):
    """Stripes but no wide black stripe: the message names the image and what it saw."""
    from bctscan.errors import ReconstructionError

    h, w = synth_torso.left.shape
    x = np.arange(w, dtype=np.float32)
    rows = np.arange(h, dtype=np.float32)[:, None]

    def stripes(shift):
        return (
            40 + 170 * (np.sin(2 * np.pi * (x[None, :] + shift + 0.02 * rows) / 12.0) > 0)
        ).astype(np.uint8)

    with pytest.raises(
        ReconstructionError, match=r"landmark .*not found in the left image.*widest gaps .* periods"
    ):
        reconstruct(stripes(0.0), stripes(5.0), synth_torso.calib)


def test_a_landmark_seen_by_one_camera_only_names_the_other(synth_torso):
    """The left camera sees the landmark, the right one does not (hidden by an arm, or the
    slide changed between shots): the refusal names the right image."""
    from bctscan.errors import ReconstructionError

    h, w = synth_torso.right.shape
    x = np.arange(w, dtype=np.float32)
    rows = np.arange(h, dtype=np.float32)[:, None]
    plain = (40 + 170 * (np.sin(2 * np.pi * (x[None, :] + 0.02 * rows) / 12.0) > 0)).astype(
        np.uint8
    )
    with pytest.raises(ReconstructionError, match=r"landmark .*not found in the right image"):
        reconstruct(synth_torso.left, plain, synth_torso.calib)
