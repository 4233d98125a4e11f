"""``simulate()``: one virtual capture folder with calibration views and ground truth."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from bctscan.rig._capture_folder import CaptureFolder, write_capture
from bctscan.sim._calibration import board_json, board_poses, render_board_linear, room_background
from bctscan.sim._config import SceneConfig
from bctscan.sim._ground_truth import ground_truth
from bctscan.sim._render import World
from bctscan.sim._scenes import resolve_scene
from bctscan.sim._truth import TRUTH_NPZ, TRUTH_PLY, npz_bytes, ply_bytes


def render_calibration_views(
    world: World, progress: Callable[[str, float], object] | None = None
) -> dict[str, bytes]:
    """The chessboard views of a world, as the files of a capture's ``calib/`` folder.

    Each camera's exposure, blur and JPEG quality overrides apply (not its white balance:
    the views are rendered grey, then tinted); they are JPEG whatever ``SensorParams.output``.

    Parameters
    ----------
    world : World
        The scene (its ``config.calibration`` says how many views, which board).
    progress : callable(stage: str, fraction: float), optional
        Called as views are rendered.

    Returns
    -------
    dict of str to bytes
        ``calib/left_NN.jpg``, ``calib/right_NN.jpg`` and ``calib/board.json``; empty when
        the scene has no calibration views.
    """
    p = world.config.calibration
    out: dict[str, bytes] = {}
    if p.views == 0:
        return out
    rig = world.rig
    cams = [rig.left, rig.right]
    rng = np.random.default_rng([world.seed, 555])
    poses = board_poses(p, cams, world.profile.geometry.standoff_mm, rng)
    bgs = {c.name: room_background(c, world.seed + i) for i, c in enumerate(cams)}
    # warm room light: a fixed white-balance tint on the 8-bit grey (B, G, R)
    tint = np.stack(
        [np.clip(np.rint(np.arange(256) * f), 0, 255).astype(np.uint8) for f in (0.9, 0.97, 1.0)]
    )
    for k, pose in enumerate(poses):
        for cam in cams:
            lin = render_board_linear(cam, world.rays(cam), pose, p, bgs[cam.name])
            rng_v = np.random.default_rng([world.seed, 31, k, 1 if cam.name == "left" else 2])
            g = world.sensor(lin, cam, rng_v)
            img = np.stack([tint[0][g], tint[1][g], tint[2][g]], axis=-1)
            out[f"calib/{cam.name}_{k:02d}.jpg"] = world.encode(img, cam.name)
        if progress:
            progress("calibration views", (k + 1) / len(poses))
    out["calib/board.json"] = board_json(p)
    return out


def simulate(
    scene: str | Path | SceneConfig = "default",
    out: str | Path = "capture",
    seed: int = 0,
    scale: float = 1.0,
    *,
    calibration: bool = True,
    progress: Callable[[str, float], None] | None = None,
) -> CaptureFolder:
    """Render a virtual capture folder.

    Parameters
    ----------
    scene : str, path or SceneConfig
        ``"default"``, ``"hard"``, ``"ptotic"``, ``"plane"``, a JSON/YAML scene file, or a config.
    out : path
        The capture folder to create (must not exist).
    seed : int
        Same seed, same scene, same scale -> bit-identical images and truth.
    scale : float
        Image size and focal length factor (0.5 -> 1504 x 1000 px), for fast tests.
    calibration : bool
        Also render the chessboard views (``calib/``).
    progress : callable(stage, fraction), optional

    Returns
    -------
    CaptureFolder
        With extras ``calib/``, ``truth/truth.npz``, ``truth/mesh.ply``, ``scene.json``;
        ``meta["render_s"]`` holds the stage timings.
    """
    from bctscan.sim._virtual_rig import VirtualCamera, virtual_rig

    cfg = resolve_scene(scene)
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    rig = virtual_rig(cfg, seed, scale=scale)
    world: World = rig.world  # type: ignore[attr-defined]
    timings["world"] = time.perf_counter() - t0
    if progress:
        progress("world", 1.0)
    t = time.perf_counter()
    shot = rig.capture()
    timings["stereo_pair+side"] = time.perf_counter() - t
    for role, cam in (("left", rig.left), ("right", rig.right), ("side", rig.side)):
        if isinstance(cam, VirtualCamera) and cam.last_render_s is not None:
            timings[role] = cam.last_render_s
    if progress:
        progress("capture", 1.0)
    t = time.perf_counter()
    truth = ground_truth(world)
    extras = {
        TRUTH_NPZ: npz_bytes(truth.arrays()),
        TRUTH_PLY: ply_bytes(truth.vertices, truth.faces),
        "scene.json": cfg.model_dump_json(indent=2).encode(),
    }
    timings["truth"] = time.perf_counter() - t
    if progress:
        progress("truth", 1.0)
    if calibration:
        t = time.perf_counter()
        extras.update(render_calibration_views(world, progress))
        timings["calibration"] = time.perf_counter() - t
    meta = {
        "virtual": True,
        "scene": cfg.name,
        "seed": int(seed),
        "scale": float(scale),
        "rays_cast": int(world.rays_cast),
        "render_s": {k: round(float(v), 3) for k, v in timings.items() if v is not None},
    }
    t = time.perf_counter()
    folder = write_capture(out, shot, world.profile, extra_files=extras, meta=meta)
    timings["write"] = time.perf_counter() - t
    return folder
