"""Landmarks on the virtual rig's torsos (exact truth), the shared CC0 torsos (plausibility)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from bctscan.assess import (
    LANDMARK_NAMES,
    Y_UP_FRAME,
    detect_landmarks,
    landmarks_for,
    load_landmarks,
    read_landmark_file,
)
from bctscan.errors import InputError
from bctscan.sim import named_scene
from tests.virtual_torso import camera_torso


@pytest.fixture(scope="module", params=["default", "hard", "ptotic"])
def scene_torso(request):
    v, f, truth, _ = camera_torso(named_scene(request.param), n_around=340, n_rows=190)
    return request.param, v, f, truth, detect_landmarks(v, f)


def test_landmarks_within_5mm_of_the_generators_truth(scene_torso):
    name, v, f, truth, lm = scene_torso
    err = {k: float(np.linalg.norm(lm[k] - truth[k])) for k in LANDMARK_NAMES}
    tol = {k: 5.0 for k in LANDMARK_NAMES}
    if name == "hard":  # the lumpectomy dent sits above the left fold
        tol["imf_left"] = 6.5
    assert all(err[k] < tol[k] for k in LANDMARK_NAMES), err
    assert all(0.0 <= lm.confidence[k] <= 1.0 for k in LANDMARK_NAMES + ("midline",))


def test_sides_are_anatomical_and_midline_is_right(scene_torso):
    _, v, f, truth, lm = scene_torso
    # the patient's left is on the image's right: +x in the camera frame
    assert lm["nipple_left"][0] > lm["nipple_right"][0]
    # the midline separates the sides and passes within 4 mm of the true notch
    assert lm.midline.height(truth["nipple_left"][None])[0] > 50
    assert lm.midline.height(truth["nipple_right"][None])[0] < -50
    assert abs(lm.midline.height(truth["sternal_notch"][None])[0]) < 4.0


def test_json_round_trip_and_overrides(scene_torso, tmp_path):
    _, v, f, truth, lm = scene_torso
    p = lm.save(tmp_path / "lm.json")
    back = load_landmarks(p)
    for k in LANDMARK_NAMES:
        np.testing.assert_allclose(back[k], lm[k])
    np.testing.assert_allclose(back.midline.normal, lm.midline.normal)
    # a partial file overrides one landmark and keeps the rest
    (tmp_path / "one.json").write_text(json.dumps({"nipple_left": truth["nipple_left"].tolist()}))
    ov = read_landmark_file(tmp_path / "one.json")
    lm2 = lm.with_overrides(ov)
    np.testing.assert_allclose(lm2["nipple_left"], truth["nipple_left"])
    assert lm2.source["nipple_left"] == "manual" and lm2.confidence["nipple_left"] == 1.0
    np.testing.assert_allclose(lm2["nipple_right"], lm["nipple_right"])
    # a complete file is used as it is, without detection
    full = read_landmark_file(p)
    lm3 = landmarks_for(np.zeros((3, 3)), np.array([[0, 1, 2]]), overrides=full)
    np.testing.assert_allclose(lm3["imf_right"], lm["imf_right"])


def test_bad_landmark_files(tmp_path):
    (tmp_path / "a.json").write_text('{"nipple_middle": [0, 0, 0]}')
    with pytest.raises(InputError, match="unknown landmark 'nipple_middle'"):
        read_landmark_file(tmp_path / "a.json")
    (tmp_path / "b.json").write_text('{"nipple_left": [0, 0]}')
    with pytest.raises(InputError, match=r"nipple_left must be \[x, y, z\]"):
        read_landmark_file(tmp_path / "b.json")
    with pytest.raises(InputError, match="does not exist"):
        read_landmark_file(tmp_path / "none.json")


def test_too_small_mesh_is_refused():
    v = np.array([[0, 0, 0], [10, 0, 0], [0, 10, 0.0]])
    with pytest.raises(InputError, match="torso front"):
        detect_landmarks(v, np.array([[0, 1, 2]]))


def test_shared_torsos_are_plausible(shared_data):
    import trimesh

    files = sorted((shared_data / "mannequin").glob("*.ply"))
    if not files:
        pytest.skip("no shared torso meshes")
    for fn in files:
        m = trimesh.load(str(fn), process=False)
        lm = detect_landmarks(m.vertices, m.faces, up=Y_UP_FRAME[0], anterior=Y_UP_FRAME[1])
        b = {k: lm.body(lm[k][None])[0] for k in LANDMARK_NAMES}  # (left, up, anterior) mm
        for a, c in (("nipple_left", "nipple_right"), ("imf_left", "imf_right")):
            assert abs(b[a][0] + b[c][0]) < 30 and abs(b[a][1] - b[c][1]) < 30, (fn.name, a, b)
            assert b[a][0] > 40 and b[c][0] < -40
        for s in ("left", "right"):
            assert b[f"nipple_{s}"][2] > b[f"imf_{s}"][2] + 10, (
                fn.name,
                "nipple in front of the fold",
            )
            assert 20 < b[f"nipple_{s}"][1] - b[f"imf_{s}"][1] < 120, (
                fn.name,
                "fold below the nipple",
            )
            assert 80 < b["sternal_notch"][1] - b[f"nipple_{s}"][1] < 300, (
                fn.name,
                "notch above the nipple",
            )
        assert abs(b["sternal_notch"][0]) < 5


def test_a_second_peak_makes_the_nipple_bump_unsure_but_a_broad_bump_s_shoulder_does_not():
    from bctscan.assess._landmark_estimates import has_rival_bump

    g = np.mgrid[-40:41:2.0, -40:41:2.0].reshape(2, -1).T
    q = np.column_stack([g, np.zeros(len(g))])

    def bump(cx, height, width):
        return height * np.exp(-(((g[:, 0] - cx) ** 2 + g[:, 1] ** 2) / width**2))

    one = bump(0.0, 1.3, 20.0)  # one broad nipple (coarse mesh): 0.97 at 11 mm, no valley
    assert not has_rival_bump(q, one, int(np.argmax(one)))
    two = bump(-12.0, 0.8, 4.0) + bump(16.0, 0.7, 4.0)  # noise: two bumps alike, 28 mm apart
    assert has_rival_bump(q, two, int(np.argmax(two)))
    weak = bump(-12.0, 0.8, 4.0) + bump(16.0, 0.4, 4.0)  # a second bump half as clear
    assert not has_rival_bump(q, weak, int(np.argmax(weak)))
