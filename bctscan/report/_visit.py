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
from matplotlib.transforms import Bbox

from bctscan import __version__
from bctscan.errors import InputError
from bctscan.io import atomic_write_bytes
from bctscan.report._plots import GREY, figure_bytes, new_figure
from bctscan.report._surface_view import draw_surface_view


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
    # a distance ending on an unsure landmark (a fold hidden under the breast) is an estimate
    est = set(getattr(measures, "estimated_distances", []))
    for key, label in names:
        if key in d:
            cells = [
                f"≈{d[key][s]:.0f}*" if f"{key}.{s}" in est else f"{d[key][s]:.0f}"
                for s in ("right", "left")
            ]
            rows.append([label, *cells])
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
    from bctscan.assess import (
        DISTANCE_REPEATABILITY_MM,
        VOLUME_REPEATABILITY_PERCENT,
        not_seen_phrase,
    )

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
    # titles on the page, not the axes: an equal-aspect view narrows its axes, and a title
    # at the narrowed axes' left edge ran into the side view's
    fig.text(
        0.34,
        0.853,
        "Surface from the front, landmarks (● proposed"
        + (", ■ placed by hand)" if n_manual else ")"),
        fontsize=9,
        va="bottom",
    )
    ax = fig.add_axes((0.77, 0.56, 0.20, 0.29))
    draw_surface_view(ax, vertices, faces, lm, view="side")
    fig.text(0.80, 0.853, "Her left side", fontsize=9, va="bottom")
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
        bbox=Bbox.from_bounds(0.0, 0.0, 1.0, 1.0),
    )
    tab.auto_set_font_size(False)
    tab.set_fontsize(8.5)
    for (r, _c), cell in tab.get_celld().items():
        cell.set_edgecolor("#dddddd")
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
    if "pbra" in getattr(measures, "estimated_distances", []):  # from an unsure nipple or notch
        summary[-2:] = [(k, f"≈{val}*") for k, val in summary[-2:]]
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
    unsure = getattr(measures.landmarks, "unsure", {})
    if unsure:
        words = {
            "sternal_notch": "sternal notch",
            "nipple_left": "left nipple",
            "nipple_right": "right nipple",
            "imf_left": "left fold (IMF)",
            "imf_right": "right fold (IMF)",
        }
        note += f" *Estimated: {not_seen_phrase(unsure, words)}; place by hand to measure."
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


def _faces_of(followup, faces):
    cf = getattr(followup, "current_faces", None)
    return faces if cf is None else cf


def _pdf_bytes(fig, study_id: str) -> bytes:
    buf = io.BytesIO()
    metadata = {"Title": f"Visit report {study_id}", "Creator": f"bctscan {__version__}"}
    with PdfPages(buf, metadata=metadata) as pdf:
        pdf.savefig(fig)
    return buf.getvalue()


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
    return _pdf_bytes(visit_report_figure(**kw), kw.get("study_id", ""))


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
    atomic_write_bytes(path, _pdf_bytes(fig, kw.get("study_id", "")))
    if png is not None:
        atomic_write_bytes(Path(png), figure_bytes(fig, "png"))
    return path
