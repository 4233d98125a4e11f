"""Stage 2 — FFT high-pass: the image minus its Gaussian low-pass (computed in Fourier space).

As in the paper, the low frequencies (shading, the slow part of birthmarks and of the beam)
are removed by multiplying the spectrum by a Gaussian, transforming back and subtracting; in
Fourier space that is one multiplication by ``1 - exp(-2 pi^2 sigma^2 |f|^2)``.
"""

from __future__ import annotations

from typing import Any, cast

import numpy as np
import numpy.typing as npt
import scipy.fft as sfft


def highpass_transfer(
    shape: tuple[int, int], sigma_px: float, *, dtype: npt.DTypeLike = np.float32
) -> np.ndarray:
    """Transfer function of the high-pass on the ``rfft2`` grid.

    Parameters
    ----------
    shape : (M, N)
        Image shape.
    sigma_px : float
        Spatial sigma of the Gaussian low-pass, px.
    dtype : numpy dtype
        Of the result.

    Returns
    -------
    (M, N // 2 + 1) ndarray
        ``1 - exp(-2 pi^2 sigma^2 (fx^2 + fy^2))``, fx/fy in cycles per pixel.
    """
    m, n = shape
    fy = sfft.fftfreq(m).astype(dtype)[:, None]
    fx = sfft.rfftfreq(n).astype(dtype)[None, :]
    out: Any = 1.0 - np.exp(-2.0 * np.pi**2 * sigma_px**2 * (fx * fx + fy * fy))
    return cast(np.ndarray, out.astype(dtype))


def highpass(
    image: np.ndarray, sigma_px: float, *, workers: int = 1, spectrum: np.ndarray | None = None
) -> np.ndarray:
    """High-pass an image: ``image - GaussianLowPass(image)`` via the FFT.

    Parameters
    ----------
    image : (M, N) float ndarray
    sigma_px : float
        Spatial sigma of the Gaussian low-pass, px (about one stripe period removes shading
        while keeping the stripes).
    workers : int
        FFT threads.
    spectrum : (M, N // 2 + 1) complex ndarray, optional
        ``scipy.fft.rfft2(image)`` if already computed.

    Returns
    -------
    (M, N) float32 ndarray

    Examples
    --------
    >>> import numpy as np
    >>> img = np.full((64, 64), 0.7, np.float32)
    >>> bool(np.abs(highpass(img, 5.0)).max() < 1e-5)
    True
    """
    img = np.asarray(image, dtype=np.float32)
    spec = sfft.rfft2(img, workers=workers) if spectrum is None else spectrum
    out = sfft.irfft2(spec * highpass_transfer(img.shape, sigma_px), s=img.shape, workers=workers)
    return cast(np.ndarray, out.astype(np.float32, copy=False))
