"""The robustness matrix: the reconstruction measured on every case of the virtual rig.

Every room, rig, slide, sensor and subject of :func:`bctscan.sim.matrix_cases`, measured
against the virtual rig's ground truth.

The calibration is the rig's true one (:func:`bctscan.sim.true_calibration`), so each row
measures the reconstruction alone. The rule for every case: no vertex more than
5 mm off the true surface, or a clear refusal.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from bctscan.errors import BctscanError


@dataclass(frozen=True)
class CaseResult:
    """One matrix case.

    Attributes
    ----------
    name : str
    refused : str or None
        The one-line message when the pipeline refused the pair.
    mean_mm, p95_mm, roi_mean_mm, roi_max_mm, max_mm : float
        Point-to-surface error of the vertices (NaN when refused).
    n_gross : int
        Vertices more than 5 mm off.
    coverage, coverage_roi : float
        Share of the visible, lit true surface (and of the breast region) within 3 mm of a vertex.
    verdict : str
        The reconstruction's own verdict (``good``/``check``), or ``refused``.
    seconds : float
        Reconstruction time.
    """

    name: str
    refused: str | None
    mean_mm: float = float("nan")
    p95_mm: float = float("nan")
    roi_mean_mm: float = float("nan")
    roi_max_mm: float = float("nan")
    max_mm: float = float("nan")
    n_gross: int = 0
    coverage: float = float("nan")
    coverage_roi: float = float("nan")
    verdict: str = "refused"
    seconds: float = float("nan")


def run_case(name: str, capture_dir: str | Path, params=None) -> CaseResult:
    """Reconstruct one virtual capture with its true calibration and measure it.

    The cameras' tone curve is taken from the scene (a linear camera, gamma 1, gets
    ``tone_curve="linear"``), as an engineer sets it for a real rig.

    Parameters
    ----------
    name : str
        The case's name (kept in the result).
    capture_dir : str or Path
        The case's virtual capture folder (:func:`bctscan.sim.simulate`).
    params : ReconstructionParams, optional
        Reconstruction parameters; the defaults (with the scene's tone curve) otherwise.

    Returns
    -------
    CaseResult
        The accuracy numbers, or the refusal's message when the pair was refused.
    """
    from bctscan.assess import surface_accuracy
    from bctscan.recon import ReconstructionParams, reconstruct_files
    from bctscan.rig._capture_folder import CaptureFolder
    from bctscan.sim import load_truth, true_calibration

    capture_dir = Path(capture_dir)
    scene = json.loads((capture_dir / "scene.json").read_text())
    p = params or ReconstructionParams()
    if (
        abs(float(scene.get("sensor", {}).get("gamma", 2.2)) - 1.0) < 1e-6
        and p.tone_curve != "linear"
    ):
        p = p.model_copy(update={"tone_curve": "linear"})
    cal = true_calibration(capture_dir)
    t0 = time.perf_counter()
    try:
        folder = CaptureFolder(capture_dir)
        rec = reconstruct_files(folder.left_path, folder.right_path, cal, params=p)
    except BctscanError as e:
        return CaseResult(name, refused=str(e))
    secs = time.perf_counter() - t0
    rep = surface_accuracy(rec.vertices, load_truth(capture_dir))
    return CaseResult(
        name,
        None,
        rep.mean,
        rep.p95,
        rep.mean_roi,
        rep.max_roi,
        rep.max,
        int(rep.n_gross),
        rep.coverage,
        rep.coverage_roi,
        rec.qa.get("verdict", "good"),
        secs,
    )


def format_table(rows: list[CaseResult]) -> str:
    """A plain-text table of the cases.

    Parameters
    ----------
    rows : list of CaseResult
        The cases, in the order to print.

    Returns
    -------
    str
        A header and one line per case.
    """
    head = (
        f"{'case':<16} {'mean':>6} {'p95':>6} {'ROI mean':>8} {'ROI max':>8} {'max':>7} "
        f"{'>5mm':>5} {'cover':>6} {'ROI cov':>7} {'s':>5}  verdict"
    )
    lines = [head, "-" * len(head)]
    for r in rows:
        if r.refused:
            lines.append(f"{r.name:<16} refused: {r.refused}")
            continue
        lines.append(
            f"{r.name:<16} {r.mean_mm:6.3f} {r.p95_mm:6.3f} {r.roi_mean_mm:8.3f} "
            f"{r.roi_max_mm:8.3f} {r.max_mm:7.2f} {r.n_gross:5d} {100 * r.coverage:5.1f}% "
            f"{100 * r.coverage_roi:6.1f}% {r.seconds:5.1f}  {r.verdict}"
        )
    return "\n".join(lines)


def as_dicts(rows: list[CaseResult]) -> list[dict[str, Any]]:
    """The cases as JSON-ready dicts.

    Parameters
    ----------
    rows : list of CaseResult
        The cases.

    Returns
    -------
    list of dict
        One dict per case, its fields by name.
    """
    return [asdict(r) for r in rows]
