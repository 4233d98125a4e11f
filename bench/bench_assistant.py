"""Exposure assistant on the virtual rig: test pairs used and accuracy reached, from scenes
exposed -2, -1, +1 and +2 stops off at the cameras' settings.

For each start the table gives the test pairs the assistant took (at most ``--max-shots``),
the final settings and slide white level, and the accuracy against the ground truth of the
pair it ended on; as peers in the same run, the well-exposed scene's own pair (the normal
accuracy: the ratio column divides by its mean error) and the starting pair reconstructed as
taken (or the pipeline's refusal).

    .venv/bin/python bench/bench_assistant.py [--scale 0.25] [--stops -2 -1 1 2] [--max-shots 3]

Target: every start reaches the normal accuracy (ratio <= 1.15, no vertex over 5 mm) in at
most 3 test pairs.
"""

from __future__ import annotations

import argparse
import time


def _scene(stops: float):
    from bctscan.sim import named_scene

    cfg = named_scene("default")
    return cfg.model_copy(
        update={
            "name": f"default{stops:+g}",
            "light": cfg.light.model_copy(update={"exposure": 2.0**stops}),
        }
    )


def _accuracy(world, pair):
    from bctscan.assess import surface_accuracy
    from bctscan.errors import BctscanError
    from bctscan.recon import reconstruct
    from bctscan.sim import ground_truth, true_calibration

    try:
        rec = reconstruct(pair[0], pair[1], true_calibration(world))
    except BctscanError as exc:
        return None, str(exc)
    return surface_accuracy(rec, ground_truth(world), max_vertices=50000), ""


def _fmt(acc, ref_mean):
    if acc is None:
        return f"{'refused':>8s} {'':>7s} {'':>6s} {'':>5s} {'':>6s}"
    return (
        f"{acc.mean:8.3f} {acc.p95:7.3f} {100 * acc.coverage:5.1f}% {acc.n_gross:5d} "
        f"{acc.mean / ref_mean:6.2f}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scale", type=float, default=0.25, help="image size factor (0.25: 752 x 500)")
    ap.add_argument("--stops", type=float, nargs="+", default=[-2.0, -1.0, 1.0, 2.0])
    ap.add_argument("--max-shots", type=int, default=3)
    args = ap.parse_args()

    from bctscan.recon._assistant import run_assistant
    from bctscan.rig import render_slide
    from bctscan.sim import virtual_rig

    def rig_for(stops):
        rig = virtual_rig(_scene(stops), 0, scale=args.scale)
        return rig, render_slide(rig.world.profile.pattern)

    rig, slide = rig_for(0.0)
    ref = run_assistant(rig, slide, apply=False)
    ref_acc, why = _accuracy(rig.world, ref.pair)
    if ref_acc is None:
        raise SystemExit(f"the well-exposed scene does not reconstruct: {why}")
    print(
        f"virtual rig, default scene, scale {args.scale:g}; normal accuracy (well exposed, 1/60 s "
        "ISO 200): "
        f"mean {ref_acc.mean:.3f} mm, p95 {ref_acc.p95:.3f} mm, coverage "
        f"{100 * ref_acc.coverage:.1f}%"
    )
    print()
    head = f"{'mean':>8s} {'p95':>7s} {'cover':>6s} {'>5mm':>5s} {'ratio':>6s}"
    print(
        f"{'start':>6s} | {'as taken':^37s} | {'shots':>5s} {'left':>13s} {'right':>13s} "
        f"{'slide':>6s} "
        f"{'s':>5s} | {'after the assistant':^37s}"
    )
    print(f"{'stops':>6s} | {head} | {'':>5s} {'':>13s} {'':>13s} {'white':>6s} {'':>5s} | {head}")
    for stops in args.stops:
        rig, slide = rig_for(stops)
        t0 = time.perf_counter()
        res = run_assistant(rig, slide, max_shots=args.max_shots)
        secs = time.perf_counter() - t0
        before, _ = _accuracy(rig.world, _first_pair(stops, args.scale, slide))
        after, why = _accuracy(rig.world, res.pair)
        ex = res.exposures
        cams = [f"{ex[r].shutter_text} {ex[r].iso:>4g}" for r in ("left", "right")]
        flag = "" if res.converged else "  (not converged)"
        print(
            f"{stops:+6.1f} | {_fmt(before, ref_acc.mean)} | {len(res.shots):5d} {cams[0]:>13s} "
            f"{cams[1]:>13s} "
            f"{100 * res.alpha:5.0f}% {secs:5.1f} | {_fmt(after, ref_acc.mean)}{flag}"
        )


def _first_pair(stops, scale, slide):
    """The starting pair, as the cameras first take it (a fresh rig: same render)."""
    from bctscan.sim import virtual_rig

    rig = virtual_rig(_scene(stops), 0, scale=scale)
    shot = rig.capture(slide)
    return shot.left.decode(grey=True), shot.right.decode(grey=True)


if __name__ == "__main__":
    main()
