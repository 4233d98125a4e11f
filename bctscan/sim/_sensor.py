"""The virtual DSLR's sensor: linear light in, the camera's 8- or 16-bit image out.

Exposure, vignetting, lens blur, shot and read noise (luminance per pixel, chroma at half
resolution), white balance on the raw signal and the tone curve, per camera
(:class:`~bctscan.sim.SensorOverride`). :meth:`bctscan.sim.World.sensor` calls it.
"""

from __future__ import annotations

import cv2
import numpy as np

from bctscan.sim._camera import PinholeCamera
from bctscan.sim._config import SceneConfig


def dslr_image(
    linear: np.ndarray,
    cam: PinholeCamera,
    rng: np.random.Generator,
    output: str = "jpeg",
    *,
    config: SceneConfig,
    camera_stops: float = 0.0,
    cache: dict,
) -> np.ndarray:
    """Linear RGB (H, W, 3) -> a camera's BGR like a DSLR.

    Exposure, vignetting, blur, noise, white balance, tone curve. A grey (H, W) image
    gives a grey (H, W) result (same noise model, no white balance).

    Parameters
    ----------
    linear : (H, W, 3) or (H, W) float32, linear light, 1.0 = saturation at exposure 1
    cam : PinholeCamera
        Its name picks the per-camera :class:`~bctscan.sim.SensorOverride`.
    rng : numpy Generator
    output : {"jpeg", "png16", "tiff12"}
        ``"jpeg"``: uint8 0-255; ``"png16"``: uint16 0-65535; ``"tiff12"``: uint16 0-4095.
    config : SceneConfig
        The scene: its sensor (and the camera's override) and its light's exposure.
    camera_stops : float
        Exposure set on this camera relative to the scene's, stops (``World.camera_stops``).
    cache : dict
        Where the vignetting maps and tone look-up tables are kept between calls.

    Returns
    -------
    (H, W, 3) BGR or (H, W) grey ndarray, uint8 or uint16
    """
    sp = config.sensor
    ov = sp.override(cam.name)
    H, W = linear.shape[:2]
    grey = linear.ndim == 2
    img = linear * np.float32(config.light.exposure)
    stops = (ov.exposure_stops if ov is not None else 0.0) + camera_stops
    if stops:
        img *= np.float32(2.0**stops)
    if sp.vignetting > 0:
        vig = _vignette(cam, sp.vignetting, cache)
        img *= vig if grey else vig[..., None]
    blur = sp.blur_px if ov is None or ov.blur_px is None else ov.blur_px
    if blur > 0:
        img = cv2.GaussianBlur(img, (0, 0), blur)
    fw = np.float32(sp.full_well_e)
    e = np.clip(img, 0, None) * fw
    # luminance noise per pixel, chroma noise at half resolution (as after demosaicing)
    noise = rng.standard_normal((H, W), dtype=np.float32)
    if not grey:
        h2, w2 = (H + 1) // 2, (W + 1) // 2
        chroma = rng.standard_normal((h2, w2, 3), dtype=np.float32) * np.float32(0.6)
        noise = noise[..., None] + cv2.resize(chroma, (W, H), interpolation=cv2.INTER_LINEAR)
    e += noise * np.sqrt(e + np.float32(sp.read_noise_e**2))
    if ov is not None and not grey and tuple(ov.white_balance) != (1.0, 1.0, 1.0):
        # gains on the raw signal, clipped where the sensor saturated
        e = np.minimum(np.clip(e, 0, fw) * np.asarray(ov.white_balance, dtype=np.float32), fw)
    gamma = sp.gamma if ov is None or ov.gamma is None else ov.gamma
    if output == "jpeg":  # tone curve through a 16-bit look-up table
        q = np.clip(e * np.float32(65535.0 / sp.full_well_e), 0, 65535).astype(np.uint16)
        out = _tone_lut(gamma, cache)[q]
    else:  # high bit depth: the tone curve in float, rounded once
        top = {"png16": 65535.0, "tiff12": 4095.0}[output]
        v = np.clip(e / fw, 0.0, 1.0)
        if gamma != 1.0:
            v = v ** np.float32(1.0 / gamma)
        out = np.rint(v * np.float32(top)).astype(np.uint16)
    return out if grey else np.ascontiguousarray(out[..., ::-1])  # RGB -> BGR


def _vignette(cam: PinholeCamera, vignetting: float, cache: dict) -> np.ndarray:
    key = ("vig", cam.name, cam.width, cam.height)
    if key not in cache:
        H, W = cam.height, cam.width
        yy, xx = np.mgrid[0:H, 0:W].astype(np.float32)
        r2 = ((xx - cam.K[0, 2]) ** 2 + (yy - cam.K[1, 2]) ** 2) / np.float32(
            (W / 2) ** 2 + (H / 2) ** 2
        )
        cache[key] = (1.0 - np.float32(vignetting) * r2).astype(np.float32)
    return cache[key]


def _tone_lut(gamma: float, cache: dict) -> np.ndarray:
    key = ("lut", float(gamma))
    if key not in cache:
        v = np.arange(65536, dtype=np.float64) / 65535.0
        cache[key] = np.clip(np.rint(255.0 * v ** (1.0 / gamma)), 0, 255).astype(np.uint8)
    return cache[key]
