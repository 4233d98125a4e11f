"""The virtual rig: simulated DSLRs and projector looking at a parametric mannequin.

:class:`VirtualCamera` and :class:`VirtualProjector` satisfy :class:`bctscan.rig.Camera` and
:class:`bctscan.rig.Projector`; :func:`virtual_rig` assembles them into a
:class:`bctscan.rig.Rig` over one :class:`bctscan.sim.World`. Importing :mod:`bctscan.sim`
registers the ``"virtual"`` rig kind, so :func:`bctscan.rig.open_rig` opens it without ``rig``
importing ``sim``. A camera renders what the
projector shows at the moment it is triggered (the stripe slide analytically, black, white,
or any other slide sampled), so the capture code cannot tell it from the real rig.
"""

from __future__ import annotations

import threading
import time

import numpy as np

from bctscan.rig._devices import CameraStatus, Frame, Projector
from bctscan.rig._profile import RigProfile
from bctscan.rig._registry import register_rig_kind
from bctscan.rig._rig import Rig


class VirtualProjector:
    """A projector whose slide the virtual cameras look up when they expose."""

    def __init__(self) -> None:
        self.slide: np.ndarray | None = None

    def show(self, slide: np.ndarray) -> None:
        """Show a slide (what the virtual cameras' next render lights the scene with).

        Parameters
        ----------
        slide : ndarray
            The projector image (the stripe slide renders analytically).
        """
        self.slide = np.asarray(slide)

    def black(self) -> None:
        """Show nothing (the projector dark)."""
        self.slide = None

    def white(self) -> None:
        """Show a plain white slide."""
        self.slide = "white"  # type: ignore[assignment]


class VirtualCamera:
    """One simulated DSLR of a :class:`~bctscan.sim.World` (``role`` left, right or side).

    ``capture()`` renders the current projector slide, applies the sensor and returns the
    file bytes with metadata, like a camera would: JPEG, or for the stereo pair the scene's
    16-bit PNG or 12-bit TIFF (``SensorParams.output``). Renders are deterministic: the
    same world seed gives bit-identical files.

    Parameters
    ----------
    world : World
        The simulated scene this camera belongs to.
    role : {"left", "right", "side"}
        Which of the world's cameras it is.
    projector : VirtualProjector
        The projector whose slide the renders show.
    """

    def __init__(self, world, role: str, projector: VirtualProjector) -> None:
        self.world = world
        self.role = role
        self.projector = projector
        spec = getattr(world.profile, role)
        self.name = f"virtual-{role}"
        self.serial = spec.serial or f"VIRTUAL-{role[0].upper()}"
        self.last_render_s: float | None = None
        self._lock = threading.Lock()

    def _mode(self):
        sl = self.projector.slide
        if sl is None:
            return "off"
        if isinstance(sl, str):
            return sl
        if sl.shape[:2] == self.world._slide.shape and np.array_equal(
            sl if sl.ndim == 2 else sl[..., 0], self.world._slide
        ):
            return "pattern"
        if not np.any(sl):
            return "off"
        return sl

    def capture(self) -> Frame:
        """Render, encode and return one picture, like a camera's shutter release.

        Returns
        -------
        Frame
            The file bytes, suffix, trigger time, serial, exposure and ISO; ``extra`` holds the
            render time.
        """
        t_trigger = time.time()
        with self._lock:
            t0 = time.perf_counter()
            img = self.world.render(self.role, self._mode())
            data = self.world.encode(img, self.role)
            self.last_render_s = time.perf_counter() - t0
        return Frame(
            data=data,
            suffix=self.world.suffix(self.role),
            timestamp=t_trigger,
            serial=self.serial,
            exposure_s=self.exposure()[0],
            iso=int(round(self.exposure()[1])),
            extra={"virtual": True, "render_s": round(self.last_render_s, 3)},
        )

    def exposure(self) -> tuple[float, float]:
        """``(shutter_s, iso)`` this camera is set to (1/60 s, ISO 200 unless changed).

        Returns
        -------
        shutter_s, iso : float
            The shutter time (s) and ISO.
        """
        return self.world.exposure(self.role)

    def set_exposure(self, shutter_s: float, iso: float) -> tuple[float, float]:
        """Set shutter time (s) and ISO: a linear gain on the light (``World.set_exposure``).

        Parameters
        ----------
        shutter_s : float
            Shutter time, s.
        iso : float
            ISO sensitivity.

        Returns
        -------
        shutter_s, iso : float
            The values accepted.
        """
        return self.world.set_exposure(self.role, shutter_s, iso)

    def status(self) -> CameraStatus:
        """The camera's status (always connected, full battery and card).

        Returns
        -------
        CameraStatus
            Model, serial, battery and card, and the message "simulated".
        """
        return CameraStatus(
            connected=True,
            model="virtual DSLR",
            serial=self.serial,
            battery_percent=100,
            card_free_mb=1e6,
            message="simulated",
        )

    def preview(self) -> np.ndarray | None:
        """Live view: what this camera sees now, about ``PREVIEW_WIDTH`` px wide, (H, W, 3) RGB.

        Rendered from a low-resolution twin of the world (built on first use, shared by the
        rig's cameras), like a DSLR's live view is a low-resolution read-out of its sensor.

        Returns
        -------
        (H, W, 3) uint8 ndarray or None
            The live view, RGB.
        """
        twin = _preview_world(self.world)
        img = twin.render(self.role, self._mode()).astype(np.float32)
        # live view is auto-exposed: bring the brightest skin up to a comfortable level
        gain = 220.0 / max(float(np.percentile(img, 99.5)), 1.0)
        return np.ascontiguousarray(
            np.clip(img * min(gain, 4.0), 0, 255).astype(np.uint8)[:, :, ::-1]
        )


#: Width of the virtual cameras' live view, px.
PREVIEW_WIDTH = 480

_preview_lock = threading.Lock()


def _preview_world(world):
    """The low-resolution twin of ``world`` used for live view (cached on the world)."""
    with _preview_lock:
        twin = getattr(world, "_preview_twin", None)
        if twin is None:
            from bctscan.sim._render import World

            scale = PREVIEW_WIDTH / world.config.rig.left.width
            twin = World(world.config, world.seed, scale)
            world._preview_twin = twin
        return twin


def virtual_rig(scene="default", seed: int = 0, *, scale: float = 1.0) -> Rig:
    """A :class:`~bctscan.rig.Rig` of virtual devices looking at a scene.

    Parameters
    ----------
    scene : str, path or SceneConfig
        A named scene (``default``, ``hard``, ``ptotic``, ``plane``), a JSON/YAML scene file, or
        a config object.
    seed : int
    scale : float
        Image size and focal length factor (0.5 -> 1504 x 1000).

    Returns
    -------
    Rig
        With ``rig.world`` set to the :class:`~bctscan.sim.World` it renders.
    """
    from bctscan.sim._render import World
    from bctscan.sim._scenes import resolve_scene

    world = World(resolve_scene(scene), seed, scale)
    projector = VirtualProjector()
    side = VirtualCamera(world, "side", projector) if world.profile.side is not None else None
    rig = Rig(
        world.profile,
        VirtualCamera(world, "left", projector),
        VirtualCamera(world, "right", projector),
        projector,
        side,
    )
    rig.world = world  # type: ignore[attr-defined]
    rig.extras_source = lambda: truth_files(world)
    return rig


def truth_files(world) -> dict[str, bytes]:
    """The ground-truth files a capture of ``world`` carries.

    Parameters
    ----------
    world : World
        The virtual rig's world.

    Returns
    -------
    dict of str to bytes
        ``truth/truth.npz`` (the true surface per pixel) and ``truth/mesh.ply`` (the true mesh,
        mm, left-camera frame).
    """
    from bctscan.sim._ground_truth import ground_truth
    from bctscan.sim._truth import TRUTH_NPZ, TRUTH_PLY, npz_bytes, ply_bytes

    truth = ground_truth(world)
    return {TRUTH_NPZ: npz_bytes(truth.arrays()), TRUTH_PLY: ply_bytes(truth.vertices, truth.faces)}


class MirrorProjector:
    """A projector that forwards every slide to two: the virtual scene's and a display.

    Parameters
    ----------
    inner : Projector
        The projector the virtual cameras look at.
    screen : Projector
        Where the operator sees the slide (e.g. the app's full-screen window).
    """

    def __init__(self, inner: Projector, screen: Projector) -> None:
        self.inner, self.screen = inner, screen

    def show(self, slide: np.ndarray) -> None:
        """Show a slide on both projectors.

        Parameters
        ----------
        slide : ndarray
            The projector image.
        """
        self.screen.show(slide)
        self.inner.show(slide)

    def black(self) -> None:
        """Turn both dark."""
        self.screen.black()
        self.inner.black()

    def white(self) -> None:
        """Show white on both."""
        self.screen.white()
        self.inner.white()


def open_virtual_rig(
    profile: RigProfile,
    projector: Projector | None,
    *,
    scene: str = "default",
    seed: int = 0,
    scale: float = 1.0,
) -> Rig:
    """The ``"virtual"`` rig kind's opener (see :func:`bctscan.rig.open_rig`).

    Parameters
    ----------
    profile : RigProfile
        Ignored: the scene defines the virtual rig's cameras and projector.
    projector : Projector or None
        A display to mirror the slides to; the virtual cameras still see the scene's projector.
    scene : str, path or SceneConfig
    seed : int
    scale : float
        Image size and focal length factor.

    Returns
    -------
    Rig
        As :func:`virtual_rig`.
    """
    rig = virtual_rig(scene, seed, scale=scale)
    if projector is not None and rig.projector is not None:
        rig.projector = MirrorProjector(rig.projector, projector)
    return rig


register_rig_kind("virtual", open_virtual_rig)
