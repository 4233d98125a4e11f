"""``bctscan exposure``: test pairs, then shutter, ISO and the slide's white level.

Test pairs until the stripes on the skin are bright, unclipped and contrasted; propose (or
set) shutter, ISO and the slide's white level.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from bctscan.errors import InputError


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``bctscan exposure`` sub-command to the command line.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The ``bctscan`` parser's sub-commands.
    """
    p = sub.add_parser(
        "exposure",
        help="exposure and slide-intensity assistant: test pairs, then shutter/ISO and slide "
        "white level",
        description="Take a test pair, measure per camera the stripe white level, the saturated "
        "share and the dark-stripe level on the skin (not the wall behind), and propose the "
        "shutter time and ISO (in 1/3-stop steps) and the slide's white level alpha so that no "
        "skin pixel saturates while the stripe contrast stays high. With --apply, cameras that "
        "take remote settings are set and the test repeated (at most --max-shots pairs). Per "
        "patient the skin-tone class and the settings that worked are kept in a JSON file beside "
        "the rig profile (docs/exposure.md). Exit 0 when the last pair is good (or a proposal was "
        "made without --apply), 1 when --apply did not get there.",
    )
    p.add_argument(
        "--rig", metavar="PROFILE", help="rig profile (JSON/YAML); default: the user's rig profile"
    )
    p.add_argument(
        "--apply",
        action="store_true",
        help="set the proposed settings on the cameras and the projector and shoot again",
    )
    p.add_argument("--max-shots", type=int, default=3, help="test pairs at most (default 3)")
    p.add_argument(
        "--patient",
        default="",
        help="patient ID: start from their remembered settings, remember the result",
    )
    p.add_argument(
        "--skin-class",
        choices=("light", "medium", "dark"),
        help="start from the settings last good for this skin-tone class (a new patient)",
    )
    p.add_argument(
        "--store",
        metavar="FILE",
        help="skin-tone store (default: <profile>.exposure.json beside the profile)",
    )
    p.add_argument(
        "--projector-gamma",
        type=float,
        default=None,
        help="the projector's tone curve for the slide's white level (default 1 for the virtual "
        "rig, 2.2 for a video projector)",
    )
    p.add_argument(
        "--scene", default="default", help="virtual rig only: scene name or file (default: default)"
    )
    p.add_argument(
        "--scale", type=float, default=0.5, help="virtual rig only: image size factor (default 0.5)"
    )
    p.add_argument(
        "--json",
        action="store_true",
        help="print one JSON object (every shot, measure and proposal)",
    )
    p.set_defaults(func=run)


def _store_path(args, profile_path: Path | None) -> Path | None:
    if args.store:
        return Path(args.store)
    return (
        profile_path.with_name(profile_path.stem + ".exposure.json")
        if profile_path is not None
        else None
    )


def run(args: argparse.Namespace) -> int:
    """Run ``bctscan exposure`` with its parsed arguments.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line.

    Returns
    -------
    int
        The exit code: 0 when the last pair is good (or a proposal was made without
        ``--apply``), 1 when ``--apply`` did not get there.
    """
    from bctscan.cli.rig import CommandLineProjector, close_cameras, open_cli_rig
    from bctscan.exposure_controls import exposure_controls
    from bctscan.recon._assistant import (
        CLASS_BOUNDS_EV,
        Exposure,
        ExposureLimits,
        SkinToneStore,
        run_assistant,
    )
    from bctscan.rig import default_profile_path, render_slide

    if args.max_shots < 1:
        raise InputError(f"--max-shots must be at least 1, not {args.max_shots}")
    report = open_cli_rig(args.rig, scene=args.scene, scale=args.scale)
    rig = report.rig
    missing = rig.missing()
    if any("camera" in m for m in missing):
        raise InputError("cannot take a test pair: " + "; ".join(missing))
    given = Path(args.rig) if args.rig else default_profile_path()
    profile_path = given if given.exists() else None
    store_path = _store_path(args, profile_path)
    store = SkinToneStore(store_path) if store_path is not None else None
    start = store.start(args.patient or None, args.skin_class) if store is not None else None
    fallback = {}
    for role in ("left", "right"):
        s = rig.profile.settings_for(role)
        if s.shutter_s is not None and s.iso is not None:
            fallback[role] = Exposure(s.shutter_s, float(s.iso))
    # the command line does not drive a real projector: the slide on it stays at full white
    fixed_slide = isinstance(rig.projector, CommandLineProjector)
    limits = ExposureLimits(alpha_min=1.0) if fixed_slide else None
    if fixed_slide and not args.json:
        print(
            "note: the projector is "
            + CommandLineProjector.note
            + "; the slide's white level stays at 100%"
        )
    gamma = args.projector_gamma
    if gamma is None:
        gamma = 1.0 if report.kind == "virtual" else 2.2

    def show(shot) -> None:
        if args.json:
            return
        plan = shot.plan
        print(f"test pair {shot.number} (slide white {100 * shot.alpha:.0f}%):")
        for role, m in shot.measures.items():
            e = shot.exposures[role]
            if m.status != "ok":
                print(f"  {role:5s} {e.shutter_text} s ISO {e.iso:g}: {m.status}")
                continue
            print(
                f"  {role:5s} {e.shutter_text} s ISO {e.iso:g}: white {100 * m.white_level:.0f}%"
                f"{' (clipped, estimated)' if m.white_clipped else ''}, "
                f"saturated skin {100 * m.saturated:.2f}%, "
                f"dark stripes {100 * m.dark_level:.1f}%, contrast {m.contrast:.2f}"
            )
        if plan.done:
            print("  good: keep these settings")
            return
        for role, c in plan.cameras.items():
            print(
                f"  -> {role}: {c.change_stops:+.1f} stops: {c.proposed.shutter_text} s, "
                f"ISO {c.proposed.iso:g}" + "".join(f"; {n}" for n in c.notes)
            )
        if abs(plan.alpha_proposed - plan.alpha) > 1e-9:
            print(f"  -> slide white level {100 * plan.alpha_proposed:.0f}%")
        for n in plan.notes:
            print(f"  note: {n}")

    try:
        result = run_assistant(
            rig,
            render_slide(rig.profile.pattern),
            apply=args.apply,
            max_shots=args.max_shots,
            start=start,
            fallback=fallback,
            projector_gamma=gamma,
            class_bounds=store.class_bounds if store is not None else CLASS_BOUNDS_EV,
            controls=exposure_controls(rig),
            limits=limits,
            progress=show,
        )
    finally:
        close_cameras(rig)
    remembered = bool(
        store is not None and result.converged and store.remember(args.patient, result)
    )
    if args.json:
        out = result.as_dict()
        out.update(
            rig=report.kind, store=str(store_path) if store_path else None, remembered=remembered
        )
        print(json.dumps(out))
    else:
        if args.apply and not result.applied:
            print(
                "the cameras do not take remote settings: set them by hand as proposed, "
                "then run again"
            )
        cls = f", skin {result.skin_class}" if result.skin_class else ""
        state = "good" if result.converged else "not there yet"
        print(
            f"{state} after {len(result.shots)} test pair(s){cls}; "
            f"slide white level {100 * result.alpha:.0f}%"
        )
        if remembered:
            print(
                f"remembered in {store_path}"
                + (f" for patient {args.patient}" if args.patient else "")
            )
    if args.apply and result.applied and not result.converged:
        return 1
    return 0
