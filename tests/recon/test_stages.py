"""Each pipeline stage on synthetic inputs, with numbers."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.special import erf

from bctscan.recon import (
    NO_SLOT,
    bias_correct,
    filter_runs,
    find_landmark,
    find_runs,
    gabor_modulation,
    gottlieb_shu_filter,
    gs_sigma,
    highpass,
    label_runs,
    measure_stripes,
    stripe_edges,
    stripe_mask,
    subpixel_crossings,
)
from bctscan.recon._mesh import add_landmark_midpoints, edge_column, grid_mesh

RNG = np.random.default_rng(1)


def stripe_image(
    shape=(400, 900),
    period=20.0,
    phase=3.3,
    blur=1.2,
    landmark_at=None,
    tilt=0.0,
    gain=None,
    noise=0.0,
    black=0.05,
    white=0.8,
):
    """Ideal erf-blurred vertical stripes (white half-periods), optional landmark and tilt.

    Returns the image and the exact edge columns of row 0 (rising, falling)."""
    m, n = shape
    x = np.arange(n, dtype=np.float64)[None, :] - tilt * np.arange(m)[:, None]
    s = blur * np.sqrt(2)
    val = np.zeros((m, n))
    kc = np.floor((x - phase) / period)
    for dk in (-2, -1, 0, 1, 2):
        k = kc + dk
        a = phase + k * period + period / 2
        b = phase + (k + 1) * period
        v = 0.5 * (erf((x - a) / s) - erf((x - b) / s))
        if landmark_at is not None:
            v = np.where(k == landmark_at, 0.0, v)
        val += v
    img = black + (white - black) * val
    if gain is not None:
        img = img * gain
    if noise:
        img = img + RNG.normal(0, noise, img.shape)
    return img.astype(np.float32)


# ---------------------------------------------------------------- 3a. spectrum
@pytest.mark.parametrize("period", [9.0, 14.5, 20.0, 31.0])
def test_measured_period_within_2_percent(period):
    img = stripe_image(shape=(1100, 1100), period=period, noise=0.01)
    s = measure_stripes(img)
    assert abs(s.period_px - period) / period < 0.02
    assert abs(s.angle_rad) < np.radians(1.0)
    assert s.peak_ratio > 100


def test_measured_orientation_of_tilted_stripes():
    img = stripe_image(shape=(1024, 1024), period=20.0, tilt=np.tan(np.radians(6.0)))
    s = measure_stripes(img)
    assert abs(abs(np.degrees(s.angle_rad)) - 6.0) < 0.5
    assert abs(s.period_px - 20.0 * np.cos(np.radians(6.0))) < 0.3


def test_noise_has_no_stripe_peak():
    s = measure_stripes(RNG.random((800, 800)).astype(np.float32))
    assert s.peak_ratio < 8


def test_period_not_taken_from_an_outline():
    """A bright torso outline beside a dark room carries more power than faint stripes at the
    lowest frequencies; the stripes' period is what must come back, not the outline's."""
    img = np.full((384, 384), 0.02, np.float32)
    body = stripe_image(
        (384, 200), period=9.0, black=0.35, white=0.45, noise=0.01
    )  # faint, as on a turned side
    img[:, 120:320] = body
    s = measure_stripes(img, crop=384)
    assert abs(s.period_px - 9.0) < 0.3 and s.peak_ratio > 8


def test_period_of_sharp_stripes_is_the_fundamental():
    """Sharp square stripes have odd harmonics; the weighting that flattens the background
    must not trade the fundamental for its third harmonic."""
    img = stripe_image((512, 512), period=30.0, black=0.0, white=1.0)  # no blur: full harmonics
    s = measure_stripes(img)
    assert abs(s.period_px - 30.0) < 0.6


def test_an_outline_alone_is_not_a_stripe_peak():
    img = np.full((384, 384), 0.02, np.float32)
    img[:, 150:] = 0.6
    img += RNG.normal(0, 0.01, img.shape).astype(np.float32)
    assert measure_stripes(img, crop=384).peak_ratio < 8


# ---------------------------------------------------------------- 1. bias
def test_bias_correction_flattens_hot_spot_and_skin_tone():
    m, n = 300, 1200
    xx = np.linspace(-1, 1, n)[None, :]
    hot = (1 - 0.7 * xx**2) * np.linspace(0.3, 1.0, m)[
        :, None
    ]  # beam fall-off and a dark lower half
    img = stripe_image((m, n), period=20.0, landmark_at=30, gain=hot, noise=0.005)
    norm, contrast = bias_correct(img, 20.0)
    truth = stripe_image((m, n), period=20.0, landmark_at=30, black=0.0, white=1.0)
    core = (truth < 0.02) | (truth > 0.98)
    err = np.abs(norm - truth)[20:-20, 40:-40][core[20:-20, 40:-40]]
    assert np.percentile(err, 95) < 0.08
    # the half-level crossings stay where the edges are: compare on the darkest and brightest rows
    assert np.median(contrast[-5:]) > 2.5 * np.median(contrast[:5])


# ---------------------------------------------------------------- 2. high-pass
def test_highpass_removes_shading_keeps_stripes():
    m, n = 256, 512
    shade = np.linspace(0.2, 0.9, n)[None, :] * np.ones((m, 1))
    stripes = 0.2 * np.sin(2 * np.pi * np.arange(n) / 16.0)[None, :] * np.ones((m, 1))
    out = highpass((shade + stripes).astype(np.float32), sigma_px=16.0)
    inner = (slice(40, -40), slice(60, -60))
    assert np.abs(out[inner] - stripes[inner]).max() < 0.02
    assert np.abs(highpass(np.full((64, 64), 0.5, np.float32), 8.0)).max() < 1e-5


# ---------------------------------------------------------------- 3b. Gabor and mask
def test_gabor_modulation_high_on_stripes_low_on_noise():
    img = stripe_image((400, 900), period=20.0, black=0.0, white=1.0)
    img[:, 600:] = RNG.random((400, 300))
    s = measure_stripes(img[:, :600])
    mod, resp = gabor_modulation(img, s, full=True)
    assert np.median(mod[50:-50, 100:500]) > 0.8
    assert np.median(mod[50:-50, 700:850]) < 0.3
    # the real part of the full response is the band-passed stripe signal: positive on white
    white = img[50:-50, 100:500] > 0.9
    assert np.mean(resp.real[50:-50, 100:500][white] > 0) > 0.95


def test_gabor_bank_keeps_compressed_stripes():
    img = stripe_image((300, 1200), period=20.0, black=0.0, white=1.0)
    img[:, 600:] = stripe_image((300, 600), period=10.0, black=0.0, white=1.0)  # a steep side
    s = measure_stripes(img[:, :600])
    single, _ = gabor_modulation(img, s, scales=(1.0,), sigma_across_periods=1.0)
    bank, _ = gabor_modulation(img, s)
    assert np.median(single[50:-50, 750:1100]) < 0.2
    assert np.median(bank[50:-50, 750:1100]) > 0.6
    white, valid = stripe_mask(img, bank, threshold=0.3)
    assert valid[50:-50, 100:1100].mean() > 0.95


# ---------------------------------------------------------------- 6a. sub-pixel edges
@pytest.mark.parametrize("blur", [0.8, 1.2, 2.0])
def test_subpixel_edges_within_0_05_px(blur):
    x0 = np.linspace(50.0, 51.0, 41)
    rows = np.arange(x0.size)
    cols = np.arange(120.0)
    img = 0.5 + 0.5 * erf((cols[None, :] - x0[:, None]) / (blur * np.sqrt(2)))
    rise = subpixel_crossings(img, rows, x0, True)
    fall = subpixel_crossings(1 - img, rows, x0, False)
    assert np.abs(rise - x0).max() < 0.02
    assert np.abs(fall - x0).max() < 0.02
    # with noise (1% of the contrast) still far inside 0.05 px on average
    noisy = img + RNG.normal(0, 0.01, img.shape)
    assert np.abs(subpixel_crossings(noisy, rows, x0, True) - x0).mean() < 0.05


def test_stripe_edges_of_labelled_runs():
    img = stripe_image(
        (60, 600), period=20.0, phase=3.3, blur=1.0, black=0.0, white=1.0, landmark_at=15
    )
    white = img > 0.5
    runs = find_runs(white, np.ones_like(white), 20.0)
    lm = find_landmark(runs, min_rows=10)
    slots = label_runs(runs, lm.anchors)
    e = stripe_edges(img, runs, slots)
    # exact edges: rising at 3.3 + 20k + 10, falling at 3.3 + 20(k+1)
    frac = (e.x - 3.3) % 10.0
    err = np.minimum(frac, 10.0 - frac)
    assert np.abs(err).max() < 0.02
    assert np.all(e.edge_id != 0) and np.all(e.edge_id != 1)


# ---------------------------------------------------------------- 5. landmark
def test_landmark_found_at_the_right_column():
    img = stripe_image((300, 1000), period=20.0, phase=3.3, landmark_at=24, noise=0.01)
    norm, _ = bias_correct(img, 20.0)
    white, valid = stripe_mask(norm, np.ones_like(norm), threshold=0.5)
    runs = find_runs(white, valid, 20.0)
    lm = find_landmark(runs)
    assert lm.found and lm.n_rows > 250
    assert (
        abs(lm.median_column - (3.3 + 24 * 20 + 15 - 0.5)) < 1.5
    )  # centre of the missing white stripe
    assert lm.confidence > 0.9


def test_no_landmark_no_anchor():
    img = stripe_image((300, 1000), period=20.0)
    white = img > 0.45
    runs = find_runs(white, np.ones_like(white), 20.0)
    assert not find_landmark(runs).found


# ---------------------------------------------------------------- 6b. labels
def _labels_for(img, period=20.0):
    white = img > 0.5
    runs = find_runs(white, np.ones_like(white), period, min_piece_rows=3)
    lm = find_landmark(runs, min_rows=5)
    return runs, label_runs(runs, lm.anchors), lm


def test_labels_count_from_the_landmark():
    img = stripe_image((100, 800), period=20.0, phase=3.3, landmark_at=20, black=0.0, white=1.0)
    runs, slots, _ = _labels_for(img)
    c = runs.centre
    expect = np.rint((c - (3.3 + 20 * 20 + 15)) / 20.0).astype(int)  # white k -> slot k - 20
    lab = slots != NO_SLOT
    assert lab.mean() > 0.95
    assert np.all(slots[lab] == expect[lab])


def test_a_break_on_one_row_does_not_shift_the_count():
    img = stripe_image((100, 800), period=20.0, phase=3.3, landmark_at=20, black=0.0, white=1.0)
    ref_runs, ref_slots, _ = _labels_for(img)
    broken = img.copy()
    broken[50, 450:520] = 0.0  # a scar wipes three white stripes on one row
    broken[20:23, 100:160] = 0.0  # and a birthmark three rows high, left of the landmark
    runs, slots, _ = _labels_for(broken)
    # every surviving run carries the slot the intact image gave at the same place
    ref = {(int(r), int(s)): int(v) for r, s, v in zip(ref_runs.row, ref_runs.start, ref_slots)}
    lab = slots != NO_SLOT
    got = [
        (ref.get((int(r), int(s))), int(v))
        for r, s, v in zip(runs.row[lab], runs.start[lab], slots[lab])
    ]
    assert all(a == b for a, b in got if a is not None)
    # rows beyond the break on row 50 keep their labels (the count lives on the stripe piece)
    r50 = (runs.row == 50) & lab & (runs.start > 520)
    assert r50.sum() >= 10


def test_ambiguous_pieces_are_dropped_not_guessed():
    # Right of column 600 the stripes shift by half a period on the lower half of the image,
    # with nothing linking them: a depth jump seen edge-on. Those pieces may be dropped, but
    # whatever keeps a label must carry the intact count.
    img = stripe_image((120, 900), period=20.0, phase=3.3, landmark_at=20, black=0.0, white=1.0)
    shifted = stripe_image(
        (120, 900), period=20.0, phase=13.3, landmark_at=20, black=0.0, white=1.0
    )
    img[60:, 600:] = shifted[60:, 600:]
    img[58:62, 590:] = 0.0
    runs, slots, _ = _labels_for(img)
    lab = (slots != NO_SLOT) & (runs.row >= 62) & (runs.start > 610)
    c = runs.centre[lab]
    expect = np.rint((c - (13.3 + 20 * 20 + 15)) / 20.0).astype(int)
    assert np.all(slots[lab] == expect) if lab.any() else True


# ---------------------------------------------------------------- 8. Gottlieb–Shu
def test_sigma_is_the_papers_polynomial():
    eps = np.linspace(0, 1, 11)
    y = 0.5 * (1 + np.cos(np.pi * eps))
    assert np.allclose(gs_sigma(eps), y**4 * (35 - 84 * y + 70 * y**2 - 20 * y**3))
    assert gs_sigma(np.array(0.0)) == 1.0 and gs_sigma(np.array(1.0)) == 0.0


def test_gottlieb_shu_passes_smooth_signal_and_cuts_noise():
    n = 401
    t = np.arange(n, dtype=np.float64)
    smooth = (
        3.0
        + 0.02 * t
        + 0.7 * np.sin(2 * np.pi * 2 * t / (n - 1))
        + 0.3 * np.cos(2 * np.pi * 3 * t / (n - 1))
    )
    assert np.abs(gottlieb_shu_filter(smooth) - smooth).max() < 1e-6
    # high-frequency noise (the upper half of the spectrum) is cut by far more than 10x
    noise = np.cos(np.pi * t * 0.9) * 0.5
    out = gottlieb_shu_filter(smooth + noise)
    assert np.std(out - smooth) < np.std(noise) / 10
    # a smaller bandwidth smooths more
    wn = RNG.normal(0, 0.1, n)
    assert np.std(gottlieb_shu_filter(smooth + wn, bandwidth=0.25) - smooth) < 0.5 * np.std(wn)


def test_filter_applied_per_contiguous_run():
    a = np.linspace(0, 1, 50)
    b = np.linspace(10, 30, 70) ** 1.0
    v = np.concatenate([a, b])
    run = np.concatenate([np.zeros(50, int), np.ones(70, int)])
    out = filter_runs(v, run)
    assert np.abs(out - v).max() < 1e-9  # two linear runs pass exactly; the step is not smeared


# ---------------------------------------------------------------- 9. mesh
def test_mesh_splits_at_a_depth_jump_and_drops_small_pieces():
    cols, rows = np.meshgrid(np.arange(-10, 10), np.arange(0, 60), indexing="ij")
    cols, rows = cols.ravel(), rows.ravel()
    z = np.where(rows < 30, 1000.0, 1060.0)  # a 60 mm step between row 29 and row 30
    pts = np.stack([cols * 3.0, rows * 1.0, z], 1).astype(np.float64)
    run = cols * 2 + (rows >= 30)  # the filter's runs end at the jump
    v, f = grid_mesh(pts, cols, rows, run, min_component=10)
    zf = v[f][:, :, 2]
    assert f.shape[0] > 0
    assert np.all(zf.max(1) - zf.min(1) < 1.0)  # no triangle bridges the step
    # a far-off speck of 4 points is dropped
    speck = np.array([[500.0, 0, 900], [503.0, 0, 900], [500, 1, 900], [503, 1, 900]])
    v2, f2 = grid_mesh(
        np.concatenate([pts, speck]),
        np.concatenate([cols, [40, 41, 40, 41]]),
        np.concatenate([rows, [0, 0, 1, 1]]),
        np.concatenate([run, [999, 1000, 999, 1000]]),
        min_component=10,
    )
    assert v2.shape[0] == v.shape[0]


def test_landmark_keeps_one_mesh_column_for_its_midpoints():
    assert edge_column(np.array([-3, -2, -1, 2, 3, 4])).tolist() == [-3, -2, -1, 1, 2, 3]
    pts = np.array([[0.0, 0, 1000], [4.0, 0, 1002]])
    p, c, r, _ = add_landmark_midpoints(pts, np.array([-1, 1]), np.array([5, 5]), np.array([0, 1]))
    assert c.tolist() == [-1, 1, 0] and r.tolist() == [5, 5, 5]
    assert np.allclose(p[2], [2.0, 0, 1001])


# ---------------------------------------------------------------- light planes (7b)
def test_light_plane_fit_rejects_miscounted_points():
    from bctscan.recon._pencil import fit_edge_planes

    rng = np.random.default_rng(3)
    n = np.array([0.99, 0.0, -0.14])
    n /= np.linalg.norm(n)
    pts = rng.uniform(-200, 200, (2000, 3))
    pts -= np.outer(pts @ n - 10.0, n)  # on the plane n.x = 10
    pts += rng.normal(0, 0.05, pts.shape)
    bad = pts[:150] + np.array(
        [0.0, 0.0, 18.0]
    )  # one stripe off: displaced along the line of sight
    allp = np.concatenate([pts, bad])
    planes = fit_edge_planes(np.full(allp.shape[0], 7), allp)
    nn, d, _, _ = planes[7]
    res = np.abs(allp @ nn - d)
    assert np.all(res[:2000] < 0.3) and np.all(res[2000:] > 1.5)


# ---------------------------------------------------------------- 7. outline edges
def _row_of_edges(n_edges: int, rows: int, shift_outer_right_px: float = 0.0):
    """Matches of a smooth surface turning away to the right: half-stripes foreshortened
    by a ratio that drifts slowly from 1.0 to 0.8 across the row."""
    from bctscan.recon import Matches

    ratio = np.linspace(1.0, 0.8, n_edges - 1)
    wr = np.full(n_edges - 1, 6.0)
    xr = np.r_[100.0, 100.0 + np.cumsum(wr)]
    xl = np.r_[140.0, 140.0 + np.cumsum(wr * ratio)]
    xr[-1] += shift_outer_right_px  # the outer edge seen on another surface in the right picture
    r = np.repeat(np.arange(rows), n_edges)
    e = np.tile(np.arange(n_edges), rows)
    o = np.lexsort((r, e))
    return Matches(
        r[o].astype(np.int32), e[o].astype(np.int32), np.tile(xl, rows)[o], np.tile(xr, rows)[o]
    )


def test_outline_edge_on_another_surface_is_dropped():
    from bctscan.recon._triangulate import consistent_ends

    smooth = _row_of_edges(12, 5)
    assert consistent_ends(smooth, 0.15).all()
    # 1.5 px in one picture (a quarter of a half-stripe): a point millimetres off, on its
    # light plane; only that outer edge goes
    bad = _row_of_edges(12, 5, shift_outer_right_px=1.5)
    keep = consistent_ends(bad, 0.15)
    assert (~keep).sum() == 5 and set(bad.edge_id[~keep]) == {11}
    assert consistent_ends(bad, 0.0).all()
    # an outer edge with nothing striped beyond it (a dark room) cannot have taken another
    # surface's light: kept
    nothing = np.zeros(len(bad), bool)
    assert consistent_ends(bad, 0.15, (nothing, nothing)).all()
    assert (~consistent_ends(bad, 0.15, (nothing, ~nothing))).sum() == 5
