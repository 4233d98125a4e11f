"""The validation plot set: contour error, error histogram, error map and the PDF page."""

from __future__ import annotations

from pathlib import Path

from bctscan.errors import InputError


def write_validation_plots(
    out: str | Path, accuracy, contours, vertices, faces, *, meta=None, targets=None
) -> list[Path]:
    """Write ``contour_error.png``, ``error_histogram.png``, ``error_map.png`` and ``report.pdf``.

    Parameters
    ----------
    out : path
        Folder, created if needed.
    accuracy : AccuracyReport
    contours : list of ContourError
        May be empty (no contour plot then).
    vertices : (V, 3) float64, mm
    faces : (F, 3) int or None
    meta : dict, optional
        Lines for the PDF's header (mesh, truth, scene, ...).
    targets : list of AccuracyTargets, optional
        Target sets to tick off in the PDF (default: both sets, light and hard).

    Returns
    -------
    list of Path
        The files written.
    """
    from bctscan.assess import HARD_SCENE_TARGETS, LIGHT_SKIN_TARGETS
    from bctscan.report._pdf import write_report_pdf
    from bctscan.report._plots import plot_contour_error, plot_error_histogram, plot_error_map

    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InputError(f"plot folder {out} is a file, not a folder")
    out.mkdir(parents=True, exist_ok=True)
    written = []
    if contours:
        plot_contour_error(contours, out / "contour_error.png")
        written.append(out / "contour_error.png")
    plot_error_histogram(accuracy, out / "error_histogram.png")
    written.append(out / "error_histogram.png")
    step = accuracy.subsample_step
    plot_error_map(
        vertices[::step], faces if step == 1 else None, accuracy.errors, out / "error_map.png"
    )
    written.append(out / "error_map.png")
    write_report_pdf(
        out / "report.pdf",
        accuracy=accuracy,
        contours=contours,
        vertices=vertices,
        faces=faces,
        meta=meta or {},
        targets=targets if targets is not None else [LIGHT_SKIN_TARGETS, HARD_SCENE_TARGETS],
    )
    written.append(out / "report.pdf")
    return written
