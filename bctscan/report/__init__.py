"""Plots, PDF reports and mesh exports (matplotlib Agg canvases only: no pyplot, no Qt).

Every writer is atomic (:func:`bctscan.io.atomic_write_bytes`): a failed write leaves no
half file.
"""

from bctscan.report._export import (
    ENCAPSULATED_STL_SOP_CLASS,
    MESH_FORMATS,
    dicom_stl_bytes,
    export_mesh,
    mesh_bytes,
    to_y_up,
)
from bctscan.report._pdf import report_figure, report_pdf_bytes, write_report_pdf
from bctscan.report._plots import (
    draw_contour_error,
    draw_error_histogram,
    draw_error_map,
    figure_bytes,
    new_figure,
    plot_contour_error,
    plot_error_histogram,
    plot_error_map,
    save_figure,
)
from bctscan.report._surface_view import draw_surface_view, plot_change_map
from bctscan.report._validation import write_validation_plots
from bctscan.report._visit import visit_report_figure, visit_report_pdf_bytes, write_visit_report

__all__ = [
    "ENCAPSULATED_STL_SOP_CLASS",
    "MESH_FORMATS",
    "dicom_stl_bytes",
    "to_y_up",
    "draw_contour_error",
    "draw_error_histogram",
    "draw_error_map",
    "export_mesh",
    "figure_bytes",
    "mesh_bytes",
    "new_figure",
    "plot_contour_error",
    "plot_error_histogram",
    "plot_error_map",
    "report_figure",
    "report_pdf_bytes",
    "save_figure",
    "write_report_pdf",
    "write_validation_plots",
    "draw_surface_view",
    "plot_change_map",
    "visit_report_figure",
    "visit_report_pdf_bytes",
    "write_visit_report",
]
