"""The surface drawn as the clinic sees it: shaded, from the front or the side, with landmarks.

The visit report's two views and its change map, and :func:`plot_change_map` (the same
drawing on its own). Matplotlib's Agg canvases only (no pyplot, no Qt).
"""

from __future__ import annotations

import numpy as np

from bctscan.errors import InputError
from bctscan.report._plots import BLUE, GREY, ORANGE, RED, new_figure

#: Landmark marker colours and short labels on the page.
_LM_STYLE = {
    "sternal_notch": ("SN", RED),
    "nipple_left": ("N·L", BLUE),
    "nipple_right": ("N·R", ORANGE),
    "imf_left": ("F·L", BLUE),
    "imf_right": ("F·R", ORANGE),
}
_MAX_FACES = 120_000


def _shade(vertices, faces, light) -> np.ndarray:
    """(F,) Lambert shading 0.25..1 of each face for a unit light direction."""
    tri = vertices[faces]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    return 0.2 + 0.8 * np.clip(np.abs(n @ light), 0.0, 1.0) ** 1.5


def _thin(faces: np.ndarray) -> np.ndarray:
    if len(faces) <= _MAX_FACES:
        return faces
    step = int(np.ceil(len(faces) / _MAX_FACES))
    return faces[::step]


def draw_surface_view(
    ax,
    vertices,
    faces,
    lm,
    *,
    view: str = "front",
    values=None,
    vmax: float = 5.0,
    hide_below: float | None = None,
):
    """The surface seen from the front or from the patient's left side, shaded grey.

    From the front, the patient's right is on the page's left, as a surgeon facing her sees
    it. Optional per-vertex values are drawn on top.

    Parameters
    ----------
    ax : matplotlib Axes
    vertices : (V, 3) float, mm (any frame; ``lm`` gives the body axes)
    faces : (F, 3) int
    lm : Landmarks
        Drawn as labelled markers; also gives the body frame.
    view : {"front", "side"}
    values : (V,) float, optional
        Signed values (mm) drawn in a diverging map from ``-vmax`` to ``vmax``; NaN (and, with
        ``hide_below``, ``|value| < hide_below``) stay grey.
    vmax : float
        The colour scale's limit, mm.
    hide_below : float, optional
        Values smaller than this in absolute value stay grey, mm.

    Returns
    -------
    The values' artist (for a colour bar), or None.
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = _thin(np.asarray(faces))
    b = lm.body(v)
    if view == "front":
        x, y, light = b[:, 0], b[:, 1], lm.anterior_axis
    elif view == "side":
        x, y, light = b[:, 2], b[:, 1], lm.left_axis
    else:
        raise InputError(f"view must be 'front' or 'side', got {view!r}")
    # front view: the page's left is the patient's right (x to her left is to the page's right)
    key = (
        light
        + 0.5 * lm.up_axis
        + (0.4 * lm.left_axis if view == "front" else 0.4 * lm.anterior_axis)
    )
    shade = _shade(v, f, key / np.linalg.norm(key))
    ax.tripcolor(
        x,
        y,
        f,
        facecolors=shade,
        cmap="Greys_r",
        vmin=-0.15,
        vmax=1.1,
        shading="flat",
        edgecolors="none",
        rasterized=True,
    )
    art = None
    if values is not None:
        val = np.asarray(values, dtype=np.float64)
        if val.shape != (len(v),):
            raise InputError(f"values must be (V,) = ({len(v)},), got {val.shape}")
        fv = val[f].mean(axis=1)
        keep = np.isfinite(fv)
        if hide_below is not None:
            keep &= np.abs(fv) >= hide_below
        if keep.any():
            art = ax.tripcolor(
                x,
                y,
                f[keep],
                facecolors=fv[keep],
                cmap="RdBu_r",
                vmin=-vmax,
                vmax=vmax,
                shading="flat",
                edgecolors="none",
                rasterized=True,
                alpha=0.9,
            )
    for k, p in lm.points.items():
        if k not in _LM_STYLE:
            continue
        pb = lm.body(np.asarray(p)[None])[0]
        px, py = (pb[0], pb[1]) if view == "front" else (pb[2], pb[1])
        label, colour = _LM_STYLE[k]
        manual = lm.source.get(k) == "manual"
        ax.plot(
            px, py, marker="s" if manual else "o", ms=6, mfc=colour, mec="white", mew=1.2, zorder=5
        )
        if view == "front":
            ax.annotate(
                label,
                (px, py),
                xytext=(5, 4),
                textcoords="offset points",
                fontsize=7,
                color=colour,
                fontweight="bold",
                zorder=6,
            )
    if view == "front":
        ax.axvline(0.0, color=GREY, lw=0.6, ls="--")
        ax.text(
            0.02, 0.02, "R", transform=ax.transAxes, fontsize=9, fontweight="bold", color="#444444"
        )
        ax.text(
            0.98,
            0.02,
            "L",
            transform=ax.transAxes,
            fontsize=9,
            fontweight="bold",
            color="#444444",
            ha="right",
        )
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    for s in ax.spines.values():
        s.set_visible(False)
    return art


def plot_change_map(
    followup, path=None, *, vmax: float = 5.0, title: str = "Change since the previous visit"
):
    """The follow-up's signed distance map on the current surface seen from the front.

    Grey where the change is within measurement error (``DISTANCE_REPEATABILITY_MM``) or not
    measured; the same drawing as the visit report's. Written atomically to ``path`` (.png,
    .pdf or .svg) when given.

    Parameters
    ----------
    followup : FollowupResult
        The change (with its current faces).
    path : str or Path, optional
        Also write the plot here.
    vmax : float
        The colour scale's limit, mm.
    title : str
        The plot's title.

    Returns
    -------
    matplotlib Figure
        The plot.
    """
    from bctscan.assess import DISTANCE_REPEATABILITY_MM
    from bctscan.report._plots import save_figure

    if followup.current_faces is None:
        raise InputError("the follow-up result has no current faces to draw")
    fig = new_figure(6.5, 7.5)
    ax = fig.add_subplot()
    art = draw_surface_view(
        ax,
        followup.current_vertices,
        followup.current_faces,
        followup.landmarks_previous,
        values=followup.signed,
        vmax=vmax,
        hide_below=DISTANCE_REPEATABILITY_MM,
    )
    ax.set_title(
        f"{title}\nred outwards, blue inwards; grey within ±{DISTANCE_REPEATABILITY_MM:g} mm "
        "(measurement error)",
        fontsize=10,
    )
    if art is None:
        from matplotlib.cm import ScalarMappable
        from matplotlib.colors import Normalize

        art = ScalarMappable(Normalize(-vmax, vmax), "RdBu_r")
    cb = fig.colorbar(art, ax=ax, shrink=0.7, extend="both")
    cb.set_label("change (mm, > 0 outwards)")
    if path is not None:
        save_figure(fig, path)
    return fig
