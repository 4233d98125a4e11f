"""Validation plots as PNG (matplotlib, Agg canvas; never pyplot, never Qt).

Every function returns the :class:`matplotlib.figure.Figure` and, when ``path`` is given,
writes it atomically (a failed write leaves no half file).
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from bctscan import constants
from bctscan.errors import InputError
from bctscan.io import atomic_write_bytes

#: Colours shared by the plots (colour-blind safe, Okabe-Ito).
BLUE, ORANGE, GREEN, RED, GREY = "#0072B2", "#E69F00", "#009E73", "#D55E00", "#999999"
ROI_FILL = "#F0E442"

#: Most faces drawn with tripcolor; larger meshes are shown binned (fast, same look).
MAX_TRIPCOLOR_FACES = 150_000


def new_figure(width_in: float = 8.0, height_in: float = 4.5, dpi: int = 120) -> Figure:
    """A matplotlib Figure with its own Agg canvas (no pyplot, no global state).

    Parameters
    ----------
    width_in, height_in : float
        Size, inches.
    dpi : int
        Resolution, dots per inch.

    Returns
    -------
    Figure
        The empty figure (constrained layout).
    """
    fig = Figure(figsize=(width_in, height_in), dpi=dpi, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def figure_bytes(fig: Figure, fmt: str = "png") -> bytes:
    """Render a figure to bytes.

    Parameters
    ----------
    fig : Figure
        The figure.
    fmt : str
        A matplotlib format name: ``"png"``, ``"pdf"``, ``"svg"``.

    Returns
    -------
    bytes
        The rendered file.
    """
    buf = io.BytesIO()
    fig.savefig(buf, format=fmt)
    return buf.getvalue()


def save_figure(fig: Figure, path: str | Path) -> Path:
    """Write a figure atomically; the format follows the suffix (.png, .pdf, .svg).

    Parameters
    ----------
    fig : Figure
        The figure.
    path : str or Path
        The file to write.

    Returns
    -------
    Path
        The file written.
    """
    path = Path(path)
    fmt = path.suffix.lower().lstrip(".")
    if fmt not in ("png", "pdf", "svg"):
        raise InputError(f"plot {path}: use a .png, .pdf or .svg file name")
    atomic_write_bytes(path, figure_bytes(fig, fmt))
    return path


def _finish(fig: Figure, path) -> Figure:
    if path is not None:
        save_figure(fig, path)
    return fig


# -- contour error --------------------------------------------------------------------------


def draw_contour_error(ax, contours, labels=None) -> None:
    """Draw one or more :class:`~bctscan.assess.ContourError` curves on ``ax``.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        Where to draw.
    contours : ContourError or sequence of ContourError
        The curves (mm along the torso height).
    labels : list of str, optional
        One legend label per curve (default ``"vs <source>"``).
    """
    if not isinstance(contours, Sequence):
        contours = [contours]
    if not contours:
        raise InputError("no contour error to plot")
    labels = labels or [f"vs {c.source}" for c in contours]
    colours = [BLUE, ORANGE, GREEN, RED]
    roi = next((c.roi_range_mm for c in contours if c.roi_range_mm is not None), None)
    if roi is not None:
        ax.axvspan(roi[0], roi[1], color=ROI_FILL, alpha=0.25, lw=0, label="breast ROI")
    ax.axhline(0.0, color=GREY, lw=0.8)
    lim = max(1.0, float(np.nanmax([c.max for c in contours])) * 1.3)
    shown_steep = shown_gap = False
    for i, (c, lab) in enumerate(zip(contours, labels)):
        col = colours[i % len(colours)]
        h = c.height_mm
        e = c.error_mm.astype(float).copy()
        valid = getattr(c, "valid", np.ones(len(e), bool))
        covered = getattr(c, "covered", None)
        covered = np.ones(len(e), bool) if covered is None else np.asarray(covered, bool)
        steep = ~valid & covered
        if steep.any():
            ax.plot(
                h[steep],
                e[steep],
                ".",
                ms=3,
                color=GREY,
                label=None if shown_steep else "excluded: silhouette nearly horizontal",
            )
            shown_steep = True
        if (~covered).any():
            # missing data, not error: shade the heights, mark the (clipped) per-row offsets
            runs = np.flatnonzero(np.diff(np.concatenate([[0], (~covered).astype(np.int8), [0]])))
            for k, (s0, s1) in enumerate(zip(runs[::2], runs[1::2])):
                ax.axvspan(
                    h[s0],
                    h[s1 - 1],
                    color=GREY,
                    alpha=0.18,
                    lw=0,
                    label=None
                    if (shown_gap or k)
                    else "excluded: not covered by the scan (hole, scan edge)",
                )
            ax.plot(
                h[~covered],
                np.clip(e[~covered], -0.97 * lim, 0.97 * lim),
                "x",
                ms=3,
                mew=0.8,
                color=GREY,
            )
            shown_gap = True
        e[~valid] = np.nan
        # break the line across missing rows instead of bridging them
        gaps = np.flatnonzero(np.diff(c.rows) > 1)
        if len(gaps):
            h = np.insert(h, gaps + 1, np.nan)
            e = np.insert(e, gaps + 1, np.nan)
        text = lab
        if np.isfinite(c.max_roi):
            where = "in ROI " if roi is not None else ""
            text = f"{lab}: max |error| {where}{c.max_roi:.2f} mm (circled)"
        ax.plot(h, e, color=col, lw=1.2, label=text)
        if np.isfinite(c.max_roi):
            use = c.in_roi & valid
            j = np.flatnonzero(use)[np.argmax(np.abs(c.error_mm[use]))]
            ax.plot(c.height_mm[j], c.error_mm[j], "o", ms=9, mfc="none", mec=col, mew=1.8)
    ax.set_xlabel("torso height (mm, up)")
    ax.set_ylabel("contour error (mm, + = outside reference)")
    ax.grid(True, alpha=0.3)
    ax.set_ylim(-lim, lim)
    ax.legend(loc="best", fontsize=8, framealpha=0.9)


def plot_contour_error(contours, path=None, *, labels=None, title: str | None = None) -> Figure:
    """Contour error (mm) along the torso height, ROI shaded, maximum in the ROI annotated.

    Parameters
    ----------
    contours : ContourError or list of them
        E.g. against the reference mesh and against the side image.
    path : .png/.pdf/.svg, optional
    labels : list of str, optional
    title : str, optional

    Returns
    -------
    Figure
        The plot (also written to ``path`` when given).
    """
    fig = new_figure(8.0, 4.5)
    ax = fig.add_subplot()
    draw_contour_error(ax, contours, labels)
    ax.set_title(title or "Side-view contour error along the torso")
    return _finish(fig, path)


# -- error histogram ------------------------------------------------------------------------


def draw_error_histogram(ax, errors, in_roi=None, *, bins: int = 60) -> None:
    """Draw the histogram of per-vertex errors on ``ax`` (ROI overlaid, mean and p95 marked).

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        Where to draw.
    errors : (N,) array_like, mm
        Per-vertex errors (non-finite ones left out).
    in_roi : (N,) array_like of bool, optional
        Which vertices are in the breast ROI.
    bins : int
        Number of bins.
    """
    e = np.asarray(errors, dtype=float)
    e = e[np.isfinite(e)]
    if len(e) == 0:
        raise InputError("no errors to plot")
    top = max(float(np.percentile(e, 99.9)), 1e-3)
    top = min(max(top * 1.1, 0.5), max(float(e.max()), 0.5))
    edges = np.linspace(0.0, top, bins + 1)
    clipped = np.clip(e, 0, top)
    ax.hist(clipped, bins=edges, color=BLUE, alpha=0.75, label=f"all vertices ({len(e):,})")
    if in_roi is not None:
        r = np.asarray(in_roi, bool)
        if r.shape == np.asarray(errors).shape and r.any():
            er = np.asarray(errors, float)[r]
            ax.hist(
                np.clip(er[np.isfinite(er)], 0, top),
                bins=edges,
                histtype="step",
                color=RED,
                lw=1.5,
                label=f"breast ROI ({int(r.sum()):,})",
            )
    mean, p95 = float(e.mean()), float(np.percentile(e, 95))
    ax.axvline(mean, color="k", lw=1.2, ls="-", label=f"mean {mean:.3f} mm")
    ax.axvline(p95, color="k", lw=1.2, ls="--", label=f"95th percentile {p95:.3f} mm")
    over = int((e > top).sum())
    n_gross = int((e > constants.GROSS_ERROR_MM).sum())
    note = f"gross > {constants.GROSS_ERROR_MM:g} mm: {n_gross}"
    if over:
        note += f"\n{over:,} above {top:.2f} mm (max {e.max():.2f}) in the last bin"
    ax.set_xlabel("distance to the true surface (mm)")
    ax.set_ylabel("vertices")
    ax.set_xlim(0, top)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, title=note, title_fontsize=8, loc="upper right")


def plot_error_histogram(errors, path=None, *, in_roi=None, title: str | None = None) -> Figure:
    """Histogram of per-vertex errors (mm), ROI overlaid, mean and 95th percentile marked.

    Parameters
    ----------
    errors : (N,) array_like, mm, or AccuracyReport
        Per-vertex errors, or a report holding them (and its ROI flags).
    path : .png/.pdf/.svg, optional
        Also write the plot here.
    in_roi : (N,) array_like of bool, optional
        Which vertices are in the breast ROI.
    title : str, optional
        The plot's title.

    Returns
    -------
    Figure
        The plot.
    """
    if hasattr(errors, "errors") and hasattr(errors, "in_roi"):
        errors, in_roi = errors.errors, errors.in_roi if in_roi is None else in_roi
    fig = new_figure(7.0, 4.2)
    ax = fig.add_subplot()
    draw_error_histogram(ax, errors, in_roi)
    ax.set_title(title or "Reconstruction error")
    return _finish(fig, path)


# -- error map ------------------------------------------------------------------------------


def draw_error_map(
    ax,
    vertices,
    faces,
    values,
    *,
    vmax: float | None = None,
    label: str = "error (mm)",
    signed: bool = False,
    cmap: str | None = None,
):
    """Mesh seen from the left camera (x right, y up on the page) coloured by per-vertex values.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        Where to draw.
    vertices : (V, 3) float, mm
        The mesh's vertices, left camera frame.
    faces : (F, 3) int or None
        Its triangles; None (or a large mesh) draws binned values instead.
    values : (V,) float
        One value per vertex (NaN: not drawn).
    vmax : float, optional
        Top of the colour scale (default the 99th percentile of the absolute values).
    label : str
        The colour bar's label.
    signed : bool
        A diverging scale centred on 0.
    cmap : str, optional
        A matplotlib colour map name (default ``RdBu_r`` signed, ``viridis`` otherwise).

    Returns
    -------
    matplotlib.cm.ScalarMappable
        The drawn artist (what the colour bar shows).
    """
    v = np.asarray(vertices, dtype=float)
    val = np.asarray(values, dtype=float)
    if v.ndim != 2 or v.shape[1] != 3 or val.shape != (len(v),):
        raise InputError(
            f"error map needs (V, 3) vertices and (V,) values, got {v.shape} and {val.shape}"
        )
    fin = val[np.isfinite(val)]
    if vmax is None:
        vmax = float(np.percentile(np.abs(fin), 99)) if len(fin) else 1.0
        vmax = max(vmax, 1e-3)
    vmin = -vmax if signed else 0.0
    cmap = cmap or ("RdBu_r" if signed else "viridis")
    x, y = v[:, 0], -v[:, 1]
    f = None if faces is None else np.asarray(faces)
    if f is not None and 0 < len(f) <= MAX_TRIPCOLOR_FACES:
        fv = np.nanmean(val[f], axis=1)
        art = ax.tripcolor(
            x,
            y,
            f,
            facecolors=fv,
            cmap=cmap,
            vmin=vmin,
            vmax=vmax,
            shading="flat",
            edgecolors="none",
            rasterized=True,
        )
    else:
        # large meshes: mean value per 1.5 mm bin in the image plane (fast, looks the same)
        span = max(np.ptp(x), np.ptp(y), 1e-6)
        nb = int(np.clip(span / 1.5, 50, 600))
        ok = np.isfinite(val)
        s, xe, ye = np.histogram2d(x[ok], y[ok], bins=nb, weights=val[ok])
        c, _, _ = np.histogram2d(x[ok], y[ok], bins=[xe, ye])
        with np.errstate(invalid="ignore", divide="ignore"):
            img = np.where(c > 0, s / c, np.nan)
        # vertices lie on stripe edges a few mm apart: fill the empty bins between them from
        # the nearest filled bin, but only up to the stripe spacing, so real holes stay white
        from scipy.ndimage import distance_transform_edt

        bin_mm = float(xe[1] - xe[0])
        dist, (ii, jj) = distance_transform_edt(np.isnan(img), return_indices=True)
        img = np.where(dist * bin_mm <= 3.0, img[ii, jj], np.nan)
        art = ax.imshow(
            img.T,
            origin="lower",
            extent=(xe[0], xe[-1], ye[0], ye[-1]),
            cmap=cmap,
            vmin=vmin,
            vmax=vmax,
            interpolation="nearest",
            aspect="equal",
        )
    ax.set_aspect("equal")
    ax.set_xlabel("x (mm, left camera)")
    ax.set_ylabel("height −y (mm, left camera)")
    cb = ax.figure.colorbar(art, ax=ax, shrink=0.85, extend="max" if not signed else "both")
    cb.set_label(label)
    return art


def plot_error_map(
    vertices,
    faces,
    values,
    path=None,
    *,
    vmax: float | None = None,
    title: str | None = None,
    label: str = "error (mm)",
    signed: bool = False,
) -> Figure:
    """The reconstructed mesh projected to x/y, coloured by error (or any per-vertex value).

    Parameters
    ----------
    vertices : (V, 3) float, mm
        The mesh's vertices, left camera frame.
    faces : (F, 3) int or None
        Its triangles.
    values : (V,) float
        One value per vertex, e.g. the error in mm.
    path : .png/.pdf/.svg, optional
        Also write the plot here.
    vmax : float, optional
        Top of the colour scale.
    title : str, optional
        The plot's title.
    label : str
        The colour bar's label.
    signed : bool
        A diverging map centred on 0 (e.g. visit-to-visit change).

    Returns
    -------
    Figure
        The plot.
    """
    v = np.asarray(vertices, dtype=float)
    aspect = float(np.ptp(v[:, 1]) / max(np.ptp(v[:, 0]), 1e-9)) if v.ndim == 2 and len(v) else 1.0
    fig = new_figure(7.0, float(np.clip(5.2 * aspect, 3.5, 9.0)))
    ax = fig.add_subplot()
    draw_error_map(ax, vertices, faces, values, vmax=vmax, label=label, signed=signed)
    ax.set_title(title or "Error on the reconstructed surface")
    return _finish(fig, path)
