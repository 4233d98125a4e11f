"""The one-page visit report for the clinic (A4 PDF; matplotlib's Agg and PDF backends, no Qt).

What a surgeon files: the study ID (never a name), the visit's date and kind, who scanned, the
front photograph, the surface from the front and the side with its landmarks, the measures
with their repeatability, and -- when an earlier visit has a surface -- the change since then
as a map in which changes smaller than the method's repeatability are left grey.
"""

from __future__ import annotations

import datetime as _dt
import io
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_pdf import PdfPages

from bctscan import __version__
from bctscan.errors import InputError
from bctscan.io import atomic_write_bytes
from bctscan.report._plots import BLUE, GREY, ORANGE, RED, figure_bytes, new_figure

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


def _measure_rows(measures, repeat_percent: float) -> list[list[str]]:
    d = measures.distances_mm
    vol = measures.volume_ml
    rows = [
        [
            "breast volume (ml)",
            f"{vol['right']:.0f} ± {repeat_percent * vol['right'] / 100:.0f}",
            f"{vol['left']:.0f} ± {repeat_percent * vol['left'] / 100:.0f}",
        ]
    ]
    names = [
        ("sternal_notch_to_nipple", "notch – nipple (mm)"),
        ("sternal_notch_to_nipple_surface", "notch – nipple, on skin (mm)"),
        ("nipple_to_midline", "nipple – midline (mm)"),
        ("nipple_to_fold", "nipple – fold (mm)"),
        ("nipple_to_fold_surface", "nipple – fold, on skin (mm)"),
    ]
    for key, label in names:
        if key in d:
            rows.append([label, f"{d[key]['right']:.0f}", f"{d[key]['left']:.0f}"])
    return rows


def visit_report_figure(
    *,
    study_id: str,
    visit_date,
    visit_kind: str | None = None,
    operator: str | None = None,
    vertices,
    faces,
    measures,
    front_image=None,
    followup=None,
    previous_date=None,
    meta: dict | None = None,
):
    """The one-page visit report as a matplotlib Figure (A4 portrait).

    Parameters
    ----------
    study_id : str
        The patient's pseudonymous study ID (the only identity on the page).
    visit_date : date or str
    visit_kind : str, optional (e.g. "follow-up")
    operator : str, optional
        Who scanned.
    vertices : (V, 3) float, mm
        The visit's surface.
    faces : (F, 3) int
        Its triangles.
    measures : Measures
        From :func:`bctscan.assess.measure_torso` (its landmarks are drawn).
    front_image : (H, W) or (H, W, 3) array, optional
        The front photograph (the left camera's image).
    followup : FollowupResult, optional
        The change since an earlier visit (``previous_date`` its date).
    previous_date : date or str, optional
        The earlier visit's date.
    meta : dict, optional
        Extra footer lines (capture, calibration, reconstruction IDs).

    Returns
    -------
    matplotlib.figure.Figure
        The page.
    """
    from bctscan.assess import DISTANCE_REPEATABILITY_MM, VOLUME_REPEATABILITY_PERCENT

    if not study_id:
        raise InputError("the visit report needs the patient's study ID")
    fig = new_figure(8.27, 11.69, dpi=100)
    fig.set_layout_engine("none")
    lm = measures.landmarks

    # header
    fig.text(0.04, 0.965, "Surface scan — visit report", fontsize=16, fontweight="bold", va="top")
    fig.text(0.04, 0.925, f"Study ID  {study_id}", fontsize=12.5, va="top", family="monospace")
    facts = [
        f"visit {visit_date}" + (f" ({visit_kind})" if visit_kind else ""),
        f"scanned by {operator}" if operator else "operator not recorded",
    ]
    fig.text(0.04, 0.897, "   ·   ".join(facts), fontsize=9.5, va="top")
    fig.text(
        0.96,
        0.965,
        f"bctscan {__version__}\nprinted {_dt.date.today().isoformat()}",
        fontsize=7.5,
        ha="right",
        va="top",
        color="#555555",
    )
    fig.add_artist(_hline(fig, 0.875))

    # row 1: photograph, front view with landmarks, side view
    ax = fig.add_axes((0.03, 0.56, 0.29, 0.29))
    if front_image is not None:
        img = _crop_subject(np.asarray(front_image))
        ax.imshow(img, cmap="gray" if img.ndim == 2 else None, interpolation="antialiased")
    else:
        ax.text(
            0.5, 0.5, "no photograph", ha="center", va="center", color=GREY, transform=ax.transAxes
        )
    ax.set_title("Front photograph (left camera)", fontsize=9, loc="left")
    ax.axis("off")
    ax = fig.add_axes((0.34, 0.56, 0.40, 0.29))
    draw_surface_view(ax, vertices, faces, lm, view="front")
    n_manual = sum(1 for k in lm.points if lm.source.get(k) == "manual")
    ax.set_title(
        "Surface from the front, landmarks (● proposed"
        + (", ■ placed by hand)" if n_manual else ")"),
        fontsize=9,
        loc="left",
    )
    ax = fig.add_axes((0.77, 0.56, 0.20, 0.29))
    draw_surface_view(ax, vertices, faces, lm, view="side")
    ax.set_title("Her left side", fontsize=9, loc="left")
    fig.text(
        0.34,
        0.548,
        "SN sternal notch · N nipple · F inframammary fold (lowest point) · R/L her right/left",
        fontsize=6.5,
        color="#555555",
    )

    # row 2: the measures
    fig.text(0.04, 0.52, "Measurements", fontsize=11, fontweight="bold")
    ax = fig.add_axes((0.04, 0.355, 0.54, 0.155))
    ax.axis("off")
    rows = _measure_rows(measures, VOLUME_REPEATABILITY_PERCENT)
    tab = ax.table(
        cellText=rows,
        colLabels=["", "right", "left"],
        colWidths=[0.56, 0.22, 0.22],
        cellLoc="right",
        bbox=[0.0, 0.0, 1.0, 1.0],
    )
    tab.auto_set_font_size(False)
    tab.set_fontsize(8.5)
    for (r, c), cell in tab.get_celld().items():
        cell.set_edgecolor("#dddddd")
        if c == 0:
            cell._loc = "left"
        if r == 0:
            cell.set_text_props(fontweight="bold")
            cell.set_facecolor("#f2f2f2")
    summary = [
        ("volume ratio left / right", f"{measures.volume_ratio:.2f}"),
        ("asymmetry, mean", f"{measures.asymmetry_mean_mm:.1f} mm"),
        ("asymmetry, 95th percentile", f"{measures.asymmetry_p95_mm:.1f} mm"),
        ("BRA", f"{measures.bra_mm:.1f} mm"),
        ("pBRA", f"{measures.pbra:.1f} %"),
    ]
    for i, (k, val) in enumerate(summary):
        y = 0.495 - 0.026 * i
        fig.text(0.63, y, k, fontsize=8.5, va="top")
        fig.text(0.96, y, val, fontsize=8.5, ha="right", va="top", fontweight="bold")
    fig.text(
        0.63,
        0.495 - 0.026 * len(summary),
        f"pBRA relative to the {measures.pbra_reference}",
        fontsize=6.5,
        color="#555555",
        va="top",
    )
    cov = getattr(measures, "coverage", None) or {}
    note = (
        "Volume: the breast's front surface closed by its chest-wall plane; ± is the method's"
        f" repeatability ({VOLUME_REPEATABILITY_PERCENT:g} %)."
    )
    if cov:
        note += (
            f" Skin measured: right {100 * cov['right']:.0f} %,"
            f" left {100 * cov['left']:.0f} % of each outline."
        )
    fig.text(0.04, 0.34, note, fontsize=6.5, color="#555555", va="top", wrap=True)
    fig.add_artist(_hline(fig, 0.318))

    # row 3: follow-up
    since = f" since {previous_date}" if previous_date else " since the last visit"
    fig.text(0.04, 0.30, f"Change{since}", fontsize=11, fontweight="bold", va="top")
    if followup is not None:
        ax = fig.add_axes((0.03, 0.03, 0.52, 0.245))
        vals = followup.signed
        art = draw_surface_view(
            ax,
            followup.current_vertices,
            _faces_of(followup, faces),
            followup.landmarks_previous,
            values=vals,
            vmax=5.0,
            hide_below=DISTANCE_REPEATABILITY_MM,
        )
        fig.text(
            0.04,
            0.278,
            f"red outwards, blue inwards; grey: within ±{DISTANCE_REPEATABILITY_MM:g} mm "
            "(measurement error)",
            fontsize=7,
            color="#333333",
            va="top",
        )
        cax = fig.add_axes((0.565, 0.06, 0.012, 0.18))
        if art is not None:
            cb = fig.colorbar(art, cax=cax, extend="both")
        else:
            from matplotlib.cm import ScalarMappable
            from matplotlib.colors import Normalize

            cb = fig.colorbar(
                ScalarMappable(Normalize(-5.0, 5.0), "RdBu_r"), cax=cax, extend="both"
            )
        cb.set_label("mm", fontsize=8)
        cb.ax.tick_params(labelsize=7)
        y = 0.265
        for s in ("right", "left"):
            c = followup.sides[s]
            tag = " (treated)" if followup.treated == s else ""
            fig.text(0.63, y, f"{s} breast{tag}", fontsize=9, fontweight="bold", va="top")
            vol = (
                "within measurement error"
                if c.volume_within_error
                else f"{c.volume_change_ml:+.0f} ml ({c.volume_change_percent:+.1f} %)"
            )
            if c.surface_within_error:
                surf = "within measurement error"
            elif c.p95_abs_mm < DISTANCE_REPEATABILITY_MM:  # a local change only
                surf = f"local change, {c.largest_patch_cm2:.1f} cm² (p1 {c.p1_mm:+.1f} mm)"
            else:
                surf = f"{c.p1_mm:+.1f} to {c.p99_mm:+.1f} mm (1st–99th pct.)"
            fig.text(0.645, y - 0.022, f"volume: {vol}", fontsize=8, va="top")
            fig.text(0.645, y - 0.042, f"surface: {surf}", fontsize=8, va="top")
            fig.text(
                0.645,
                y - 0.062,
                f"mean change {round(c.mean_signed_mm, 1) + 0.0:+.1f} mm",
                fontsize=8,
                va="top",
            )
            y -= 0.095
        fig.text(
            0.63,
            y,
            f"Registered on the upper chest and sternum\n"
            f"(rms {followup.stable_rms_mm:.2f} mm). Within measurement error:\n"
            f"volume < {VOLUME_REPEATABILITY_PERCENT:g} %,"
            f" surface < {DISTANCE_REPEATABILITY_MM:g} mm.",
            fontsize=6.5,
            color="#555555",
            va="top",
        )
    else:
        fig.text(
            0.04,
            0.265,
            "No earlier scan of this patient to compare with.",
            fontsize=9,
            color="#555555",
            va="top",
        )
    foot = "   ·   ".join(f"{k} {v}" for k, v in (meta or {}).items())
    fig.text(
        0.04,
        0.008,
        (foot + "   ·   " if foot else "") + "sides are the patient's",
        fontsize=6,
        color="#777777",
    )
    return fig


def _hline(fig, y: float):
    from matplotlib.lines import Line2D

    return Line2D([0.04, 0.96], [y, y], transform=fig.transFigure, color="#444444", lw=0.8)


def _crop_subject(img: np.ndarray) -> np.ndarray:
    """The photograph cropped to its lit subject (rows/columns brighter than the background)."""
    g = img if img.ndim == 2 else img[..., :3].mean(axis=2)
    g = g.astype(np.float64)
    thr = np.percentile(g, 5) + 0.25 * (np.percentile(g, 99) - np.percentile(g, 5))
    rows = np.flatnonzero((g > thr).mean(axis=1) > 0.02)
    cols = np.flatnonzero((g > thr).mean(axis=0) > 0.02)
    if len(rows) < 10 or len(cols) < 10:
        return img
    pad_r, pad_c = int(0.03 * g.shape[0]), int(0.03 * g.shape[1])
    return img[
        max(rows[0] - pad_r, 0) : rows[-1] + pad_r, max(cols[0] - pad_c, 0) : cols[-1] + pad_c
    ]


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


def _faces_of(followup, faces):
    cf = getattr(followup, "current_faces", None)
    return faces if cf is None else cf


def visit_report_pdf_bytes(**kw) -> bytes:
    """The visit report as PDF bytes; see :func:`visit_report_figure`.

    Parameters
    ----------
    **kw
        The arguments of :func:`visit_report_figure`.

    Returns
    -------
    bytes
        The one-page PDF.
    """
    fig = visit_report_figure(**kw)
    buf = io.BytesIO()
    with PdfPages(
        buf,
        metadata={
            "Title": f"Visit report {kw.get('study_id', '')}",
            "Creator": f"bctscan {__version__}",
        },
    ) as pdf:
        pdf.savefig(fig)
    return buf.getvalue()


def write_visit_report(path: str | Path, *, png: str | Path | None = None, **kw) -> Path:
    """Write the one-page visit report PDF atomically (and, with ``png``, the same page as PNG).

    Parameters
    ----------
    path : str or Path
        The PDF file (.pdf).
    png : str or Path, optional
        Also write the page as PNG here.
    **kw
        The arguments of :func:`visit_report_figure`.

    Returns
    -------
    Path
        The PDF written.
    """
    path = Path(path)
    if path.suffix.lower() != ".pdf":
        raise InputError(f"report {path} must end in .pdf")
    fig = visit_report_figure(**kw)
    buf = io.BytesIO()
    with PdfPages(
        buf,
        metadata={
            "Title": f"Visit report {kw.get('study_id', '')}",
            "Creator": f"bctscan {__version__}",
        },
    ) as pdf:
        pdf.savefig(fig)
    atomic_write_bytes(path, buf.getvalue())
    if png is not None:
        atomic_write_bytes(Path(png), figure_bytes(fig, "png"))
    return path
