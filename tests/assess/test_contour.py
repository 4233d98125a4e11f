"""Side-view contour error (the paper's Fig. 10 validation) on a synthetic torso."""

from __future__ import annotations

import numpy as np
import pytest

from bctscan.assess import SideCamera, contour_error, mesh_profile, vertex_normals
from bctscan.assess._contour import anterior_sign
from bctscan.errors import InputError
from tests.fixtures_assess import render_silhouette, side_camera, torso_mesh


@pytest.fixture(scope="module")
def recon():
    v, f, _ = torso_mesh(241, 200, front_only=True)
    return v, f


@pytest.fixture(scope="module")
def side_photo(synth_truth):
    K, R, T, size = side_camera()
    return render_silhouette(synth_truth.vertices, synth_truth.faces, K, R, T, size, noise=2.0)


def test_profile_is_the_exact_silhouette_edge(synth_truth):
    cam = SideCamera.from_truth(synth_truth)
    sign = anterior_sign(cam, synth_truth.vertices)
    assert sign == -1  # the side camera sits on the torso's right: front at small columns
    prof = mesh_profile(synth_truth.vertices, synth_truth.faces, cam, sign)
    # dense samples along the triangle edges crossing a few rows never go beyond the
    # profile, and reach it
    uv, _ = cam.project(synth_truth.vertices)
    tri_v = uv[synth_truth.faces][:, :, 1]
    t = np.linspace(0, 1, 400)[:, None]
    gaps = []
    edge = dict(zip(prof.rows, prof.u))
    for r in prof.rows[40:-40:40]:
        fs = synth_truth.faces[(tri_v.min(1) <= r + 0.05) & (tri_v.max(1) >= r - 0.05)]
        e = np.concatenate([fs[:, [0, 1]], fs[:, [1, 2]], fs[:, [2, 0]]])
        pts = (
            synth_truth.vertices[e[:, 0]][None] * (1 - t[..., None])
            + synth_truth.vertices[e[:, 1]][None] * t[..., None]
        ).reshape(-1, 3)
        puv, _ = cam.project(pts)
        near = np.abs(puv[:, 1] - r) < 0.01
        gaps.append(puv[near, 0].min() - edge[r])
    assert min(gaps) > -0.01 and max(gaps) < 0.02  # 0.01 = the row tolerance of the samples


def test_mesh_reference_translation_is_exact(synth_truth):
    v, f = synth_truth.vertices, synth_truth.faces
    cam = SideCamera.from_truth(synth_truth)
    ce = contour_error(v + [0, 0, -2.0], f, cam, reference=synth_truth)  # 2 mm towards the cameras
    assert ce.source == "reference mesh" and ce.n_rows > 600
    # exact where the same edge makes the silhouette; where perspective moves it to a
    # neighbouring edge, within 0.01 mm
    assert np.median(ce.error_mm) == pytest.approx(2.0, abs=1e-9)
    np.testing.assert_allclose(ce.error_mm, 2.0, atol=0.01)
    assert ce.max_roi == pytest.approx(2.0, abs=0.01) and ce.mean_roi == pytest.approx(
        2.0, abs=0.001
    )
    lo, hi = ce.roi_range_mm
    assert lo == pytest.approx(-160, abs=3) and hi == pytest.approx(100, abs=3)
    assert ce.in_roi.sum() < ce.n_rows and np.all(np.diff(ce.height_mm) >= 0)


def test_mesh_reference_normal_offset_and_sign(synth_truth, recon):
    v, f = recon
    vn = vertex_normals(v, f)
    out = contour_error(v + 1.0 * vn, f, synth_truth, reference=synth_truth)
    inn = contour_error(v - 1.0 * vn, f, synth_truth, reference=synth_truth)
    roi = out.in_roi
    assert np.median(out.error_mm[roi]) == pytest.approx(1.0, abs=0.1)
    assert np.median(inn.error_mm[inn.in_roi]) == pytest.approx(-1.0, abs=0.1)
    d = out.as_dict(arrays=True)
    assert len(d["height_mm"]) == out.n_rows and d["max_roi"] == pytest.approx(out.max_roi)
    assert "ROI max" in out.format()


def test_side_image_reference(synth_truth, recon, side_photo):
    v, f = recon
    same = contour_error(v, f, synth_truth, side_image=side_photo, roi=synth_truth)
    assert same.source == "side image"
    assert np.median(np.abs(same.error_mm[same.in_roi])) < 0.2  # segmentation error only
    assert same.max_roi < 0.6
    moved = contour_error(v + [0, 0, -3.0], f, synth_truth, side_image=side_photo, roi=synth_truth)
    assert np.median(moved.error_mm[moved.in_roi]) == pytest.approx(3.0, abs=0.2)
    # colour and polarity do not matter
    inverted = np.dstack([255 - side_photo] * 3)
    inv = contour_error(v, f, synth_truth, side_image=inverted, roi=(-160.0, 100.0))
    assert np.median(np.abs(inv.error_mm[inv.in_roi])) < 0.2


def test_bad_input(synth_truth, recon, side_photo):
    v, f = recon
    with pytest.raises(InputError, match="exactly one"):
        contour_error(v, f, synth_truth)
    with pytest.raises(InputError, match="exactly one"):
        contour_error(v, f, synth_truth, reference=synth_truth, side_image=side_photo)
    with pytest.raises(InputError, match="blank"):
        contour_error(v, f, synth_truth, side_image=np.zeros((100, 100), np.uint8))
    K, R, T, _ = side_camera()
    rolled = SideCamera.make(K, np.array([[0, 1, 0], [-1, 0, 0], [0, 0, 1.0]]) @ R, T)
    with pytest.raises(InputError, match="upright"):
        contour_error(v, f, rolled, reference=synth_truth)
    with pytest.raises(InputError, match="side camera"):
        contour_error(v, f, object(), reference=synth_truth)


def _cut_band(v, f, y_lo, y_hi, th_max):
    """The mesh less the faces whose centroid lies in y_lo < y < y_hi, |theta| < th_max."""
    cen = v[f].mean(axis=1)
    th = np.arctan2(cen[:, 0], -(cen[:, 2] - 1450.0))
    cut = (cen[:, 1] > y_lo) & (cen[:, 1] < y_hi) & (np.abs(th) < th_max)
    return f[~cut]


def test_hole_is_missing_data_not_error(synth_truth, recon):
    v, f = recon
    full = contour_error(v, f, synth_truth, reference=synth_truth)
    # a band across the front, under the breasts (y down: heights -90 .. -60 mm): only the
    # flanks remain on those rows, ~100 mm behind the front profile
    holed = _cut_band(v, f, 60.0, 90.0, 1.0)
    ce = contour_error(v, holed, synth_truth, reference=synth_truth)
    assert ce.n_uncovered > 20 and ce.n_uncovered_roi > 20
    gap = ~ce.covered
    assert (
        np.all(np.abs(ce.error_mm[gap]) <= 200) and np.abs(ce.error_mm[gap]).max() > 20
    )  # the old spike
    band = (ce.height_mm > -88) & (ce.height_mm < -62)
    assert np.all(gap[band]) and not ce.valid[gap].any()
    # the summaries are those of the intact mesh on the rows the scan covers
    assert ce.max_roi < full.max_roi + 0.05 and ce.max_roi < 0.5
    assert ce.max < 0.5 and ce.rms < 0.5
    d = ce.as_dict(arrays=True)
    assert d["n_uncovered"] == ce.n_uncovered and len(d["covered"]) == ce.n_rows
    assert "not covered by the scan" in ce.format()
    # the open rim alone finds the whole hole; the reference points left unreached (no
    # reconstructed surface within 5 mm) alone its inside, more than 5 mm from the rim
    rim_only = contour_error(v, holed, synth_truth, reference=synth_truth, gap_mm=0.0)
    assert np.all(~rim_only.covered[band]) and rim_only.max_roi < 0.5
    reach_only = contour_error(v, holed, synth_truth, reference=synth_truth, boundary_px=-1.0)
    inner = (reach_only.height_mm > -84) & (reach_only.height_mm < -66)
    assert np.all(~reach_only.covered[inner]) and reach_only.n_uncovered_roi < ce.n_uncovered_roi
    # the intact front-only scan leaves out only its own top and bottom rims
    assert full.n_uncovered_roi == 0


def test_hole_against_side_image(synth_truth, recon, side_photo):
    v, f = recon
    holed = _cut_band(v, f, 60.0, 90.0, 1.0)
    ce = contour_error(v, holed, synth_truth, side_image=side_photo, roi=synth_truth)
    assert ce.n_uncovered_roi > 20 and ce.max_roi < 0.6
    cov = contour_error(
        v,
        holed,
        synth_truth,
        side_image=side_photo,
        roi=synth_truth,
        coverage_reference=synth_truth,
    )
    assert cov.n_uncovered_roi >= ce.n_uncovered_roi and cov.max_roi < 0.6


@pytest.mark.parametrize("shift", [2.0, -2.0, -8.0, 12.0])
def test_shifted_surface_is_error_not_missing_data(synth_truth, recon, shift):
    # a surface that is wrong where it exists is reported in full, even beyond the gross
    # error distance (its silhouette is the surface, not a rim, and it is off the reference)
    v, f = recon
    ce = contour_error(
        v + [0, 0, -shift], f, synth_truth, reference=synth_truth
    )  # + = towards the cameras
    assert ce.n_uncovered_roi == 0
    assert ce.max_roi == pytest.approx(abs(shift), abs=0.35)
    assert np.median(ce.error_mm[ce.valid & ce.in_roi]) == pytest.approx(shift, abs=0.25)


def test_shifted_tube_is_covered_but_at_its_rims(synth_truth):
    # the synthetic truth is a tube, open at y = -/+300 mm: shifted, only the rows where its
    # own end rims make the silhouette are uncovered, none in the ROI
    ce = contour_error(
        synth_truth.vertices + [0, 0, -2.0], synth_truth.faces, synth_truth, reference=synth_truth
    )
    assert ce.n_uncovered_roi == 0 and ce.max_roi == pytest.approx(2.0, abs=0.01)
    assert np.all(np.abs(ce.height_mm[~ce.covered]) > 270)


DEMO = "/tmp/demo05"


def test_demo_reconstruction_roi_max(tmp_path):
    """The default scene at scale 0.5 (``bctscan demo --out /tmp/demo05 --scale 0.5``)."""
    from pathlib import Path

    cap = Path(DEMO) / "capture-default-seed0-x0.5"
    mesh = Path(DEMO) / "mesh-default-seed0-x0.5.ply"
    if not (cap.is_dir() and mesh.is_file()):
        pytest.skip(f"no demo reconstruction in {DEMO}")
    from bctscan.assess import capture_contours
    from bctscan.cli.assess import load_mesh
    from bctscan.sim import load_truth

    v, f = load_mesh(mesh)
    contours, notes = capture_contours(v, f, load_truth(cap), cap)
    assert len(contours) == 2 and not notes
    for c in contours:
        assert c.max_roi < 3.0, c.format()
        assert c.n_uncovered > 0


def test_plot_greys_out_uncovered_rows(synth_truth, recon):
    from bctscan.report import plot_contour_error

    v, f = recon
    ce = contour_error(v, _cut_band(v, f, 60.0, 90.0, 1.0), synth_truth, reference=synth_truth)
    ax = plot_contour_error(ce).axes[0]
    texts = [t.get_text() for t in ax.get_legend().get_texts()]
    assert any("not covered by the scan" in t for t in texts)
    assert any(f"{ce.max_roi:.2f} mm" in t for t in texts)
    lo, hi = ax.get_ylim()
    assert hi < 5.0  # scaled to the real errors, not to the missing data
