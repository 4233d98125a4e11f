"""Landmarks on scenes they were not tuned for: every case of the robustness matrix.

    .venv/bin/python bench/bench_landmarks.py [--cases NAME ...] [--json out.json]

Each case of ``bctscan.sim.matrix_cases()`` (rooms, rigs, slides, sensors, subjects) is
rendered at half size (1504x1000, seed 0: the renders ``tests/recon/test_matrix.py``
reconstructs, from the same cache, rendered once per renderer version), reconstructed with
the rig's true calibration, and its proposed landmarks compared with the generator's truth
(mm). The peer, measured in the same run: the same detector on the case's true mesh.

What matters most is the last column: a landmark more than 10 mm off that is *not* marked
unsure (:attr:`bctscan.assess.Landmarks.unsure`) is a wrong number the user is not warned
about. Exits 0 whatever the numbers.
"""

from __future__ import annotations

import argparse
import glob
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
WRONG_MM = 10.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", nargs="*", help="only these matrix cases")
    ap.add_argument("--json", type=Path, help="also write the numbers here")
    args, _ = ap.parse_known_args()
    sys.path.insert(0, str(ROOT))
    from bctscan.assess import LANDMARK_NAMES, detect_landmarks
    from bctscan.recon import reconstruct_files
    from bctscan.sim import load_truth, matrix_cases, true_calibration
    from tests.fixtures_sim import cached_capture

    cases = matrix_cases()
    names = args.cases or list(cases)
    out: dict = {}
    t0 = time.perf_counter()
    short = {
        k: k.replace("sternal_notch", "notch").replace("nipple_", "nip_") for k in LANDMARK_NAMES
    }
    print(
        f"{'case':<16}" + "".join(f"{short[k]:>11}" for k in LANDMARK_NAMES) + "   truth mesh worst"
    )
    for name in names:
        cap = cached_capture(cases[name], 0, 0.5, calibration=False)
        left = sorted(glob.glob(str(cap / "left.*")))[0]
        right = sorted(glob.glob(str(cap / "right.*")))[0]
        r = reconstruct_files(left, right, true_calibration(cap))
        truth = load_truth(cap)
        lm = detect_landmarks(r.vertices, r.faces)
        lt = detect_landmarks(truth.vertices, truth.faces)
        err = {k: float(np.linalg.norm(lm[k] - truth.landmarks[k])) for k in LANDMARK_NAMES}
        err_t = {k: float(np.linalg.norm(lt[k] - truth.landmarks[k])) for k in LANDMARK_NAMES}
        unsure = sorted(lm.unsure)
        out[name] = {"error_mm": err, "unsure": unsure, "truth_mesh_error_mm": err_t}
        cells = "".join(f"{err[k]:>10.1f}{'?' if k in unsure else ' '}" for k in LANDMARK_NAMES)
        print(f"{name:<16}{cells}   {max(err_t.values()):6.1f}", flush=True)
    print("(? = marked unsure)")
    print(f"\n{len(names)} cases, {time.perf_counter() - t0:.0f} s")
    for k in LANDMARK_NAMES:
        e = np.array([out[n]["error_mm"][k] for n in names])
        et = np.array([out[n]["truth_mesh_error_mm"][k] for n in names])
        wrong = [n for n in names if out[n]["error_mm"][k] > WRONG_MM]
        silent = [n for n in wrong if k not in out[n]["unsure"]]
        print(
            f"  {k:<14} median {np.median(e):5.1f}  p90 {np.percentile(e, 90):5.1f}  max "
            f"{e.max():6.1f} mm (truth mesh median {np.median(et):4.1f});  > {WRONG_MM:g} mm: "
            f"{len(wrong)}, not marked unsure: {len(silent)} {silent if silent else ''}"
        )
    if args.json:
        args.json.write_text(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
