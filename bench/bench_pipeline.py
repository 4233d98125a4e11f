"""Benchmark: the reconstruction pipeline, files in to mesh out, against OpenCV StereoSGBM.

Usage::

    .venv/bin/python bench/bench_pipeline.py [--scene default] [--no-peer] [--no-scaling]

What it measures (on the virtual rig's rendered capture, calibration estimated from its
chessboards):

1. our pipeline on the 3008 x 2000 pair, in a fresh subprocess: wall time from reading the
   JPEGs to the PLY on disk, peak memory (``ru_maxrss``), per-stage breakdown;
2. the peer, OpenCV ``StereoSGBM`` (3-way mode, 5x5 blocks, P1/P2 = 8/32 * 25, uniqueness 5,
   disparity range and kept depths from the true torso's depth range +- 5 cm, which also
   drops the background wall in SGBM's favour), on the same rectified pair, its
   disparities triangulated with the same ``Q`` into the same left camera frame; time,
   accuracy and coverage beside ours, as ratios;
3. scaling: 1504 x 1000 (the sim at scale 0.5), 3008 x 2000 and 6016 x 4000 (the scale-1
   images resized x2 with the calibration scaled to match): seconds per megapixel.

Targets (issue 3): <= 5 s and <= 2.5 GB for the 3008 x 2000 pair. Prints a table; exits 0.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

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
print(json.dumps({"seconds": t2 - t1, "import_s": t_import, "timings": rec.timings, "points": rec.n_points,
                  "triangles": rec.n_triangles, "maxrss_kb": peak_kb}))
"""


def run_ours(left: Path, right: Path, calib_path: Path, out: Path) -> dict:
    """Run the pipeline in a fresh interpreter: files in, PLY out; wall time and peak RSS."""
    env = dict(os.environ)
    res = subprocess.run([sys.executable, "-c", _CHILD, str(left), str(right), str(calib_path), str(out)],
                         capture_output=True, text=True, env=env, check=False)
    if res.returncode != 0:
        raise RuntimeError(f"pipeline failed: {res.stderr.strip().splitlines()[-1] if res.stderr else res.returncode}")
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
    return StereoCalibration(image_size=(int(round(w * s)), int(round(h * s))), K1=k(cal.K1), D1=cal.D1, K2=k(cal.K2),
                             D2=cal.D2, R=cal.R, T=cal.T, R1=cal.R1, R2=cal.R2, P1=cal.P1, P2=cal.P2, Q=cal.Q,
                             rms_px=cal.rms_px)


def run_sgbm(left_img, right_img, cal, truth, *, depth_range=(1000.0, 1800.0)) -> dict:
    """OpenCV StereoSGBM on our rectified pair, triangulated with our Q."""
    import cv2

    from bctscan.assess import surface_accuracy
    from bctscan.recon import rectification, rectify

    rect = rectification(cal)
    t0 = time.perf_counter()
    lr = rectify(left_img, rect, "left", interpolation=cv2.INTER_LINEAR)
    rr = rectify(right_img, rect, "right", interpolation=cv2.INTER_LINEAR)
    Q = rect.Q
    # raw disparity for depth Z: Q[2,3] / Z = Q[3,2] d + Q[3,3]
    d_of = [(Q[2, 3] / z - Q[3, 3]) / Q[3, 2] for z in depth_range]
    dmin, dmax = int(np.floor(min(d_of))), int(np.ceil(max(d_of)))
    num = int(np.ceil((dmax - dmin) / 16.0)) * 16
    block = 5
    sgbm = cv2.StereoSGBM_create(minDisparity=dmin, numDisparities=num, blockSize=block,
                                 P1=8 * block * block, P2=32 * block * block, disp12MaxDiff=1,
                                 uniquenessRatio=5, speckleWindowSize=100, speckleRange=2,
                                 mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY)
    disp = sgbm.compute(lr, rr).astype(np.float32) / 16.0
    seconds = time.perf_counter() - t0
    valid = disp > dmin - 0.5
    rows, cols = np.nonzero(valid)
    pts = rect.triangulate(cols.astype(np.float64), rows.astype(np.float64), disp[rows, cols].astype(np.float64))
    ok = np.isfinite(pts).all(1) & (pts[:, 2] > depth_range[0]) & (pts[:, 2] < depth_range[1])
    pts = pts[ok]
    step = max(1, pts.shape[0] // 400_000)
    rep = surface_accuracy(pts[::step], truth)
    return {"seconds": seconds, "points": int(pts.shape[0]), "report": rep, "num_disparities": num, "min_disparity": dmin}


def ensure_capture(scene: str, scale: float) -> Path:
    from fixtures_sim import cached_capture

    return cached_capture(scene, 0, scale)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="default")
    ap.add_argument("--capture", type=Path, help="use this capture folder (3008x2000) instead of rendering")
    ap.add_argument("--no-peer", action="store_true")
    ap.add_argument("--no-scaling", action="store_true")
    args = ap.parse_args(argv)

    import cv2

    from bctscan.assess import surface_accuracy
    from bctscan.io import read_image
    from bctscan.sim import load_truth
    from fixtures_calib import calibrate_capture

    cap = args.capture or ensure_capture(args.scene, 1.0)
    cal = calibrate_capture(cap)
    truth = load_truth(cap)
    tmp = Path(tempfile.mkdtemp(prefix="bctscan-bench-"))
    cal_path = tmp / "calib.json"
    cal.save(cal_path)
    left, right = cap / "left.jpg", cap / "right.jpg"

    print(f"capture {cap}  ({cal.image_size[0]}x{cal.image_size[1]}, calibration estimated, rms {cal.rms_px:.3f} px)")
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f}")
    ours = run_ours(left, right, cal_path, tmp / "ours.ply")
    import trimesh

    mesh = trimesh.load(tmp / "ours.ply", process=False)
    rep = surface_accuracy(np.asarray(mesh.vertices, np.float64), truth)
    print("\n== ours, files in -> mesh out ==")
    print(f"wall {ours['seconds']:.2f} s (target <= 5 s), peak memory {ours['maxrss_kb'] / 1024**2:.2f} GB (target <= 2.5 GB)")
    print(f"{ours['points']} points, {ours['triangles']} triangles")
    print("per stage (s, both images together; threads overlap them):")
    for k, v in ours["timings"].items():
        print(f"  {k:<14}{v:8.3f}")
    print(rep.format())

    if not args.no_peer:
        L = read_image(left)
        R = read_image(right)
        zr = (float(truth.vertices[:, 2].min()) - 50.0, float(truth.vertices[:, 2].max()) + 50.0)
        peer = run_sgbm(L, R, cal, truth, depth_range=zr)
        pr = peer["report"]
        print("\n== peer: OpenCV StereoSGBM (3-way, block 5, "
              f"disparities {peer['min_disparity']}..{peer['min_disparity'] + peer['num_disparities']}) ==")
        print(pr.format())
        print("\n| metric | ours | SGBM | SGBM / ours |")
        print("|---|---|---|---|")
        rows = [
            ("time, s (ours: files->PLY; SGBM: rectify+match)", ours["seconds"], peer["seconds"]),
            ("mean error, mm", rep.mean, pr.mean),
            ("p95 error, mm", rep.p95, pr.p95),
            ("max error in ROI, mm", rep.max_roi, pr.max_roi),
            ("vertices > 5 mm", rep.n_gross, pr.n_gross),
            ("coverage", rep.coverage, pr.coverage),
            ("coverage ROI", rep.coverage_roi, pr.coverage_roi),
        ]
        for name, a, b in rows:
            ratio = (b / a) if a else float("inf")
            print(f"| {name} | {a:.4g} | {b:.4g} | {ratio:.3g} |")

    if not args.no_scaling:
        print("\n== scaling (files in -> mesh out, fresh process each) ==")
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
        cases.append(("3008x2000", left, right, cal_path))
        big_l, big_r = tmp / "left_x2.jpg", tmp / "right_x2.jpg"
        for src, dst in ((left, big_l), (right, big_r)):
            img = cv2.imread(str(src), cv2.IMREAD_GRAYSCALE)
            cv2.imwrite(str(dst), cv2.resize(img, None, fx=2, fy=2, interpolation=cv2.INTER_CUBIC),
                        [cv2.IMWRITE_JPEG_QUALITY, 95])
        cb = scaled_calibration(cal, 2.0)
        pb = tmp / "big.json"
        cb.save(pb)
        cases.append(("6016x4000", big_l, big_r, pb))
        for name, lp, rp, cp in cases:
            w, h = (int(v) for v in name.split("x"))
            r = run_ours(lp, rp, cp, tmp / f"{name}.ply")
            mpx = w * h / 1e6
            print(f"| {name} | {mpx:.1f} | {r['seconds']:.2f} | {r['seconds'] / mpx:.3f} | {r['maxrss_kb'] / 1024**2:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
