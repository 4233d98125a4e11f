"""A one-page PDF validation report (matplotlib's PDF backend, no pyplot, no Qt)."""

from __future__ import annotations

import datetime as _dt
import io
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_pdf import PdfPages
from matplotlib.transforms import Bbox

from bctscan import __version__
from bctscan.io import atomic_write_bytes
from bctscan.report._plots import (
    draw_contour_error,
    draw_error_histogram,
    draw_error_map,
    new_figure,
)


def _numbers(accuracy, contours, targets) -> list[tuple[str, str]]:
    rows: list[tuple[str, str]] = []
    if accuracy is not None:

        def mm(x):
            return "n/a" if x is None or not np.isfinite(x) else f"{x:.3f} mm"

        def pct(x):
            return "n/a" if x is None or not np.isfinite(x) else f"{100 * x:.1f} %"

        rows += [
            (
                "vertices",
                f"{accuracy.n_vertices:,}"
                + (
                    ""
                    if accuracy.subsample_step == 1
                    else f" (every {accuracy.subsample_step}th measured)"
                ),
            ),
            ("mean / median error", f"{mm(accuracy.mean)} / {mm(accuracy.median)}"),
            ("rms / 95th percentile", f"{mm(accuracy.rms)} / {mm(accuracy.p95)}"),
            ("max error", mm(accuracy.max)),
            ("breast ROI: mean / max", f"{mm(accuracy.mean_roi)} / {mm(accuracy.max_roi)}"),
            (f"vertices off > {accuracy.gross_threshold_mm:g} mm", f"{accuracy.n_gross:,}"),
            ("coverage / ROI coverage", f"{pct(accuracy.coverage)} / {pct(accuracy.coverage_roi)}"),
        ]
        for t in targets or []:
            fails = accuracy.failures(t)
            rows.append(
                (f"targets '{t.name}'", "met" if not fails else "NOT met: " + "; ".join(fails))
            )
    for c in contours or []:
        rows.append(
            (
                f"contour vs {c.source}",
                f"ROI max {c.max_roi:.2f} mm, mean {c.mean_roi:.2f} mm ({c.n_rows} rows)",
            )
        )
    return rows


def report_figure(
    *,
    title: str = "bctscan validation report",
    accuracy=None,
    contours=None,
    vertices=None,
    faces=None,
    meta: dict | None = None,
    targets=None,
):
    """The one-page report as a matplotlib Figure (A4 portrait); see :func:`write_report_pdf`.

    Parameters
    ----------
    title : str
        The page's heading.
    accuracy : AccuracyReport, optional
        The accuracy numbers (and per-vertex errors for the histogram and the map).
    contours : ContourError or list of ContourError, optional
        Side-view contour errors.
    vertices : (V, 3) float, mm, optional
        The reconstruction, for the error map.
    faces : (F, 3) int, optional
        Its triangles.
    meta : dict, optional
        Lines for the heading, e.g. capture, calibration, params.
    targets : list of AccuracyTargets, optional
        Target sets to check the accuracy against.

    Returns
    -------
    matplotlib.figure.Figure
        The page.
    """
    contours = (
        [] if contours is None else (contours if isinstance(contours, list | tuple) else [contours])
    )
    fig = new_figure(8.27, 11.69, dpi=100)  # A4 portrait
    gs = fig.add_gridspec(3, 2, height_ratios=[1.05, 1.0, 1.25])
    head = fig.add_subplot(gs[0, :])
    head.axis("off")
    head.set_title(title, fontsize=15, loc="left", fontweight="bold")
    stamp = _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
    info = [f"bctscan {__version__} · {stamp}"] + [f"{k}: {v}" for k, v in (meta or {}).items()]
    head.text(
        0.0,
        1.0,
        "\n".join(info),
        va="top",
        fontsize=8.5,
        family="monospace",
        transform=head.transAxes,
    )
    rows = _numbers(accuracy, contours, targets)
    if rows:
        tab = head.table(
            cellText=[[a, b] for a, b in rows],
            colWidths=[0.33, 0.67],
            loc="lower left",
            cellLoc="left",
            bbox=Bbox.from_bounds(0.0, 0.0, 1.0, max(0.3, 0.97 - 0.085 * len(info))),
        )
        tab.auto_set_font_size(False)
        tab.set_fontsize(8.5)
        for (_r, c), cell in tab.get_celld().items():
            cell.set_edgecolor("#cccccc")
            if c == 0:
                cell.set_text_props(fontweight="bold")
    if contours:
        ax = fig.add_subplot(gs[1, :])
        draw_contour_error(ax, contours)
        ax.set_title("Side-view contour error", fontsize=10)
    if accuracy is not None and accuracy.errors is not None:
        ax = fig.add_subplot(gs[2, 0])
        draw_error_histogram(ax, accuracy.errors, accuracy.in_roi)
        ax.set_title("Error distribution", fontsize=10)
        if vertices is not None:
            ax = fig.add_subplot(gs[2, 1])
            step = accuracy.subsample_step
            v = np.asarray(vertices)[::step]
            draw_error_map(ax, v, faces if step == 1 else None, accuracy.errors)
            ax.set_title("Error on the surface", fontsize=10)
    return fig


def report_pdf_bytes(*, title: str = "bctscan validation report", **kw) -> bytes:
    """The report as PDF bytes; see :func:`write_report_pdf`.

    Parameters
    ----------
    title : str
        The page's heading (also the PDF's title).
    **kw
        The other arguments of :func:`report_figure`.

    Returns
    -------
    bytes
        The one-page PDF.
    """
    fig = report_figure(title=title, **kw)
    buf = io.BytesIO()
    with PdfPages(buf, metadata={"Title": title, "Creator": f"bctscan {__version__}"}) as pdf:
        pdf.savefig(fig)
    return buf.getvalue()


def write_report_pdf(path: str | Path, **kw) -> Path:
    """Write a one-page PDF report atomically.

    Parameters
    ----------
    path : str or Path
        The PDF file.
    **kw
        Keyword arguments: ``title``, ``accuracy`` (AccuracyReport), ``contours``
        (ContourError or list), ``vertices``/``faces`` (the reconstruction, for the error
        map), ``meta`` (dict of lines, e.g. capture, calibration, params), ``targets`` (list
        of AccuracyTargets); see :func:`report_figure`.

    Returns
    -------
    Path
        The file written.
    """
    path = Path(path)
    atomic_write_bytes(path, report_pdf_bytes(**kw))
    return path
