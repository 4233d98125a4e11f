"""Accuracy of the cosmetic measures on the virtual rig: landmarks, breast volume repeatability,
a lumpectomy defect's volume, and the landmarks on the shared torso meshes.

    .venv/bin/python bench/bench_measures.py [--scale 0.5] [--shared ../shared/data/mannequin]

What it measures (renders cached under ``bench/out/measures``, keyed by the scene, seed, scale
and the renderer's source):

1. **Landmarks** against the generator's truth (mm): on the truth meshes of the ``default``,
   ``hard`` and ``ptotic`` scenes, and on reconstructions of the captures below.
2. **Volume repeatability**: the same torso (a lumpectomy dent in the left breast) captured
   twice, other sensor noise (seed 3 / 6), turned 2 degrees and moved 15 mm; each measured on
   its own landmarks. Target: within 2 %.
3. **Defect recovery**: the same torso without the dent (seed 3, same pose as the first):
   the left breast's volume difference against the exact one (closed truth meshes), from
   the two visits measured apart and from the follow-up (the dent's visit registered onto
   the one without). Target: within 10 %, on the truth meshes and on the reconstructions.
   Two dent positions: the generator's default, upper outer quadrant (30 mm lateral, 25 mm
   up from the apex), which runs into the breast's side that the front pair does not see
   (the follow-up must call that volume an estimate), and upper inner (20 mm medial, 20 mm
   up), in view.
4. **Follow-up**: the first capture against the moved one (no change), against the dent
   deepened by 5 mm and against the left breast made 5 % larger (both moved): the left
   breast's volume change against the exact one (closed meshes) and the dent's deepest
   change; the same for the dent in view deepened by 5 mm. Target: within 1 mm / 2 %.
5. **Shared torsos** (every ``*.ply`` in ``--shared``, y up): the landmarks found, their
   left/right symmetry (the meshes are symmetric bodies) and confidence.

Targets are printed beside each number; the script exits 0 whatever the numbers.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import shutil
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "bench" / "out" / "measures"


def _source_digest() -> str:
    h = hashlib.sha256()
    for f in sorted((ROOT / "bctscan" / "sim").rglob("*.py")) + sorted(
        (ROOT / "bctscan" / "rig").rglob("*.py")
    ):
        h.update(f.read_bytes())
    return h.hexdigest()[:12]


def _scenes():
    from bctscan.sim import DefectParams, named_scene

    base = named_scene("default")
    dent = DefectParams(side="left", depth_mm=8.0, radius_mm=28.0)
    pose = {"pose_yaw_deg": 2.0, "pose_offset_mm": (8.0, -5.0, 12.0)}

    def cfg(defect, **p):
        return base.model_copy(
            update={"mannequin": base.mannequin.model_copy(update={"defect": defect}), **p}
        )

    deeper = dent.model_copy(update={"depth_mm": dent.depth_mm + 5.0})
    dent_in = dent.model_copy(update={"position_mm": (-20.0, 20.0)})
    deeper_in = dent_in.model_copy(update={"depth_mm": dent.depth_mm + 5.0})
    bigger = base.mannequin.left.model_copy(
        update={"projection_mm": base.mannequin.left.projection_mm * 1.05}
    )

    def grown(**p):
        mp = base.mannequin.model_copy(update={"defect": dent, "left": bigger})
        return base.model_copy(update={"mannequin": mp, **p})

    return {
        "dent": (cfg(dent), 3),
        "dent_moved": (cfg(dent, **pose), 6),
        "no_dent": (cfg(None), 3),
        "deeper": (cfg(deeper, **pose), 7),
        "bigger": (grown(**pose), 5),
        "dent_in": (cfg(dent_in), 3),
        "deeper_in": (cfg(deeper_in, **pose), 7),
    }


def _capture(name, config, seed, scale):
    """(capture path, reconstruction vertices, faces, seconds), cached."""
    import bctscan.sim as sim
    from bctscan.recon import reconstruct_files

    key = hashlib.sha256(
        f"{config.model_dump_json()}|{seed}|{scale}|{_source_digest()}".encode()
    ).hexdigest()[:12]
    root = OUT / f"{name}-{key}"
    cap, mesh = root / "capture", root / "recon.npz"
    if not mesh.is_file():
        shutil.rmtree(root, ignore_errors=True)
        root.mkdir(parents=True)
        sim.simulate(config, cap, seed=seed, scale=scale, calibration=False)
        r = reconstruct_files(cap / "left.jpg", cap / "right.jpg", sim.true_calibration(cap))
        np.savez_compressed(mesh, vertices=r.vertices, faces=r.faces)
    z = np.load(mesh)
    return cap, z["vertices"], z["faces"]


def _landmark_errors(lm, truth) -> dict:
    from bctscan.assess import LANDMARK_NAMES

    return {k: float(np.linalg.norm(lm[k] - truth[k])) for k in LANDMARK_NAMES}


def _fmt(err: dict) -> str:
    return "  ".join(f"{k} {v:5.1f}" for k, v in err.items())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--scale", type=float, default=0.5, help="render scale of the captures (0.5: 1504 x 1000)"
    )
    ap.add_argument("--shared", type=Path, default=ROOT.parent / "shared" / "data" / "mannequin")
    ap.add_argument("--json", type=Path, help="also write the numbers here")
    args = ap.parse_args()

    import bctscan.sim as sim
    from bctscan.assess import Y_UP_FRAME, detect_landmarks, measure_torso
    from bctscan.sim import make_mannequin, named_scene

    out: dict = {}
    t0 = time.perf_counter()
    print("1. landmarks on the generator's truth meshes (mm; target < 5)")
    out["truth_landmarks_mm"] = {}
    for scene in ("default", "hard", "ptotic"):
        m = make_mannequin(
            named_scene(scene).mannequin.model_copy(update={"n_around": 340, "n_rows": 190})
        )
        # the mannequin frame is y up, facing +z
        lm = detect_landmarks(m.vertices, m.faces, up=Y_UP_FRAME[0], anterior=Y_UP_FRAME[1])
        err = _landmark_errors(lm, m.landmarks)
        out["truth_landmarks_mm"][scene] = err
        print(f"   {scene:<8} worst {max(err.values()):5.1f}   {_fmt(err)}")

    print(f"2./3. reconstructions of captures at scale {args.scale:g}")
    rec, meshes = {}, {}
    for name, (config, seed) in _scenes().items():
        cap, v, f = _capture(name, config, seed, args.scale)
        truth = sim.load_truth(cap)
        lm = detect_landmarks(v, f)
        meas = measure_torso(v, f, lm)
        lmt = detect_landmarks(truth.vertices, truth.faces)
        meas_t = measure_torso(truth.vertices, truth.faces, lmt)
        err = _landmark_errors(lm, truth.landmarks)
        meshes[name] = (v, f, lm)
        rec[name] = {
            "landmark_error_mm": err,
            "volume_ml": meas.volume_ml,
            "coverage": meas.coverage,
            "truth_mesh_volume_ml": meas_t.volume_ml,
            "closed_ml": truth.vertices is not None and float(_closed_volume(truth) / 1000.0),
        }
        print(f"   {name:<10} landmarks: worst {max(err.values()):5.1f}  {_fmt(err)}")
        print(
            f"   {'':<10} volume ml  left {meas.volume_ml['left']:6.1f} (truth mesh "
            f"{meas_t.volume_ml['left']:6.1f}, "
            f"measured cells {100 * meas.coverage['left']:3.0f} %)  right "
            f"{meas.volume_ml['right']:6.1f} "
            f"(truth mesh {meas_t.volume_ml['right']:6.1f}, {100 * meas.coverage['right']:3.0f} %)"
        )
    out["reconstructions"] = rec
    rep = {
        s: 100.0
        * abs(rec["dent_moved"]["volume_ml"][s] - rec["dent"]["volume_ml"][s])
        / rec["dent"]["volume_ml"][s]
        for s in ("left", "right")
    }
    out["repeatability_percent"] = rep
    print(
        f"   repeatability (two captures, moved): left {rep['left']:.2f} %, right "
        f"{rep['right']:.2f} %   (target < 2 %)"
    )
    from bctscan.assess import followup

    out["defect"] = {}
    v0, f0, l0 = meshes["no_dent"]
    for name, where in (("dent", "upper outer"), ("dent_in", "upper inner")):
        true_ml = rec["no_dent"]["closed_ml"] - rec[name]["closed_ml"]
        got_t = (
            rec["no_dent"]["truth_mesh_volume_ml"]["left"]
            - rec[name]["truth_mesh_volume_ml"]["left"]
        )
        got_r = rec["no_dent"]["volume_ml"]["left"] - rec[name]["volume_ml"]["left"]
        v1, f1, l1 = meshes[name]
        fu = followup(
            v0, f0, v1, f1, landmarks_previous=l0, landmarks_current=l1, treated="left"
        ).sides["left"]
        got_f = -fu.volume_change_ml
        out["defect"][name] = {
            "true_ml": true_ml,
            "truth_mesh_ml": got_t,
            "reconstruction_ml": got_r,
            "followup_ml": got_f,
            "followup_seen_ml": -(fu.volume_change_seen_ml or 0.0),
            "followup_estimated": fu.volume_estimated,
        }
        print(
            f"   defect, {where} quadrant: exact {true_ml:.2f} ml; truth meshes {got_t:.2f} ml "
            f"({100 * (got_t / true_ml - 1):+.1f} %), reconstructions measured apart"
            f" {got_r:.2f} ml ({100 * (got_r / true_ml - 1):+.1f} %), follow-up {got_f:.2f} ml"
            f" ({100 * (got_f / true_ml - 1):+.1f} %; "
            + (
                f"an estimate: {100 * fu.estimated_share:.0f} % in unscanned skin, "
                f"{-(fu.volume_change_seen_ml or 0.0):.2f} ml on the skin both show"
                if fu.volume_estimated
                else "measured"
            )
            + ")   (target within 10 %)"
        )

    print("4. follow-up from the first capture (left breast; the patient moved between visits)")
    out["followup"] = {}
    for first, name, what in (
        ("dent", "dent_moved", "no change"),
        ("dent", "deeper", "dent 5 mm deeper"),
        ("dent", "bigger", "breast 5 % larger"),
        ("dent_in", "deeper_in", "in-view dent 5 mm deeper"),
    ):
        v0, f0, l0 = meshes[first]
        v1, f1, l1 = meshes[name]
        r = followup(v0, f0, v1, f1, landmarks_previous=l0, landmarks_current=l1, treated="left")
        true_ml = rec[name]["closed_ml"] - rec[first]["closed_ml"]
        c, o = r.sides["left"], r.sides["right"]
        out["followup"][name] = {"true_ml": true_ml, **r.as_dict()}
        err_pct = 100 * (c.volume_change_ml - true_ml) / c.volume_previous_ml
        print(
            f"   {what:<18} exact {true_ml:+7.2f} ml  measured {c.volume_change_ml:+7.2f} ml "
            f"({c.volume_change_percent:+.2f} %, error {err_pct:+.2f} % "
            f"of the breast); deepest {c.most_inward_mm:+.2f} mm, p99 {c.p99_mm:+.2f} mm;"
            f" right {o.volume_change_ml:+.2f} ml; "
            f"registration rms {r.stable_rms_mm:.2f} mm"
        )

    print(f"5. shared torsos in {args.shared}")
    out["shared"] = {}
    files = sorted(args.shared.glob("*.ply")) if args.shared.is_dir() else []
    if not files:
        print("   (none)")
    for fn in files:
        import trimesh

        mesh = trimesh.load(str(fn), process=False)
        lm = detect_landmarks(mesh.vertices, mesh.faces, up=Y_UP_FRAME[0], anterior=Y_UP_FRAME[1])
        b = {k: lm.body(lm[k][None])[0] for k in lm.points}
        sym = {
            pair: float(np.linalg.norm(b[f"{pair}_left"] * [-1, 1, 1] - b[f"{pair}_right"]))
            for pair in ("nipple", "imf")
        }
        conf = {k: round(float(c), 2) for k, c in lm.confidence.items()}
        out["shared"][fn.name] = {
            "mirror_mismatch_mm": sym,
            "confidence": conf,
            "notch_off_midline_mm": float(abs(b["sternal_notch"][0])),
        }
        print(
            f"   {fn.name:<24} left/right mirror mismatch: nipples {sym['nipple']:4.1f} mm, folds "
            f"{sym['imf']:4.1f} mm; "
            f"notch {abs(b['sternal_notch'][0]):.1f} mm off the midline; confidence {conf}"
        )
    print(f"({time.perf_counter() - t0:.0f} s)")
    if args.json:
        args.json.write_text(json.dumps(out, indent=2, default=float))


def _closed_volume(truth) -> float:
    """Volume of the closed torso part of a truth mesh (mm^3)."""
    f = truth.faces[truth.face_part == 0]
    tri = truth.vertices[f]
    return float(np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() / 6.0)


if __name__ == "__main__":
    main()
