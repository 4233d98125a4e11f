"""The virtual rig's calibration views as the calibration wizard takes them.

Decoded left/right chessboard pairs and the board they show, from the rig's world.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from bctscan.rig._rig import Rig


def calibration_pairs(
    rig: Rig, progress: Callable[[str, float], object] | None = None
) -> list[tuple[np.ndarray, np.ndarray, str]]:
    """The virtual rig's chessboard views, decoded, as the calibration wizard takes them.

    Parameters
    ----------
    rig : Rig
        A virtual rig (:func:`virtual_rig`: ``rig.world`` is set).
    progress : callable(stage, fraction), optional
        Passed to :func:`bctscan.sim.render_calibration_views`.

    Returns
    -------
    list of (left, right, name)
        ``left``, ``right``: (M, N) uint8 grey images; ``name``: ``"view00"``, ... in view order.
        Views rendered for only one camera are left out.
    """
    import cv2

    from bctscan.sim._simulate import render_calibration_views

    files = render_calibration_views(rig.world, progress)  # type: ignore[attr-defined]
    pairs: list[tuple[np.ndarray, np.ndarray, str]] = []
    for name in sorted(k for k in files if k.startswith("calib/left_")):
        rname = name.replace("calib/left_", "calib/right_")
        if rname not in files:
            continue
        left, right = (
            cv2.imdecode(np.frombuffer(files[n], np.uint8), cv2.IMREAD_GRAYSCALE)
            for n in (name, rname)
        )
        if left is None or right is None:  # not a picture: left out like a one-camera view
            continue
        view = name.split("/")[-1].replace("left_", "view").rsplit(".", 1)[0]
        pairs.append((left, right, view))
    return pairs


def calibration_board(rig: Rig) -> dict | None:
    """The chessboard the virtual rig's calibration views show.

    Parameters
    ----------
    rig : Rig

    Returns
    -------
    dict or None
        ``board.json``'s content (``cols``, ``rows``: inner corners; ``square_mm``); None for a
        rig that is not virtual.
    """
    world = getattr(rig, "world", None)
    if world is None:
        return None
    import json

    from bctscan.sim._calibration import board_json

    return json.loads(board_json(world.config.calibration))
