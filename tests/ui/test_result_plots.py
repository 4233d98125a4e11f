"""The result's plots tell the truth: the contour plot leaves out the rows the scan does not
cover (drawn by the same code as the PNG/PDF reports), change maps use a fixed, labelled
±5 mm scale with "within measurement error" neutral, and a real patient's scan opens on the
change since the last visit."""

from __future__ import annotations

import numpy as np
import pytest


def _contour(n=200):
    """A contour error whose first and last 30 rows are not covered by the scan (there the
    per-row distance is the open edge of the scan: large and meaningless)."""
    from bctscan.assess import ContourError

    rows = np.arange(n)
    h = np.linspace(-300, 300, n)
    e = 0.2 * np.sin(rows / 10.0)
    covered = np.ones(n, bool)
    covered[:30] = covered[-30:] = False
    e[~covered] = -35.0
    in_roi = (h > -100) & (h < 180)
    return ContourError(
        "reference mesh",
        rows,
        h,
        e,
        np.zeros(n),
        np.zeros(n),
        np.ones(n),
        in_roi,
        covered.copy(),
        (-100.0, 180.0),
        n,
        0,
        0.2,
        0.13,
        0.14,
        0.2,
        0.13,
        10.0,
        covered=covered,
        n_uncovered=60,
        n_uncovered_roi=0,
    )


def test_contour_summary_speaks_of_valid_heights_only():
    from bctscan_ui.processing import contour_from

    data = contour_from(_contour(), "Side-view contour error vs the true surface")
    assert data.error is not None
    assert np.isnan(data.error_mm[:30]).all() and np.isfinite(data.error_mm[30:-30]).all()
    words = data.summary.lower()
    assert "rms" not in words and "rows" not in words
    assert "70% of the torso height measured" in words and "0.2 mm" in words


def test_the_contour_plot_is_the_reports_plot_with_uncovered_rows_left_out(app, qtbot):
    from matplotlib.figure import Figure

    from bctscan.report import draw_contour_error
    from bctscan_ui.processing import contour_from
    from bctscan_ui.result import ContourPlot

    err = _contour()
    plot = ContourPlot()
    qtbot.addWidget(plot)
    plot.show_data(contour_from(err, "Side-view contour error vs the true surface"))
    ax = plot.canvas.figure.axes[0]
    ref = Figure().add_subplot()
    draw_contour_error(ref, err, ["vs the true surface"])
    assert ax.get_ylim() == ref.get_ylim()  # the report's scale, not stretched by the -35 mm
    assert ax.get_ylim()[0] > -5
    (line,) = [ln for ln in ax.get_lines() if ln.get_label().startswith("vs the true surface")]
    y = np.asarray(line.get_ydata(), float)
    assert np.isnan(y[:30]).all() and np.nanmin(y) > -1.0
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert any("not covered" in t for t in legend)


def _grid(n=30, bump=0.0):
    y, x = np.mgrid[0:n, 0:n].astype(float) * 8.0
    z = 1300.0 - bump * np.exp(-((x - 120) ** 2 + (y - 120) ** 2) / 2000.0)
    v = np.column_stack([x.ravel(), y.ravel(), z.ravel()])
    i = np.arange(n * n).reshape(n, n)
    a, b, c, d = i[:-1, :-1].ravel(), i[:-1, 1:].ravel(), i[1:, :-1].ravel(), i[1:, 1:].ravel()
    return v, np.vstack([np.column_stack([a, b, c]), np.column_stack([b, d, c])]).astype(np.int32)


def test_a_real_patients_result_opens_on_the_change_since_the_last_visit():
    from bctscan_ui.processing import compare

    cv, cf = _grid(bump=3.0)
    pv, pf = _grid()
    cmp = compare(cv, cf, previous=(pv, pf, "Pre-op 2026-11-01"))
    first = cmp.maps[0]
    assert first.name == "Change since Pre-op 2026-11-01"
    assert first.symmetric and first.vmax == 5.0 and first.neutral == 1.0
    assert not any("true surface" in m.name for m in cmp.maps)  # no truth for a patient


def test_change_maps_have_a_fixed_symmetric_scale_and_a_neutral_band(app):
    from bctscan_ui.model import ColourMap
    from bctscan_ui.result import colour_range, colour_table

    small = ColourMap(
        "Change since Pre-op",
        np.array([-0.3, 0.1, 0.4]),
        "change (mm)",
        "RdBu_r",
        symmetric=True,
        vmax=5.0,
        neutral=1.0,
    )
    big = ColourMap(
        "Change since Pre-op",
        np.array([-12.0, 9.0]),
        "change (mm)",
        "RdBu_r",
        symmetric=True,
        vmax=5.0,
        neutral=1.0,
    )
    assert colour_range(small) == colour_range(big) == (-5.0, 5.0)
    table = colour_table(small)
    grey = (0.85, 0.85, 0.85, 1.0)
    for mm in (-0.9, 0.0, 0.9):
        assert table((mm + 5.0) / 10.0) == pytest.approx(grey)
    for mm in (-3.0, 3.0):
        assert table((mm + 5.0) / 10.0) != pytest.approx(grey)


@pytest.mark.gui
def test_the_result_screen_labels_the_change_scale(app, qtbot):
    from bctscan_ui.model import ColourMap, ResultData
    from bctscan_ui.result import ResultView

    v, f = _grid()
    view = ResultView()
    qtbot.addWidget(view)
    view.show()
    change = ColourMap(
        "Change since Pre-op",
        np.zeros(len(v)),
        "change (mm)",
        "RdBu_r",
        symmetric=True,
        vmax=5.0,
        neutral=1.0,
    )
    view.set_result(ResultData(v, f, [change], None, "", ""), "Result")
    assert view.legend.isVisible()
    text = view.legend.text()
    assert "-5 to +5 mm" in text and "within measurement error" in text
    assert view.mesh_view.plotter.scalar_bar.GetTitle() == "change (mm)"
    view.clear()
