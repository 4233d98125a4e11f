"""What real rooms and rigs do, on the virtual rig: a lit wall, arms, a rolled and distorted
projector, cameras that differ, 12-bit files, foreign slides, the true calibration, the matrix."""

from __future__ import annotations

import re

import cv2
import numpy as np
import pytest
from scipy.ndimage import gaussian_filter1d

from bctscan._cvcompat import undistort_points
from bctscan.io import read_image
from bctscan.rig import CaptureFolder, landmark_columns, render_slide
from bctscan.rig._profile import ProjectorSpec, RigProfile, StripePattern
from bctscan.sim import (
    MATRIX_NOTES,
    ArmParams,
    SceneConfig,
    SensorOverride,
    World,
    build_rig,
    ground_truth,
    load_truth,
    make_mannequin,
    matrix_cases,
    named_scene,
    simulate,
    true_calibration,
    white_intervals,
)

TINY = 0.25


def _scene(name="default", **parts) -> SceneConfig:
    """A named scene without calibration views, with sub-models updated by dicts."""
    cfg = named_scene(name)
    update = {"calibration": cfg.calibration.model_copy(update={"views": 0})}
    for key, fields in parts.items():
        update[key] = getattr(cfg, key).model_copy(update=fields)
    return SceneConfig.model_validate(cfg.model_copy(update=update).model_dump())


def _projector(cfg: SceneConfig, **fields) -> SceneConfig:
    rig = cfg.rig.model_copy(update={"projector": cfg.rig.projector.model_copy(update=fields)})
    return cfg.model_copy(update={"rig": rig})


def _modulation(img: np.ndarray, mask: np.ndarray) -> float:
    """Stripe modulation: row-wise high-pass energy over ``mask`` relative to the mean."""
    a = img.astype(np.float64)
    a /= a.max()
    hp = a - gaussian_filter1d(a, 4.0, axis=1)
    return float(hp[mask].std() / a[mask].mean())


def _linear(img8: np.ndarray, gamma: float = 2.2) -> np.ndarray:
    return (img8.astype(np.float64) / 255.0) ** gamma


# ---------------------------------------------------------------- wall ---------------------
def test_lit_wall_shows_stripes_and_the_torso_shadow():
    gap = 250.0
    wall = World(
        _scene(light={"backdrop_albedo": 0.5, "backdrop_gap_mm": gap, "backdrop_grain": 0.03}),
        0,
        TINY,
    )
    # the wall stands ``gap`` behind the rearmost point of the torso, square to the rig's axis
    assert wall.backdrop_distance_mm == pytest.approx(
        wall.V[:, 2].max() - wall.subject_centre[2] + gap
    )
    q0, qn = wall.backdrop(wall.rig.left)
    assert q0[2] == pytest.approx(wall.V[:, 2].max() + gap) and np.allclose(qn, [0, 0, -1])
    # without the gap, the distance is from the mannequin's axis (the default 900 mm)
    assert World(_scene(), 0, TINY).backdrop_distance_mm == 900.0

    cam = wall.rig.left
    hits = wall.trace(cam)
    miss = (hits.tri < 0).reshape(cam.height, cam.width)
    lin = wall.render_linear(cam, "pattern").mean(axis=2)
    white = wall.render_linear(cam, "white").mean(axis=2)
    # lit wall: the white slide makes it bright where the beam reaches and the torso does not
    # shadow it; the shadow is a dark band hugging the torso's silhouette
    lit_level = np.percentile(white[miss], 90)
    assert lit_level > 0.1
    lit = miss & (white > 0.5 * lit_level)
    assert lit.sum() > 0.2 * miss.sum()
    # stripes on the wall: the pattern/white ratio swings from black to white
    ratio = lin[lit] / white[lit]
    assert np.percentile(ratio, 5) < 0.15 and np.percentile(ratio, 95) > 0.8
    # the torso's shadow: wall pixels next to the silhouette, inside the beam, left dark
    near = cv2.dilate((~miss).astype(np.uint8), np.ones((9, 9), np.uint8)).astype(bool) & miss
    rows = slice(int(0.3 * cam.height), int(0.7 * cam.height))  # well inside the beam
    shadow = near[rows] & (white[rows] < 0.2 * lit_level)
    assert shadow.sum() > 50, shadow.sum()
    # the black cloth of the default scene stays far darker than the wall
    black = World(_scene(), 0, TINY)
    bw = black.render_linear(black.rig.left, "white").mean(axis=2)
    assert np.percentile(bw[miss], 90) < 0.05 * lit_level


# ---------------------------------------------------------------- arms ---------------------
def _arms_scene(**arm):
    cfg = _scene()
    m = cfg.mannequin.model_copy(update={"arms": ArmParams(**arm), "n_around": 320, "n_rows": 200})
    return cfg.model_copy(update={"mannequin": m})


def test_arms_are_closed_tubes_at_the_gap():
    from bctscan.assess import MeshQuery

    p = _arms_scene(gap_mm=20.0).mannequin
    m = make_mannequin(p)
    assert m.trimesh().is_watertight and m.trimesh().is_winding_consistent
    assert set(np.unique(m.face_part)) == {0, 1, 2}
    assert not m.face_roi[m.face_part > 0].any()
    torso = MeshQuery(m.vertices, m.faces[m.face_part == 0])
    for part, arm in ((1, m.arms[0]), (2, m.arms[1])):
        v = np.unique(m.faces[m.face_part == part])
        d = torso.closest(m.vertices[v]).distance
        assert 19.0 < d.min() < 21.0, d.min()  # the gap, as asked
        sign = 1.0 if arm.side == "left" else -1.0
        assert (
            sign * m.vertices[v, 0] > p.hip_half_width_mm * 0.8
        ).mean() > 0.95  # beside the torso
    # hand on the hip: the hand rests (2 mm), elbow out beyond the shoulder
    hip = make_mannequin(_arms_scene(hand_on_hip="left").mannequin)
    v = np.unique(hip.faces[hip.face_part == 1])
    d = MeshQuery(hip.vertices, hip.faces[hip.face_part == 0]).closest(hip.vertices[v]).distance
    assert 1.0 < d.min() < 3.0, d.min()
    S, E, W, _ = hip.arms[0].joints
    assert E[0] > S[0] + 60 and W[1] < 0.3 * p.height_mm
    with pytest.raises(Exception, match="hand cannot reach"):
        make_mannequin(
            _arms_scene(hand_on_hip="left", upper_arm_mm=150.0, forearm_mm=150.0).mannequin
        )


def test_arms_are_traced_lit_and_in_the_truth_but_not_the_roi():
    wall = {"backdrop_albedo": 0.5, "backdrop_gap_mm": 250.0, "backdrop_grain": 0.03}
    cfg = _arms_scene()
    world = World(cfg.model_copy(update={"light": cfg.light.model_copy(update=wall)}), 0, TINY)
    torso_only = World(_scene(mannequin={"n_around": 320, "n_rows": 200}, light=wall), 0, TINY)
    cam = world.rig.left
    hits = world.trace(cam)
    on_arm = np.zeros(cam.width * cam.height, bool)
    on_arm[hits.index] = world.face_part[hits.tri[hits.index]] > 0
    assert on_arm.sum() > 2000
    # the arms hide the wall the torso-only world shows, and cast shadows on it
    miss_t = torso_only.trace(cam).tri < 0
    assert miss_t[on_arm].all()
    w_arms = world.render_linear(cam, "white").mean(axis=2).ravel()
    w_torso = torso_only.render_linear(cam, "white").mean(axis=2).ravel()
    level = np.percentile(w_torso[miss_t], 90)
    shadow = (hits.tri < 0) & miss_t & (w_arms < 0.2 * level) & (w_torso > 0.5 * level)
    assert shadow.sum() > 1000, shadow.sum()
    # lit by the stripes: arm pixels swing between stripe and gap
    img = cv2.cvtColor(world.render("left"), cv2.COLOR_BGR2GRAY)
    assert _modulation(img, on_arm.reshape(img.shape) & (img > 10)) > 0.1
    # truth: the arms are part of the true mesh, flagged as arms, never ROI; their pixels
    # are visible where both cameras see them
    t = ground_truth(world)
    assert np.array_equal(t.face_part, world.face_part) and (t.face_part > 0).sum() > 10000
    assert not t.face_roi[t.face_part > 0].any() and t.face_roi.any()
    assert len(t.vertices) == len(world.V) and t.trimesh().is_watertight
    vis_arm = t.visible.ravel() & on_arm
    assert vis_arm.sum() > 0.3 * on_arm.sum()
    # arm points are on the arm surfaces of the true mesh
    from bctscan.assess import MeshQuery

    P = t.points.reshape(-1, 3)[vis_arm][::7].astype(np.float64)
    q = MeshQuery(t.vertices, t.faces)
    cp = q.closest(P)
    assert cp.distance.max() < 0.01 and (t.face_part[cp.face] > 0).all()


# ---------------------------------------------------------------- projector ----------------
def _landmark_tilt_deg(ratio: np.ndarray) -> float:
    """Lean of the landmark (the widest dark run of each row) from vertical, degrees;
    positive for ``/`` (its column grows going up the image)."""
    H, W = ratio.shape
    rows, centres = [], []
    for r in range(H // 4, 3 * H // 4):
        dark = ratio[r] < 0.5
        edges = np.flatnonzero(np.diff(dark.astype(int)))
        if len(edges) < 2:
            continue
        starts = edges[dark[edges + 1]] if dark[edges[0] + 1] else edges[1:][dark[edges[1:] + 1]]
        ends = edges[~dark[edges + 1]]
        pairs = [(a, b) for a in starts for b in ends[ends > a][:1]]
        a, b = max(pairs, key=lambda ab: ab[1] - ab[0])

        def cross(i, r=r):  # sub-pixel 0.5 crossing between columns i and i + 1
            return i + (0.5 - ratio[r, i]) / (ratio[r, i + 1] - ratio[r, i])

        rows.append(r)
        centres.append(0.5 * (cross(a) + cross(b)))
    slope = np.polyfit(rows, centres, 1)[0]
    return float(np.degrees(np.arctan(-slope)))


@pytest.mark.parametrize("roll", [10.0, -10.0, 4.0])
def test_rolled_projector_tilts_the_stripes_by_the_roll(roll):
    """On a plane square to the left camera the landmark leans by the projector's roll."""
    base = _scene("plane")
    tilts = []
    for r in (0.0, roll):
        w = World(_projector(base, roll_deg=r), 0, 0.5)
        cam = w.rig.left
        ratio = w.render_linear(cam, "pattern").mean(axis=2) / w.render_linear(cam, "white").mean(
            axis=2
        )
        tilts.append(_landmark_tilt_deg(ratio))
    assert abs(tilts[0]) < 0.3
    assert tilts[1] - tilts[0] == pytest.approx(roll, abs=0.3)


def test_projector_distortion_moves_slide_coordinates_radially():
    prof = RigProfile()
    k1 = 0.05
    p0 = build_rig(prof).projector
    p1 = build_rig(prof.model_copy(update={"projector": ProjectorSpec(distortion_k1=k1)})).projector
    rng = np.random.default_rng(0)
    X = rng.uniform([-500, -300, 1000], [500, 300, 1600], (400, 3))
    s0, r0, z0 = p0.project(X)
    s1, r1, z1 = p1.project(X)
    x, y = (s0 - 960) / p0.f, (r0 - 540) / p0.f
    g = 1 + k1 * (x * x + y * y)
    assert np.allclose(s1, 960 + (s0 - 960) * g, atol=1e-9) and np.allclose(
        r1, 540 + (r0 - 540) * g, atol=1e-9
    )
    assert np.array_equal(z0, z1)
    # at the slide's corner the shift is ~0.8 % of the radius
    corner = (np.hypot(960, 540) / p0.f) ** 2
    assert 0.15 < corner < 0.2
    # the rendered stripes follow: the plane's slide-coordinate pattern differs away from the centre
    base = _scene("plane")
    img0 = World(base, 0, TINY).render("left")
    img1 = World(_projector(base, distortion_k1=k1), 0, TINY).render("left")
    d = np.abs(img0.astype(int) - img1.astype(int)).mean(axis=2)
    H, W = d.shape
    assert d[:, : W // 8].mean() > 3 * d[H // 3 : 2 * H // 3, 7 * W // 16 : 9 * W // 16].mean()


def test_projector_fields_validate():
    ProjectorSpec(roll_deg=-10.0, distortion_k1=-0.05)
    with pytest.raises(ValueError, match="roll_deg"):
        ProjectorSpec(roll_deg=90.0)
    with pytest.raises(ValueError, match="distortion_k1"):
        ProjectorSpec(distortion_k1=1.0)


# ---------------------------------------------------------------- sensors ------------------
def test_per_camera_exposure_doubles_the_light_per_stop():
    light = {"exposure": 0.3}  # keep every pixel off the clip at +1 stop
    ref = World(_scene(light=light), 0, TINY)
    a_left, a_right = ref.render("left"), ref.render("right")
    for stops in (1.0, -1.0):
        w = World(
            _scene(light=light, sensor={"right": SensorOverride(exposure_stops=stops)}), 0, TINY
        )
        assert np.array_equal(w.render("left"), a_left), "the left camera must not change"
        b = w.render("right")
        la, lb = _linear(a_right), _linear(b)
        sel = (a_right > 40) & (a_right < 150) & (b < 250)
        assert sel.sum() > 5000
        assert lb[sel].sum() / la[sel].sum() == pytest.approx(2.0**stops, rel=0.04)


def test_per_camera_white_balance_blur_and_jpeg_quality():
    ref = World(_scene(light={"exposure": 0.5}), 0, TINY)
    a = ref.render("right")
    w = World(
        _scene(
            light={"exposure": 0.5},
            sensor={
                "right": SensorOverride(
                    white_balance=(1.25, 1.0, 0.8), blur_px=2.0, jpeg_quality=60
                )
            },
        ),
        0,
        TINY,
    )
    b = w.render("right")
    sel = (a > 30).all(axis=2) & (a < 180).all(axis=2)
    la, lb = _linear(a), _linear(b)
    gain = [lb[..., c][sel].sum() / la[..., c][sel].sum() for c in (2, 1, 0)]  # BGR -> R, G, B
    # blur moves light between pixels, so compare the channels' ratios
    assert gain[0] / gain[1] == pytest.approx(1.25, rel=0.05)
    assert gain[2] / gain[1] == pytest.approx(0.8, rel=0.05)
    # blur: less stripe detail
    g_a, g_b = a.mean(axis=2), b.mean(axis=2)
    assert np.abs(np.diff(g_b, axis=1)).mean() < 0.6 * np.abs(np.diff(g_a, axis=1)).mean()
    # JPEG quality: a smaller file than the shared quality 93 gives the same image
    assert len(w.encode(b, "right")) < 0.7 * len(w.encode(b, "left"))
    with pytest.raises(ValueError, match="white_balance"):
        SensorOverride(white_balance=(0.0, 1.0, 1.0))


@pytest.mark.parametrize("output,suffix,top", [("tiff12", ".tif", 4095), ("png16", ".png", 65535)])
def test_high_bit_depth_capture_folder(tmp_path, output, suffix, top):
    cfg = _scene(sensor={"output": output})
    cap = simulate(cfg, tmp_path / "c", scale=TINY, calibration=False)
    assert cap.verify() == []
    assert cap.left_path.name == f"left{suffix}" and cap.right_path.name == f"right{suffix}"
    assert cap.side_path.name == "side.jpg"
    for role in ("left", "right"):
        img = read_image(cap.image_path(role), grey=False)
        assert img.dtype == np.uint16 and img.shape == (500, 752, 3)
        assert img.max() <= top and img.max() > 0.6 * top
        assert len(np.unique(img)) > 600  # more levels than 8 bits hold
        assert CaptureFolder(cap.path).read(role).dtype == np.uint16
    # the same light as the JPEG: the tone curve is shared, only the depth differs
    jpg = read_image(simulate(_scene(), tmp_path / "j", scale=TINY, calibration=False).left_path)
    hi = read_image(cap.left_path).astype(np.float64) * (255.0 / top)
    sel = (jpg > 20) & (jpg < 230)
    assert np.abs(hi[sel] - jpg[sel]).mean() < 2.0


def test_default_output_stays_jpeg(tmp_path):
    cap = simulate(_scene(), tmp_path / "c", scale=TINY, calibration=False)
    assert [cap.frames[r]["file"] for r in ("left", "right", "side")] == [
        "left.jpg",
        "right.jpg",
        "side.jpg",
    ]


# ---------------------------------------------------------------- slides -------------------
@pytest.mark.parametrize("white", [0.3, 0.4, 0.5, 0.6, 0.7])
@pytest.mark.parametrize("period", [8, 10, 12, 13, 24])
@pytest.mark.parametrize("lw", [1.0, 2.5, 4.0])
def test_slide_duty_cycle_and_landmark(white, period, lw):
    p = StripePattern(period_px=period, white_fraction=white, landmark_width_periods=lw)
    row = render_slide(p)[0] > 0
    # runs of the slide image
    edges = np.flatnonzero(np.diff(row.astype(int))) + 1
    bounds = np.concatenate([[0], edges, [len(row)]])
    runs = [(bool(row[a]), a, b) for a, b in zip(bounds[:-1], bounds[1:])]
    inner = runs[1:-1]  # the slide's ends cut a stripe
    blacks = [b - a for w, a, b in inner if not w]
    whites = [b - a for w, a, b in inner if w]
    lo, hi = landmark_columns(p)
    assert max(blacks) == hi - lo and blacks.count(hi - lo) == 1, (
        "the landmark is THE widest black stripe"
    )
    regular = [b for b in blacks if b != hi - lo]
    assert set(regular) == {p.black_px} and set(whites) == {period - p.black_px}
    assert (hi - lo) >= 1.5 * p.black_px
    assert abs(p.black_px - (1 - white) * period) <= 0.5
    # the renderer's analytic white intervals are exactly the slide image's white runs
    iv = white_intervals(p)
    assert np.array_equal(iv, np.array([(a, b) for w, a, b in runs if w], dtype=float))


def test_duty_cycle_analytic_and_image_slides_render_alike():
    base = _scene("plane")
    rig = base.rig.model_copy(update={"pattern": StripePattern(period_px=10, white_fraction=0.4)})
    cfg = base.model_copy(update={"rig": rig})
    w = World(cfg, 0, TINY)
    cam = w.rig.left
    analytic = w.render_linear(cam, "pattern").mean(axis=2)
    sampled = w.render_linear(cam, render_slide(rig.pattern)).mean(axis=2)
    hit = (w.trace(cam).tri >= 0).reshape(analytic.shape)
    # the sampled slide aliases at this scale (a pixel covers ~2.4 slide px); over a few
    # periods both give the same light, and the same landmark
    smooth = [cv2.GaussianBlur(a, (0, 0), 6.0) for a in (analytic, sampled)]
    inner = cv2.erode(hit.astype(np.uint8), np.ones((31, 31), np.uint8)).astype(bool)
    assert np.abs(smooth[0] - smooth[1])[inner].mean() < 0.02 * analytic[hit].mean()
    rows = inner.any(axis=1)
    dark = [
        np.argmin(cv2.GaussianBlur(a, (0, 0), 3.0)[rows].mean(axis=0)[100:-100])
        for a in (analytic, sampled)
    ]
    assert abs(dark[0] - dark[1]) <= 1
    ratio = analytic[hit].mean() / w.render_linear(cam, "white").mean(axis=2)[hit].mean()
    assert ratio == pytest.approx(0.4, abs=0.04)  # 40 % of the light of a white slide


# ---------------------------------------------------------------- true calibration ---------
def test_true_calibration_reprojects_like_the_renderer(tmp_path):
    cfg = _projector(_scene(), roll_deg=3.0)
    cap = simulate(cfg, tmp_path / "c", scale=TINY, calibration=False)
    world = World(cfg, 0, TINY)
    calib = true_calibration(cap.path)
    from_world = true_calibration(world)
    for name in ("K1", "D1", "K2", "D2", "R", "T", "R1", "R2", "P1", "P2", "Q"):
        assert np.array_equal(getattr(calib, name), getattr(from_world, name)), name
    assert calib.image_size == (752, 500) and calib.rectify_alpha == 0.0 and calib.rms_px == 0.0
    t = load_truth(cap.path)
    rows, cols = np.nonzero(t.visible)
    sel = np.random.default_rng(0).choice(len(rows), 3000, replace=False)
    X = t.points[rows[sel], cols[sel]].astype(np.float64)
    L, Rc = world.rig.left, world.rig.right
    Xw = X @ L.R + L.C  # left camera frame -> rig frame
    uvl, _ = cv2.projectPoints(X, np.zeros(3), np.zeros(3), calib.K1, calib.D1)
    cl, rl, _ = L.project(Xw)
    assert np.abs(uvl.reshape(-1, 2) - np.column_stack([cl, rl])).max() < 0.01
    uvr, _ = cv2.projectPoints(X, cv2.Rodrigues(calib.R)[0], calib.T, calib.K2, calib.D2)
    cr, rr, _ = Rc.project(Xw)
    assert np.abs(uvr.reshape(-1, 2) - np.column_stack([cr, rr])).max() < 0.01
    # rectified, the renderer's left and right pixels of one point share a row
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-14)
    ql = undistort_points(
        np.column_stack([cl, rl])[:, None], calib.K1, calib.D1, calib.R1, calib.P1, criteria=crit
    )
    qr = undistort_points(
        np.column_stack([cr, rr])[:, None], calib.K2, calib.D2, calib.R2, calib.P2, criteria=crit
    )
    assert np.abs(ql[:, 0, 1] - qr[:, 0, 1]).max() < 0.01
    # a folder without a rig profile is refused with a message naming it
    with pytest.raises(Exception, match="rig.json"):
        true_calibration(tmp_path)


# ---------------------------------------------------------------- matrix -------------------
def test_matrix_cases_are_named_validated_and_distinct():
    cases = matrix_cases()
    assert set(cases) == set(MATRIX_NOTES)
    assert len(cases) >= 35
    base = named_scene("default").model_dump()
    seen = set()
    for name, cfg in cases.items():
        assert re.fullmatch(r"[a-z0-9][a-z0-9.+-]{1,15}", name), name
        assert cfg.name == name
        assert SceneConfig.model_validate_json(cfg.model_dump_json()) == cfg
        dump = cfg.model_dump()
        dump.pop("name")
        key = repr(dump)
        if name != "landmark-1.5":  # the default slide's landmark, listed to complete the series
            assert key not in seen, f"{name} duplicates another case"
        seen.add(key)
        if name not in ("black-backdrop", "ptotic", "landmark-1.5"):
            assert dump != {k: v for k, v in base.items() if k != "name"}, f"{name} changes nothing"
    for w in np.arange(1.0, 4.01, 0.5):
        assert cases[f"landmark-{w:.1f}"].rig.pattern.landmark_width_periods == w
    g = cases["toe-in-30"].rig.geometry
    assert g.baseline_mm / 2 / np.tan(np.radians(g.toe_in_deg)) == pytest.approx(
        g.standoff_mm, rel=0.01
    )


@pytest.mark.slow
def test_every_matrix_case_renders():
    """Every case renders: stripes on the subject, a consistent truth. (The half-size renders
    ``tests/recon/test_matrix.py`` reconstructs, from the render cache: rendered once.)"""
    from tests.fixtures_sim import cached_capture

    for name, cfg in matrix_cases().items():
        cap = CaptureFolder(cached_capture(cfg, 0, 0.5, calibration=False))
        assert cap.verify() == [], name
        t = load_truth(cap.path)
        img = cap.read("left")
        assert img.shape == t.visible.shape, name
        assert t.visible.sum() > 0.08 * t.visible.size, name
        # blur is in rendered pixels: a camera out of focus by 2 px or more blurs the half-size
        # stripes (period ~5 px) to little contrast; those cases are meant for full size
        if cfg.sensor.blur_px < 2.0:
            assert _modulation(img, t.visible) > 0.1, f"{name}: no stripes on the subject"
        has = np.isfinite(t.points[..., 0])
        assert not (t.visible & ~has).any(), name
        rows, cols = np.nonzero(t.visible)
        sel = np.random.default_rng(0).choice(len(rows), 500, replace=False)
        uv, _ = cv2.projectPoints(
            t.points[rows[sel], cols[sel]].astype(np.float64), np.zeros(3), np.zeros(3), t.K1, t.D1
        )
        assert np.abs(uv.reshape(-1, 2) - np.column_stack([cols[sel], rows[sel]])).max() < 0.01, (
            name
        )
        assert t.face_roi.any() and not t.face_roi[t.face_part > 0].any(), name
        # the breast landmarks are in frame for both cameras
        W, H = t.image_size
        names = ("sternal_notch", "nipple_left", "nipple_right", "imf_left", "imf_right")
        lm = np.array([t.landmarks[k] for k in names])
        for R, T, K, D in ((np.eye(3), np.zeros(3), t.K1, t.D1), (t.R, t.T, t.K2, t.D2)):
            uv, _ = cv2.projectPoints(lm, cv2.Rodrigues(R)[0], T, K, D)
            uv = uv.reshape(-1, 2)
            assert ((uv > 0.03 * np.array([W, H])) & (uv < 0.97 * np.array([W, H]))).all(), name
