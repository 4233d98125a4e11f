"""Benchmark: the reconstruction pipeline, files in to mesh out, against a tuned OpenCV StereoSGBM.

Usage::

    .venv/bin/python bench/bench_pipeline.py [--quick] [--repeats 5] [--scene default]
        [--heldout-scene hard --heldout-seed 3] [--sgbm-config MODE:BLOCK:PSCALE:UNIQ]
        [--no-peer] [--no-scaling]

What it measures (on the virtual rig's rendered captures, calibrations estimated from their
chessboards; renders are cached under ``bench/out/renders``):

1. **SGBM sweep**, on a held-out scene (``hard``, seed 3, rendered at scale 0.5: another
   subject, skin and seed than the timing scene): block size 3..21, the 5-path, 3-way and
   8-path (``HH``) modes, P1/P2 = (8, 32) * b^2 times 0.25..4, uniqueness 0..15. Stage A
   sweeps mode x block (P1/P2 x 1, uniqueness 10); stage B sweeps P1/P2 x uniqueness for
   the best block of each mode; stage C goes past the grid (P1/P2 down to x 1/16,
   uniqueness up to 25) where a mode's best sits on its edge. The kept configuration has
   the lowest breast-ROI mean error among those that cover at least ``--min-roi-coverage``
   (60 %) of the ROI. It is then carried to full size on the held-out scene rendered at
   scale 1, as it is and with its block and / or its speckle filter (window area, left-right
   tolerance) scaled with the image, and the best of these goes on. The 8-path mode keeps two int16
   W x H x D volumes (~13 GB at full size with the whole-scene range): configurations over
   ``--max-hh-gb`` are passed over there.
2. **Fair conditions** for the peer: the same lit mask for both methods
   (:func:`sgbm_peer.lit_mask`: local max - min contrast over ~2 stripe periods above 0.2 of
   its 99th percentile, eroded back by the same window; SGBM keeps disparities inside it, our
   vertices are projected into it); SGBM's disparity range is the true one of the whole
   scene in the rectified frame, the visible torso *and* the backdrop cloth behind it, plus
   5 % margin, in steps of 16 (a torso-only range is shown beside it, as the range an
   operator could not know); SGBM disparities become points with the rectification's ``Q``
   (``cv2.reprojectImageTo3D``) and go back to the original left camera frame (``R1^T``).
3. **Timing**, 3008 x 2000, files in to PLY out, each method in a fresh child process,
   alternated, ``--repeats`` times: median (and fastest) wall time, peak memory (the child's
   own VmHWM).
   SGBM's time includes reading the images, the rectification maps, the lit mask, the
   remap, the matching and the reprojection. Ratio ours / SGBM (target <= 1/2, goal <= 1/3).
4. **Accuracy**, both the same way: point-to-triangle distance to the true surface
   (:func:`bctscan.assess.surface_accuracy`): mean, p95, breast-ROI mean, coverage.
5. **Scaling** of ours: 1504 x 1000 (the sim at scale 0.5), 3008 x 2000 and 6016 x 4000 (the
   scale-1 images resized x2, the calibration scaled to match): seconds per megapixel.

Targets: <= 5 s and <= 2.5 GB for the 3008 x 2000 pair. Prints tables (and writes
them as JSON to ``bench/out/bench_pipeline.json``); exits 0 (2 if a given 8-path configuration
would not fit in ``--max-hh-gb``).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
HERE = Path(__file__).resolve().parent
OUT = HERE / "out"
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(HERE))

from sgbm_peer import SgbmConfig  # noqa: E402

_CHILD = r"""
import json, sys, time
# The peak RSS of a child started by fork+exec starts at the parent's RSS (Linux keeps the
# high-water mark across exec): reset it, then read VmHWM at the end.
try:
    with open("/proc/self/clear_refs", "w") as fh:
        fh.write("5")
except OSError:
    pass
t0 = time.perf_counter()
from bctscan.calib import StereoCalibration
from bctscan.recon import reconstruct_files
t_import = time.perf_counter() - t0
left, right, calib, out = sys.argv[1:5]
t1 = time.perf_counter()
rec = reconstruct_files(left, right, StereoCalibration.load(calib))
rec.save_ply(out)
t2 = time.perf_counter()
import resource
peak_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
try:
    with open("/proc/self/status") as fh:
        peak_kb = next(int(l.split()[1]) for l in fh if l.startswith("VmHWM:"))
except (OSError, StopIteration):
    pass
print(json.dumps({"seconds": t2 - t1, "import_s": t_import, "timings": rec.timings,
                  "points": rec.n_points, "triangles": rec.n_triangles, "maxrss_kb": peak_kb}))
"""

#: Stage A of the sweep (mode x block at the default P1/P2 and uniqueness 10), and stage B.
FULL_SWEEP = {
    "blocks": list(range(3, 22, 2)),
    "modes": ["SGBM", "3WAY", "HH"],
    "p_scales": [0.25, 0.5, 1.0, 2.0, 4.0],
    "uniqueness": [0, 5, 10, 15],
}
QUICK_SWEEP = {
    "blocks": [3, 5, 9],
    "modes": ["SGBM", "3WAY", "HH"],
    "p_scales": [0.5, 1.0, 2.0],
    "uniqueness": [10, 15],
}


def _child_error(res) -> str:
    lines = res.stderr.strip().splitlines() if res.stderr else []
    return lines[-1] if lines else f"exit status {res.returncode}"


def run_ours(left: Path, right: Path, calib_path: Path, out: Path) -> dict:
    """Run the pipeline in a fresh interpreter: files in, PLY out; wall time and peak RSS."""
    res = subprocess.run(
        [sys.executable, "-c", _CHILD, str(left), str(right), str(calib_path), str(out)],
        capture_output=True,
        text=True,
        env=dict(os.environ),
        check=False,
    )
    if res.returncode != 0:
        raise RuntimeError(f"pipeline failed: {_child_error(res)}")
    return json.loads(res.stdout.strip().splitlines()[-1])


def run_sgbm_child(left: Path, right: Path, calib_path: Path, cfg: SgbmConfig, out: Path) -> dict:
    """Run the SGBM peer in a fresh interpreter: files in, points PLY out; wall time, peak RSS."""
    cfg_path = out.with_suffix(".json")
    cfg_path.write_text(cfg.to_json())
    res = subprocess.run(
        [
            sys.executable,
            str(HERE / "sgbm_peer.py"),
            str(left),
            str(right),
            str(calib_path),
            str(cfg_path),
            str(out),
        ],
        capture_output=True,
        text=True,
        env=dict(os.environ),
        check=False,
    )
    if res.returncode != 0:
        raise RuntimeError(f"SGBM peer failed: {_child_error(res)}")
    return json.loads(res.stdout.strip().splitlines()[-1])


def scaled_calibration(cal, s: float):
    """The calibration of images resized by ``s`` (pixel centres at integers)."""
    from bctscan.calib import StereoCalibration

    def k(K):
        K = K.copy()
        K[0, 0] *= s
        K[1, 1] *= s
        K[0, 2] = s * K[0, 2] + 0.5 * (s - 1)
        K[1, 2] = s * K[1, 2] + 0.5 * (s - 1)
        return K

    w, h = cal.image_size
    return StereoCalibration(
        image_size=(int(round(w * s)), int(round(h * s))),
        K1=k(cal.K1),
        D1=cal.D1,
        K2=k(cal.K2),
        D2=cal.D2,
        R=cal.R,
        T=cal.T,
        R1=cal.R1,
        R2=cal.R2,
        P1=cal.P1,
        P2=cal.P2,
        Q=cal.Q,
        rms_px=cal.rms_px,
    )


def ensure_capture(scene: str, scale: float, seed: int = 0) -> Path:
    """A rendered capture folder, cached (see ``tests/fixtures_sim.py``)."""
    from fixtures_sim import cached_capture

    return cached_capture(scene, seed, scale)


def load_points(path: Path) -> np.ndarray:
    """Vertices of a PLY (mesh or point cloud), float64."""
    import trimesh

    return np.asarray(trimesh.load(path, process=False).vertices, np.float64)


def in_lit_mask(points: np.ndarray, cal, lit: np.ndarray) -> np.ndarray:
    """Which left-camera-frame points project (calibrated K1, D1) into the lit mask."""
    import cv2

    uv, _ = cv2.projectPoints(points.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), cal.K1, cal.D1)
    uv = np.rint(uv.reshape(-1, 2)).astype(np.int64)
    h, w = lit.shape
    ok = (uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h)
    out = np.zeros(len(points), bool)
    out[ok] = lit[uv[ok, 1], uv[ok, 0]] > 0
    return out


class Scene:
    """One capture prepared for SGBM evaluation: images, calibration, rectified pair, lit mask,
    true disparity range, truth and its closest-point query."""

    def __init__(self, cap: Path):
        import cv2
        import sgbm_peer as sp
        from fixtures_calib import calibrate_capture

        from bctscan.assess import MeshQuery
        from bctscan.io import read_image
        from bctscan.recon import rectification, rectify
        from bctscan.sim import load_truth

        self.cap = cap
        self.cal = calibrate_capture(cap)
        self.truth = load_truth(cap)
        self.rect = rectification(self.cal)
        self.left = read_image(cap / "left.jpg", grey=True)
        self.right = read_image(cap / "right.jpg", grey=True)
        self.lit = sp.lit_mask(self.left)
        self.rectified = (
            rectify(self.left, self.rect, "left", interpolation=cv2.INTER_LINEAR),
            rectify(self.right, self.rect, "right", interpolation=cv2.INTER_LINEAR),
            rectify(self.lit, self.rect, "left", interpolation=cv2.INTER_NEAREST),
        )
        self.d_range = sp.true_disparity_range(
            self.truth, self.rect, sp.backdrop_points(cap, self.truth)
        )
        self.query = MeshQuery(self.truth.vertices, self.truth.faces, what="truth mesh")
        vis = np.asarray(self.truth.visible, bool)
        self.lit_on_visible = float((self.lit[vis] > 0).mean())
        self.lit_on_subject = float(
            self.lit[np.isfinite(self.truth.points).all(-1)].sum() / max(1, self.lit.sum())
        )

    @property
    def width(self) -> int:
        return int(self.cal.image_size[0])

    @property
    def height(self) -> int:
        return int(self.cal.image_size[1])

    def search(self, which: str = "scene") -> tuple[int, int]:
        import sgbm_peer as sp

        return sp.search_range(self.d_range[which])

    def evaluate(self, cfg: SgbmConfig, max_vertices: int) -> dict:
        """Run ``cfg`` in process on the prepared pair; accuracy row."""
        import sgbm_peer as sp

        from bctscan.assess import surface_accuracy

        times: dict = {}
        pts = sp.sgbm_points(
            self.left, self.right, self.rect, cfg, self.lit, rectified=self.rectified, times=times
        )
        row = {
            "config": cfg.label,
            "cfg": asdict(cfg),
            "sgbm_s": times["match"],
            "points": int(len(pts)),
        }
        if len(pts) == 0:
            return {
                **row,
                "mean": np.nan,
                "p95": np.nan,
                "mean_roi": np.nan,
                "coverage": 0.0,
                "coverage_roi": 0.0,
                "n_gross": 0,
            }
        rep = surface_accuracy(pts, self.truth, max_vertices=max_vertices, query=self.query)
        return {**row, **_report_numbers(rep)}


def _report_numbers(rep) -> dict:
    return {
        "mean": rep.mean,
        "p95": rep.p95,
        "mean_roi": rep.mean_roi,
        "max_roi": rep.max_roi,
        "coverage": rep.coverage,
        "coverage_roi": rep.coverage_roi,
        "n_gross": rep.n_gross,
        "n_evaluated": rep.n_evaluated,
    }


def _rank(rows: list[dict], min_cov: float) -> list[dict]:
    """Rows meeting the ROI coverage floor by ROI mean error, then the rest by coverage."""
    ok = [r for r in rows if r["coverage_roi"] >= min_cov and np.isfinite(r["mean_roi"])]
    rest = [r for r in rows if r not in ok]
    return sorted(ok, key=lambda r: r["mean_roi"]) + sorted(rest, key=lambda r: -r["coverage_roi"])


def _fmt_row(i, r, mark=""):
    return (
        f"| {i} | {r['config']}{mark} | {r.get('stage', '')} | {r['sgbm_s']:.2f} | {r['points']} | "
        f"{r['mean']:.2f} | {r['p95']:.2f} | {r['mean_roi']:.3f} | {100 * r['coverage']:.1f}% | "
        f"{100 * r['coverage_roi']:.1f}% | {r['n_gross']} |"
    )


_SWEEP_HEAD = (
    "| # | config | stage | match s | points | mean mm | p95 mm | ROI mean mm | coverage | ROI "
    "coverage "
    "| > 5 mm |\n" + "|---" * 11 + "|"
)


def sweep(
    scene: Scene, grid: dict, min_cov: float, max_vertices: int = 100_000
) -> tuple[SgbmConfig, list[dict]]:
    """Stage A: mode x block; stage B: P1/P2 x uniqueness for the best block of each mode;
    stage C: past the grid's edge where a mode's best sits on it.

    Every mode gets its own stages B and C: the 8-path mode may not fit in memory at full
    size, and the next best mode must then be tuned as well. Stage C tries half and a quarter
    of the smallest P1/P2 scaling and uniqueness 5 and 10 above the largest, when the mode's
    best uses that smallest scaling or largest uniqueness (the optimum may lie beyond).
    Prints each row as it is measured.
    """
    dmin, num = scene.search("scene")
    base = SgbmConfig(
        min_disparity=dmin,
        num_disparities=num,
        uniqueness=10,
        p_scale=1.0,
        speckle_window=int(round(100 * (scene.width / 3008) ** 2)),
    )
    rows: list[dict] = []
    seen: set = set()

    def run(cfg: SgbmConfig, stage: str):
        if cfg in seen:
            return
        seen.add(cfg)
        r = scene.evaluate(cfg, max_vertices)
        r["stage"] = stage
        rows.append(r)
        print(_fmt_row(len(rows), r), flush=True)

    print(_SWEEP_HEAD, flush=True)
    for mode in grid["modes"]:
        for b in grid["blocks"]:
            run(replace(base, mode=mode, block=b), "A")
    finalists = [
        _rank([r for r in rows if r["cfg"]["mode"] == m], min_cov)[0] for m in grid["modes"]
    ]
    for f in finalists:
        c = SgbmConfig(**f["cfg"])
        for s in grid["p_scales"]:
            for u in grid["uniqueness"]:
                run(replace(c, p_scale=s, uniqueness=u), "B")
    p_lo, u_hi = min(grid["p_scales"]), max(grid["uniqueness"])
    for m in grid["modes"]:
        c = SgbmConfig(**_rank([r for r in rows if r["cfg"]["mode"] == m], min_cov)[0]["cfg"])
        ps = [c.p_scale] + ([p_lo / 2, p_lo / 4] if c.p_scale == p_lo else [])
        us = [c.uniqueness] + ([u_hi + 5, u_hi + 10] if c.uniqueness == u_hi else [])
        for s in ps:
            for u in us:
                run(replace(c, p_scale=s, uniqueness=u), "C")
    best = _rank(rows, min_cov)[0]
    return SgbmConfig(**best["cfg"]), rows


def _range_text(d_range: dict) -> str:
    t, b = d_range["torso"], d_range["backdrop"]
    back = (
        "not in view"
        if b is None
        else (f"{b[0]:.1f}" if abs(b[1] - b[0]) < 0.05 else f"{b[0]:.1f}..{b[1]:.1f}")
    )
    return f"true disparity, rectified frame: torso {t[0]:.1f}..{t[1]:.1f} px, backdrop {back} px"


def parse_config(text: str) -> SgbmConfig:
    """``MODE:BLOCK:PSCALE:UNIQ`` (e.g. ``HH:5:1:10``) -> config (range set later)."""
    mode, block, ps, u = text.split(":")
    return SgbmConfig(mode=mode.upper(), block=int(block), p_scale=float(ps), uniqueness=int(u))


def _median(runs: list[dict], key: str = "seconds") -> float:
    return float(statistics.median(r[key] for r in runs))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__.splitlines()[0],
        epilog="Full run: ~35 min on 2 busy cores (sweep ~11 min; new renders ~3 min when "
        "the renderer changed); --quick: ~10 min.",
    )
    ap.add_argument(
        "--scene",
        default="default",
        help="timing scene, rendered at full size, seed 0 (default: default)",
    )
    ap.add_argument(
        "--capture", type=Path, help="use this capture folder (3008x2000) as the timing scene"
    )
    ap.add_argument(
        "--heldout-scene", default="hard", help="scene the SGBM sweep is tuned on (default: hard)"
    )
    ap.add_argument("--heldout-seed", type=int, default=3, help="its seed (default: 3)")
    ap.add_argument(
        "--sweep-scale",
        type=float,
        default=0.5,
        help="render scale of the sweep scene (default: 0.5)",
    )
    ap.add_argument(
        "--min-roi-coverage",
        type=float,
        default=0.6,
        help="ROI coverage a configuration needs to be kept (default: 0.6)",
    )
    ap.add_argument(
        "--sgbm-config",
        metavar="MODE:BLOCK:PSCALE:UNIQ",
        help="skip the sweep and use this full-size SGBM configuration (e.g. 3WAY:11:1:10)",
    )
    ap.add_argument(
        "--repeats",
        type=int,
        help="timed runs of each method (median reported; default: 5, --quick: 3)",
    )
    ap.add_argument(
        "--max-hh-gb",
        type=float,
        default=6.0,
        help="largest 8-path (HH) cost volume allowed at full size, GB (default: 6)",
    )
    ap.add_argument("--quick", action="store_true", help="smaller sweep, no 6016x4000 case")
    ap.add_argument("--no-peer", action="store_true", help="ours only: no sweep, no SGBM")
    ap.add_argument(
        "--no-scaling", action="store_true", help="skip the 1504x1000 / 6016x4000 scaling table"
    )
    ap.add_argument(
        "--cache",
        type=Path,
        default=OUT / "renders",
        help="render cache (default: bench/out/renders; BCTSCAN_TEST_CACHE overrides)",
    )
    args = ap.parse_args(argv)
    if args.repeats is None:
        args.repeats = 3 if args.quick else 5
    os.environ.setdefault("BCTSCAN_TEST_CACHE", str(args.cache))
    OUT.mkdir(parents=True, exist_ok=True)
    record: dict = {
        "args": {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()}
    }

    import cv2
    from fixtures_calib import calibrate_capture

    from bctscan.assess import surface_accuracy
    from bctscan.sim import load_truth

    cap = args.capture or ensure_capture(args.scene, 1.0)
    cal = calibrate_capture(cap)
    truth = load_truth(cap)
    tmp = Path(tempfile.mkdtemp(prefix="bctscan-bench-"))
    cal_path = tmp / "calib.json"
    cal.save(cal_path)
    left, right = cap / "left.jpg", cap / "right.jpg"
    print(
        f"capture {cap}  ({cal.image_size[0]}x{cal.image_size[1]}, calibration estimated, rms "
        f"{cal.rms_px:.3f} px)"
    )
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f}", flush=True)

    # ---- 1. SGBM sweep on the held-out scene
    cfg_full = None
    if not args.no_peer:
        if args.sgbm_config:
            cfg_full = parse_config(args.sgbm_config)
            print(f"\nSGBM configuration given: {cfg_full.label} (no sweep)")
        else:
            grid = QUICK_SWEEP if args.quick else FULL_SWEEP
            held = Scene(ensure_capture(args.heldout_scene, args.sweep_scale, args.heldout_seed))
            dmin, num = held.search("scene")
            print(
                f"\n== SGBM sweep on the held-out scene: {args.heldout_scene}, seed "
                f"{args.heldout_seed}, "
                f"{held.width}x{held.height} =="
            )
            print(f"{_range_text(held.d_range)} -> search {dmin}..{dmin + num} ({num})")
            print(
                f"lit mask: {100 * held.lit.mean():.1f}% of the image, "
                f"{100 * held.lit_on_visible:.2f}% of the "
                f"visible truth inside it, {100 * held.lit_on_subject:.1f}% of it on the subject"
            )
            from bctscan.recon import reconstruct_files

            rec = reconstruct_files(held.cap / "left.jpg", held.cap / "right.jpg", held.cal)
            ref = _report_numbers(surface_accuracy(rec.vertices, held.truth, query=held.query))
            print(
                f"(ours on this scene: mean {ref['mean']:.3f} mm, ROI mean {ref['mean_roi']:.3f} "
                "mm, coverage "
                f"{100 * ref['coverage']:.1f}%, ROI {100 * ref['coverage_roi']:.1f}%)"
            )
            print(
                f"selection: lowest ROI mean error among configurations covering >= "
                f"{100 * args.min_roi_coverage:.0f}% of the ROI (errors over a deterministic "
                "subsample of at most "
                "100000 points, coverage over all)",
                flush=True,
            )
            t0 = time.perf_counter()
            best, rows = sweep(held, grid, args.min_roi_coverage)
            print(
                f"best on the held-out scene: {best.label}  (sweep {time.perf_counter() - t0:.0f} "
                f"s, {len(rows)} "
                "configurations)",
                flush=True,
            )
            record["sweep"] = {
                "scene": f"{args.heldout_scene} seed {args.heldout_seed} x{args.sweep_scale:g}",
                "rows": rows,
                "best": asdict(best),
                "ours": ref,
                "lit_on_visible": held.lit_on_visible,
                "d_range": held.d_range,
            }
            # carry it to full size: as it is, or with its block and / or speckle filter scaled
            # with the image
            s = 1.0 / args.sweep_scale
            big = Scene(ensure_capture(args.heldout_scene, 1.0, args.heldout_seed))
            dmin, num = big.search("scene")
            ranked = [SgbmConfig(**r["cfg"]) for r in _rank(rows, args.min_roi_coverage)]
            print(
                f"\n== carried to full size on the held-out scene ({big.width}x{big.height}, "
                f"search {dmin}..{dmin + num}) =="
            )
            print(_SWEEP_HEAD)
            trans, too_big = [], []
            for c in ranked:
                cands = [
                    replace(
                        c.at_scale(s, block=sb, speckle=ss), min_disparity=dmin, num_disparities=num
                    )
                    for sb in (True, False)
                    for ss in (True, False)
                ]
                fits = [
                    x for x in cands if x.hh_bytes(big.width, big.height) <= args.max_hh_gb * 1e9
                ]
                if not fits:
                    too_big.append((c.label, cands[0].hh_bytes(big.width, big.height) / 1e9))
                    continue
                if too_big:
                    names = ", ".join(lab for lab, _ in too_big[:3]) + (
                        ", ..." if len(too_big) > 3 else ""
                    )
                    print(
                        f"(skipped {len(too_big)} better-ranked 8-path configurations, {names}: "
                        "their cost volume at full size needs "
                        f"{too_big[0][1]:.0f} GB > --max-hh-gb {args.max_hh_gb:g})"
                    )
                cands = fits
                for x in dict.fromkeys(cands):
                    r = big.evaluate(x, 400_000)
                    r["stage"] = "full"
                    r["config"] += f" speckle {x.speckle_window}, lr {x.disp12_max_diff}"
                    trans.append(r)
                    print(_fmt_row(len(trans), r), flush=True)
                break
            cfg_full = SgbmConfig(**_rank(trans, args.min_roi_coverage)[0]["cfg"])
            record["transfer"] = trans
            del big, held
        print(f"SGBM configuration for the timing scene: {cfg_full.label}", flush=True)

    # ---- 2./3. timing scene: same lit mask, whole-scene disparity range, alternated timed runs
    timing = Scene(cap) if cfg_full is not None else None
    peers: dict[str, SgbmConfig] = {}
    if timing is not None:
        for which, name in (("scene", "SGBM"), ("torso", "SGBM torso range")):
            dmin, num = timing.search(which)
            peers[name] = replace(cfg_full, min_disparity=dmin, num_disparities=num)
        gb = peers["SGBM"].hh_bytes(timing.width, timing.height) / 1e9
        if gb > args.max_hh_gb:
            print(
                f"{cfg_full.label}: the 8-path cost volume would need {gb:.1f} GB > --max-hh-gb "
                f"{args.max_hh_gb:g}"
            )
            return 2
        print(
            f"\n{_range_text(timing.d_range)}; SGBM searches "
            + ", ".join(
                f"{n}: {c.min_disparity}..{c.min_disparity + c.num_disparities}"
                for n, c in peers.items()
            )
        )
        print(
            f"lit mask: {100 * timing.lit.mean():.1f}% of the image, "
            f"{100 * timing.lit_on_visible:.2f}% of the "
            f"visible truth inside it, {100 * timing.lit_on_subject:.1f}% of it on the subject"
        )
    runs: dict[str, list[dict]] = {"ours": [], **{n: [] for n in peers}}
    print(
        f"\ntimed runs (fresh process each, alternated, {args.repeats} repeats; load average "
        f"{os.getloadavg()[0]:.2f}) ...",
        flush=True,
    )
    for i in range(args.repeats):
        runs["ours"].append(run_ours(left, right, cal_path, tmp / f"ours{i}.ply"))
        for name, c in peers.items():
            runs[name].append(
                run_sgbm_child(left, right, cal_path, c, tmp / f"{name.replace(' ', '_')}{i}.ply")
            )
        print(
            "  "
            + "  ".join(f"{k} {v[-1]['seconds']:.2f} s" for k, v in runs.items())
            + f"  (load average {os.getloadavg()[0]:.2f})",
            flush=True,
        )

    ours = runs["ours"][0]
    verts = load_points(tmp / "ours0.ply")
    rep = surface_accuracy(verts, truth)
    print("\n== ours, files in -> mesh out ==")
    t_ours = _median(runs["ours"])
    mem_ours = max(r["maxrss_kb"] for r in runs["ours"]) / 1024**2
    print(
        f"wall {t_ours:.2f} s median of {args.repeats} (target <= 5 s), peak memory {mem_ours:.2f} "
        "GB "
        "(target <= 2.5 GB)"
    )
    print(f"{ours['points']} points, {ours['triangles']} triangles")
    print("per stage (s, both images together; threads overlap them; first run):")
    for k, v in ours["timings"].items():
        print(f"  {k:<14}{v:8.3f}")
    print(rep.format())
    record["ours"] = {"runs": runs["ours"], "report": _report_numbers(rep)}

    if peers:
        inside = in_lit_mask(verts, cal, timing.lit)
        rep_m = rep if inside.all() or not inside.any() else surface_accuracy(verts[inside], truth)
        print(f"our vertices inside the lit mask: {100 * inside.mean():.2f}%")
        cols = {
            "ours": (rep_m, t_ours, mem_ours, len(verts), min(r["seconds"] for r in runs["ours"]))
        }
        for name, c in peers.items():
            pts = load_points(tmp / f"{name.replace(' ', '_')}0.ply")
            pr = surface_accuracy(pts, truth, max_vertices=400_000)
            cols[name] = (
                pr,
                _median(runs[name]),
                max(r["maxrss_kb"] for r in runs[name]) / 1024**2,
                len(pts),
                min(r["seconds"] for r in runs[name]),
            )
            print(
                f"\n== peer: OpenCV StereoSGBM {c.label}, P1 {c.P1}, P2 {c.P2}, disparities "
                f"{c.min_disparity}..{c.min_disparity + c.num_disparities}, speckle "
                f"{c.speckle_window}/"
                f"{c.speckle_range}, disp12MaxDiff {c.disp12_max_diff} =="
            )
            print(
                f"wall {cols[name][1]:.2f} s median; steps (first run): "
                + ", ".join(f"{k} {v:.2f}" for k, v in runs[name][0]["timings"].items())
            )
            print(pr.format())
            record[name] = {"cfg": asdict(c), "runs": runs[name], "report": _report_numbers(pr)}
        names = list(cols)
        print(
            "\n== ours vs StereoSGBM, 3008 x 2000, files in -> mesh / points out, same lit mask =="
        )
        print(
            "| metric | "
            + " | ".join(names)
            + " | "
            + " | ".join(f"ours / {n}" for n in names[1:])
            + " |"
        )
        print("|---" * (2 * len(names)) + "|")

        def roi_median(rep_):
            e = rep_.errors[rep_.in_roi]
            return float(np.median(e)) if e.size else float("nan")

        table = [
            ("wall time, s (median)", lambda c: c[1], "{:.2f}"),
            ("wall time, s (fastest run)", lambda c: c[4], "{:.2f}"),
            ("peak memory, GB (VmHWM)", lambda c: c[2], "{:.2f}"),
            ("points", lambda c: c[3], "{:d}"),
            ("mean error, mm", lambda c: c[0].mean, "{:.3f}"),
            ("p95 error, mm", lambda c: c[0].p95, "{:.3f}"),
            ("breast-ROI mean error, mm", lambda c: c[0].mean_roi, "{:.3f}"),
            ("breast-ROI median error, mm", lambda c: roi_median(c[0]), "{:.3f}"),
            ("max error in ROI, mm", lambda c: c[0].max_roi, "{:.2f}"),
            ("points > 5 mm off (measured ones)", lambda c: c[0].n_gross, "{:d}"),
            ("coverage", lambda c: c[0].coverage, "{:.1%}"),
            ("ROI coverage", lambda c: c[0].coverage_roi, "{:.1%}"),
        ]
        for label, get, fmt in table:
            vals = [get(cols[n]) for n in names]
            ratios = [vals[0] / v if v else float("inf") for v in vals[1:]]
            print(
                f"| {label} | "
                + " | ".join(fmt.format(v) for v in vals)
                + " | "
                + " | ".join(f"{r:.3g}" for r in ratios)
                + " |"
            )
        ratio = t_ours / cols["SGBM"][1]
        verdict = (
            "meets the goal (<= 1/3)"
            if ratio <= 1 / 3
            else ("meets the target (<= 1/2)" if ratio <= 0.5 else "misses the target (<= 1/2)")
        )
        print(f"time ratio ours / SGBM = {ratio:.3f} (1/{1 / ratio:.2f}): {verdict}")
        print(
            "(SGBM points: every lit pixel with a valid disparity; errors over a deterministic "
            "400000-point "
            "subsample, coverage over all; 'SGBM torso range' searches only the true torso "
            "disparities, which an\n"
            " operator would not know: shown for what the backdrop in the range costs SGBM)"
        )
        record["time_ratio"] = ratio

    if not args.no_scaling:
        print(
            "\n== scaling of ours (files in -> mesh out, fresh process each, median of "
            f"{args.repeats}) =="
        )
        print("| size | Mpx | wall s | s / Mpx | peak GB |")
        print("|---|---|---|---|---|")
        cases = []
        try:
            small = ensure_capture(args.scene, 0.5)
            cs = calibrate_capture(small)
            p = tmp / "small.json"
            cs.save(p)
            cases.append(("1504x1000", small / "left.jpg", small / "right.jpg", p))
        except Exception as exc:  # noqa: BLE001 - report and go on
            print(f"(scale 0.5 capture unavailable: {exc})")
        cases.append(("3008x2000", None, None, None))
        if not args.quick:
            big_l, big_r = tmp / "left_x2.jpg", tmp / "right_x2.jpg"
            for src, dst in ((left, big_l), (right, big_r)):
                img = cv2.imread(str(src), cv2.IMREAD_GRAYSCALE)
                cv2.imwrite(
                    str(dst),
                    cv2.resize(img, None, fx=2, fy=2, interpolation=cv2.INTER_CUBIC),
                    [cv2.IMWRITE_JPEG_QUALITY, 95],
                )
            cb = scaled_calibration(cal, 2.0)
            pb = tmp / "big.json"
            cb.save(pb)
            cases.append(("6016x4000", big_l, big_r, pb))
        record["scaling"] = {}
        for name, lp, rp, cp in cases:
            w, h = (int(v) for v in name.split("x"))
            if lp is None:  # the timed runs above
                rs = runs["ours"]
            else:
                rs = [run_ours(lp, rp, cp, tmp / f"{name}.ply") for _ in range(args.repeats)]
            sec, mpx = _median(rs), w * h / 1e6
            peak = max(r["maxrss_kb"] for r in rs) / 1024**2
            print(f"| {name} | {mpx:.1f} | {sec:.2f} | {sec / mpx:.3f} | {peak:.2f} |", flush=True)
            record["scaling"][name] = {"seconds": sec, "s_per_mpx": sec / mpx, "peak_gb": peak}

    (OUT / "bench_pipeline.json").write_text(json.dumps(record, indent=1, default=float))
    print(f"\n(written {OUT / 'bench_pipeline.json'})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
