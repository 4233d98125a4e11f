"""Session fixtures for rendered virtual-rig scenes (owned by the sim module).

``sim_default`` / ``sim_hard``: full-size (3008 x 2000) captures, seed 0.
``sim_small``: the default scene at scale 0.5 (1504 x 1000), seed 0.

Each returns the capture folder's ``Path`` (see ``bctscan.sim.simulate`` for the layout;
``bctscan.sim.load_truth(path)`` reads the ground truth). Renders are cached under
``~/.cache/bctscan-tests/<key>/capture`` where the key hashes the renderer's source
(``bctscan/sim``, ``bctscan/rig/_pattern.py``, ``_profile.py``, ``_capture_folder.py``), the scene,
seed and scale: a re-run is instant, a changed renderer re-renders. A file lock keeps two
test sessions from rendering the same scene at once. ``BCTSCAN_TEST_CACHE`` overrides the
cache root.
"""

from __future__ import annotations

import fcntl
import hashlib
import os
import shutil
from pathlib import Path

import pytest

__all__ = ["cached_capture", "sim_default", "sim_hard", "sim_small"]

_PKG = Path(__file__).resolve().parents[1] / "bctscan"
_SOURCES = [
    _PKG / "sim",
    _PKG / "rig" / "_pattern.py",
    _PKG / "rig" / "_profile.py",
    _PKG / "rig" / "_capture_folder.py",
    _PKG / "constants.py",
]


def _source_digest() -> str:
    h = hashlib.sha256()
    files: list[Path] = []
    for src in _SOURCES:
        files.extend(sorted(src.rglob("*.py")) if src.is_dir() else [src])
    for f in files:
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def cache_root() -> Path:
    return Path(os.environ.get("BCTSCAN_TEST_CACHE", Path.home() / ".cache" / "bctscan-tests"))


def cached_capture(scene, seed: int = 0, scale: float = 1.0, *, calibration: bool = True) -> Path:
    """Render (or reuse) a virtual capture; returns the capture folder path.

    ``scene`` is a built-in scene name or a :class:`bctscan.sim.SceneConfig` (cached by its
    ``name`` and content).
    """
    from bctscan.rig._capture_folder import CaptureFolder
    from bctscan.sim import simulate

    config = scene
    if not isinstance(scene, str):
        text = scene.model_dump_json()
        scene = f"{scene.name}-{hashlib.sha256(text.encode()).hexdigest()[:8]}"
    ident = f"{_source_digest()}|{scene}|{seed}|{scale}|{calibration}"
    key = hashlib.sha256(ident.encode()).hexdigest()[:20]
    root = cache_root() / f"{scene}-s{seed}-x{scale:g}-{key}"
    dest = root / "capture"
    root.mkdir(parents=True, exist_ok=True)
    # drop renders of this scene made by older renderer versions
    for old in cache_root().glob(f"{scene}-s{seed}-x{scale:g}-*"):
        if old != root and (old / ".lock").exists():
            shutil.rmtree(old, ignore_errors=True)
    with open(root / ".lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            if dest.is_dir():
                try:
                    if not CaptureFolder(dest).verify():
                        return dest
                except Exception:  # noqa: BLE001 - an unreadable cached render is made again
                    pass
                shutil.rmtree(dest, ignore_errors=True)
            simulate(config, dest, seed=seed, scale=scale, calibration=calibration)
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)
    return dest


@pytest.fixture(scope="session")
def sim_default() -> Path:
    """Full-size default scene (light skin, mild hot spot), seed 0."""
    return cached_capture("default", 0, 1.0)


@pytest.fixture(scope="session")
def sim_hard() -> Path:
    """Full-size hard scene (dark skin, marks, scar, lumpectomy defect, strong hot spot), seed 0."""
    return cached_capture("hard", 0, 1.0)


@pytest.fixture(scope="session")
def sim_small() -> Path:
    """Default scene at scale 0.5 (1504 x 1000), seed 0."""
    return cached_capture("default", 0, 0.5)
