"""``bctscan rig``: the cameras on USB, which is left and right, and whether the rig is ready.

``list`` shows every camera gphoto2 finds (model, serial, port, battery, card, scan settings);
``assign`` writes the left/right/side serials into the rig profile; ``check`` prints the
lights of the app's status bar and exits 1 when the rig is not ready; ``preview`` saves one
live-view frame.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

from bctscan.errors import DeviceError, InputError


def _profile_arg(p: argparse.ArgumentParser, help_: str) -> None:
    p.add_argument(
        "--profile",
        help=help_ + " (default: $BCTSCAN_RIG or rig.json in the user configuration folder)",
    )


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``bctscan rig`` sub-commands (list, assign, check, preview) to the command line.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The ``bctscan`` parser's sub-commands.
    """
    p = sub.add_parser(
        "rig", help="the cameras: list, assign left/right, check readiness, live preview"
    )
    ss = p.add_subparsers(dest="rig_command", metavar="ACTION", required=True)

    q = ss.add_parser(
        "list", help="every camera on USB: model, serial, port, battery, card, scan settings"
    )
    q.add_argument("--json", action="store_true", help="print one JSON document")
    q.set_defaults(func=cmd_list)

    q = ss.add_parser(
        "assign", help="write which camera (by serial) is left, right and side into the rig profile"
    )
    q.add_argument(
        "--left",
        required=True,
        metavar="SERIAL",
        help="serial of the left camera (see 'bctscan rig list')",
    )
    q.add_argument("--right", required=True, metavar="SERIAL", help="serial of the right camera")
    q.add_argument("--side", metavar="SERIAL", help="serial of the side camera (optional)")
    _profile_arg(q, "rig profile to write (created if missing)")
    q.add_argument(
        "--offline",
        action="store_true",
        help="do not check that the serials are on USB now (assigning cameras not plugged in)",
    )
    q.set_defaults(func=cmd_assign)

    q = ss.add_parser(
        "check", help="what the app's status bar shows; exit 1 if the rig is not ready"
    )
    _profile_arg(q, "rig profile")
    q.add_argument(
        "--calibration",
        default=os.environ.get("BCTSCAN_CALIBRATION", ""),
        help="stereo calibration file in force (default: $BCTSCAN_CALIBRATION)",
    )
    q.add_argument(
        "--scale",
        type=float,
        default=0.5,
        help="virtual rig only: image size factor (default 0.5, as the app)",
    )
    q.add_argument("--json", action="store_true", help="print one JSON document")
    q.set_defaults(func=cmd_check)

    q = ss.add_parser(
        "preview", help="save one live-view frame of a camera (exit 3 if the model has none)"
    )
    _profile_arg(q, "rig profile")
    q.add_argument(
        "--role",
        choices=["left", "right", "side"],
        default="left",
        help="which camera (default left)",
    )
    q.add_argument(
        "--port", help="the camera on this gphoto2 port (see 'bctscan rig list') instead of a role"
    )
    q.add_argument("-o", "--output", required=True, help="image file to write (PNG or JPEG)")
    q.set_defaults(func=cmd_preview)


# -- list -------------------------------------------------------------------------------------


def _fmt_info(c) -> list[str]:
    head = f"{c.model}  serial {c.serial or '?'}  on {c.port}"
    bits = []
    if c.battery_percent is not None:
        bits.append(f"battery {c.battery_percent}%")
    if c.card_free_mb is not None:
        bits.append(f"card {c.card_free_mb / 1024:.1f} GB free")
    if c.live_preview is not None:
        bits.append("live view" if c.live_preview else "no live view")
    lines = [head + ("  (" + ", ".join(bits) + ")" if bits else "")]
    if c.error:
        lines.append(f"    problem: {c.error}")
    if c.settings:
        from bctscan.rig._settings import LABELS

        have = [f"{LABELS[k]} {v}" for k, v in c.settings.items() if v is not None]
        lack = [LABELS[k] for k, v in c.settings.items() if v is None]
        lines.append("    settings: " + (", ".join(have) or "none readable"))
        if lack:
            lines.append("    not settable over USB on this model: " + ", ".join(lack))
    return lines


def cmd_list(args: argparse.Namespace) -> int:
    """Run ``bctscan rig list``: the cameras on USB and what they report.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line.

    Returns
    -------
    int
        The exit code: 0.
    """
    from bctscan.rig._inventory import inventory

    cams, notes = inventory()
    if args.json:
        print(json.dumps({"cameras": [c.as_dict() for c in cams], "notes": notes}, indent=2))
        return 0
    for c in cams:
        print("\n".join(_fmt_info(c)))
    for n in notes:
        print(f"note: {n}")
    if cams:
        print(
            f"{len(cams)} camera(s); assign them with: bctscan rig assign --left SERIAL --right "
            "SERIAL"
        )
    return 0


# -- assign -----------------------------------------------------------------------------------


def _profile_path(args) -> Path:
    from bctscan.rig import default_profile_path

    return Path(args.profile) if args.profile else default_profile_path()


def cmd_assign(args: argparse.Namespace) -> int:
    """Run ``bctscan rig assign``: write the cameras' serials into the rig profile.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line.

    Returns
    -------
    int
        The exit code: 0 (a failure raises, with its own exit code).
    """
    from bctscan.rig._profile import CameraSpec, RigProfile

    wanted = {"left": args.left.strip(), "right": args.right.strip()}
    if args.side:
        wanted["side"] = args.side.strip()
    for role, serial in wanted.items():
        if not serial:
            raise InputError(f"--{role} needs a serial number (see 'bctscan rig list')")
    seen: dict[str, str] = {}
    for role, serial in wanted.items():
        if serial in seen:
            raise InputError(
                f"the same camera (serial {serial}) was given as {seen[serial]} and {role}: "
                "each place needs its own camera"
            )
        seen[serial] = role
    if not args.offline:
        from bctscan.rig._inventory import inventory

        cams, _ = inventory()
        on_usb = {c.serial: c for c in cams if c.serial}
        absent = [f"{role} {s}" for role, s in wanted.items() if s not in on_usb]
        if absent:
            found = (
                ", ".join(f"{c.serial} ({c.model} on {c.port})" for c in on_usb.values()) or "none"
            )
            raise InputError(
                f"no camera with serial {', '.join(absent)} on USB (found: {found}); check "
                "'bctscan rig list', or pass --offline to assign cameras that are not plugged in"
            )
    path = _profile_path(args)
    if path.exists():
        profile = RigProfile.load(path)
        created = False
    else:
        profile = RigProfile(
            name="clinic", kind="gphoto2", left=CameraSpec(), right=CameraSpec(), side=None
        )
        created = True
    notes = []
    if profile.kind != "gphoto2":
        notes.append(
            f"the profile was for the {profile.kind} rig; it now drives the DSLRs (kind gphoto2)"
        )
    side = profile.side
    if profile.kind != "gphoto2" and "side" not in wanted:
        side = None  # the virtual rig's side camera is no body on USB
    if "side" in wanted:
        side = (side or CameraSpec()).model_copy(update={"serial": wanted["side"]})
    elif side is not None and side.serial and side.serial in wanted.values():
        side = side.model_copy(update={"serial": ""})
        notes.append("the side camera's serial was cleared: that camera is now a stereo camera")
    try:
        new = RigProfile.model_validate(
            {
                **profile.model_dump(),
                "kind": "gphoto2",
                "left": profile.left.model_copy(update={"serial": wanted["left"]}).model_dump(),
                "right": profile.right.model_copy(update={"serial": wanted["right"]}).model_dump(),
                "side": side.model_dump() if side is not None else None,
            }
        )
    except ValueError as exc:
        raise InputError(f"rig profile {path}: {exc}") from None
    new.save(path)
    print(
        f"{'created' if created else 'updated'} {path}: left {wanted['left']}, right "
        f"{wanted['right']}" + (f", side {wanted['side']}" if "side" in wanted else "")
    )
    for n in notes:
        print(f"note: {n}")
    print(
        "check it: cover the left lens, run 'bctscan rig preview --role left -o left.jpg' (or "
        "take a test capture) and see that the left picture is the dark one"
    )
    return 0


# -- opening the rig --------------------------------------------------------------------------


class CommandLineProjector:
    """The command line does not drive the projector: the slide must already be on it."""

    note = (
        "not driven from the command line: show the slide full screen on the projector yourself "
        "(bctscan pattern -o slide.png writes it), or capture from the app"
    )

    def show(self, slide) -> None:
        """Do nothing (the slide is already on the projector).

        Parameters
        ----------
        slide : ndarray
            Ignored.
        """

    def black(self) -> None:
        """Do nothing."""

    def white(self) -> None:
        """Do nothing."""


def open_cli_rig(
    profile_path: str | None,
    *,
    need_profile: bool = False,
    scene: str = "default",
    scale: float = 0.5,
):
    """The rig of ``profile_path`` (or the default profile, or the cameras by USB order).

    ``scene`` and ``scale`` apply to a virtual-rig profile (the app's defaults: the default
    scene at half size).

    Parameters
    ----------
    profile_path : str or None
        The rig profile; None: the default profile if there is one.
    need_profile : bool, default False
        Refuse to go on without a profile (instead of taking the cameras by USB order).
    scene : str, default "default"
        Virtual rig only: scene name or file.
    scale : float, default 0.5
        Virtual rig only: image size factor.

    Returns
    -------
    RigReport
        The opened rig and what opening it noted.

    Raises
    ------
    InputError
        If ``need_profile`` and there is no profile, or the profile is invalid.
    """
    from bctscan.rig import open_rig
    from bctscan.rig._profile import RigProfile, default_profile_path

    path = Path(profile_path) if profile_path else default_profile_path()
    if profile_path or path.exists():
        profile = RigProfile.load(path)
    elif need_profile:
        raise InputError(
            f"no rig profile at {path}: make one with 'bctscan rig assign' or name one with --rig"
        )
    else:
        profile = None
    projector = CommandLineProjector() if profile is None or profile.kind == "gphoto2" else None
    return open_rig(profile, projector, scene=scene, scale=scale)


def close_cameras(rig) -> None:
    """Let go of the cameras (so the app or another command can open them).

    Parameters
    ----------
    rig : Rig
        The opened rig.
    """
    for cam in {id(c): c for c in (rig.left, rig.right, rig.side) if c is not None}.values():
        if hasattr(cam, "close"):
            cam.close()


def _projector_note(report) -> str:
    proj = report.rig.projector
    return getattr(proj, "note", "") if isinstance(proj, CommandLineProjector) else "virtual"


def cmd_check(args: argparse.Namespace) -> int:
    """Run ``bctscan rig check``: the status lights of the rig, and what to do.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line.

    Returns
    -------
    int
        The exit code: 0 ready, 1 not ready.
    """
    from bctscan.rig._check import WARN, Item, collect_state

    report = open_cli_rig(args.profile, scale=args.scale)
    note = _projector_note(report)
    state = collect_state(
        report, args.calibration, "command line" if note != "virtual" else "virtual", settings=True
    )
    if isinstance(report.rig.projector, CommandLineProjector):
        state.items = [
            i
            if i.key != "projector"
            else Item("projector", WARN, "Projector: not driven here", note)
            for i in state.items
        ]
        state.todo.append("The projector is " + note + ".")
    close_cameras(report.rig)
    if args.json:
        print(json.dumps({**state.as_dict(), "notes": report.notes}, indent=2))
    else:
        mark = {"ok": "[ok]  ", "warn": "[warn]", "bad": "[BAD] "}
        for it in state.items:
            print(f"{mark[it.level]} {it.text}" + (f"  ({it.detail})" if it.detail else ""))
        for t in state.todo:
            print(f"  - {t}")
        for n in report.notes:
            print(f"note: {n}")
        print("ready" if state.ready else "NOT READY")
    return 0 if state.ready else 1


def cmd_preview(args: argparse.Namespace) -> int:
    """Run ``bctscan rig preview``: one live-view frame into an image file.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line.

    Returns
    -------
    int
        The exit code: 0 (a failure raises, with its own exit code).
    """
    from bctscan.io import write_image
    from bctscan.rig._preview import live_preview

    if args.port:
        from bctscan.rig._gphoto import GPhoto2Camera

        cam, rig, what = (
            GPhoto2Camera(args.port, name=f"camera on {args.port}"),
            None,
            f"camera on {args.port}",
        )
    else:
        report = open_cli_rig(args.profile)
        rig, what = report.rig, f"{args.role} camera"
        cam = getattr(rig, args.role)
        if cam is None:
            from bctscan.rig._gphoto import GPhoto2Camera, list_cameras

            found = (
                list_cameras()
                if (getattr(report, "kind", "") or rig.profile.kind) == "gphoto2"
                else []
            )
            if len(found) != 1:
                close_cameras(rig)
                raise DeviceError(
                    f"no {args.role} camera: "
                    + "; ".join(report.notes or rig.missing())
                    + "; name one with --port (see 'bctscan rig list')"
                )
            close_cameras(rig)
            rig = None
            cam, what = (
                GPhoto2Camera(found[0][1], name=args.role),
                f"only camera ({found[0][0]} on {found[0][1]})",
            )
    try:
        img = live_preview(cam)
    finally:
        if rig is not None:
            close_cameras(rig)
        elif hasattr(cam, "close"):
            cam.close()
    write_image(args.output, img[:, :, ::-1])
    print(f"wrote {args.output}: {img.shape[1]}x{img.shape[0]} live view of the {what}")
    return 0
