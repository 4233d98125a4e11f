"""The verdict the nurse sees after processing, from the reconstruction's own consistency.

Qt-free. The quick picture checks (:mod:`ui.qa`) only look at the photographs; whether the
surface itself can be trusted is the pipeline's judgement: ``Reconstruction.report.verdict``
with its plain-language ``verdict_reasons``, plus how much of the breast region the surface
covers (the contour error's ``valid`` rows inside the region, when a side view or reference
exists) and the share of matched stripe points the light-plane check dropped.
"""

from __future__ import annotations

from dataclasses import dataclass, field

#: Below this share of the breast region covered by valid surface the verdict is "check".
MIN_BREAST_COVERAGE = 0.6


@dataclass(frozen=True)
class Verdict:
    """What the result screen says about the surface.

    Attributes
    ----------
    good : bool
        True only when the pipeline's own verdict is "good" and the breast region is covered.
    headline : str
        One sentence for the top of the result screen.
    reasons : list of str
        Why it is not good (plain words; empty when good).
    figures : list of str
        The numbers behind it, in words (coverage, dropped points).
    coverage : float or None
        Share of the breast region with valid surface (None: not measured).
    dropped : float or None
        Share of the matched stripe points dropped as inconsistent.
    """

    good: bool
    headline: str
    reasons: list[str] = field(default_factory=list)
    figures: list[str] = field(default_factory=list)
    coverage: float | None = None
    dropped: float | None = None

    def as_dict(self) -> dict:
        """JSON-ready: what the result screen said (saved with the result)."""
        return {
            "good": self.good,
            "reasons": list(self.reasons),
            "coverage": self.coverage,
            "dropped": self.dropped,
        }

    def text(self) -> str:
        """Headline, reasons and figures as one paragraph."""
        parts = [self.headline]
        if self.reasons:
            parts.append("Why: " + "; ".join(self.reasons) + ".")
        if self.figures:
            parts.append(" · ".join(self.figures) + ".")
        return " ".join(parts)


def _report(recon):
    rep = getattr(recon, "report", None)
    if rep is not None:
        return {
            "verdict": rep.verdict,
            "verdict_reasons": list(rep.verdict_reasons),
            "off_plane_fraction": rep.off_plane_fraction,
            "rows_matched_fraction": rep.rows_matched_fraction,
        }
    return dict(getattr(recon, "qa", {}) or {})


def judge(recon, contour=None, picture_problems=()) -> Verdict:
    """The verdict for ``recon`` (a :class:`bctscan.recon.Reconstruction`) and, when known,
    its contour error against the side view / reference / true surface.

    ``picture_problems``: the quick picture checks that failed (:class:`bctscan.recon.Check`, when
    the nurse processed anyway); each one is a reason too."""
    rep = _report(recon)
    reasons = [str(r) for r in rep.get("verdict_reasons", []) or []]
    for c in picture_problems:
        text = str(getattr(c, "text", c)).rstrip(".")
        reasons.append(f"the picture check found: {text[:1].lower() + text[1:]}")
    own = rep.get("verdict")
    if own is None:
        reasons.append("the surface carries no quality verdict")
    elif own != "good" and not reasons:
        reasons.append("the surface did not pass its own consistency check")
    from bctscan.assess import breast_coverage

    figures = []
    cov = breast_coverage(contour)
    if cov is not None:
        figures.append(f"Breast region covered: {cov:.0%}")
        if cov < MIN_BREAST_COVERAGE:
            reasons.append(f"only {cov:.0%} of the breast region is covered by the surface")
    else:
        rows = rep.get("rows_matched_fraction")
        if rows is not None:
            figures.append(f"Striped area matched: {float(rows):.0%}")
    dropped = rep.get("off_plane_fraction")
    if dropped is not None:
        figures.append(f"Stripe points dropped as inconsistent: {float(dropped):.0%}")
    good = own == "good" and not reasons

    headline = (
        "The surface is consistent. Look at it in the 3D view, then Accept and save."
        if good
        else "Please retake: this surface is not reliable."
    )
    return Verdict(
        good, headline, reasons, figures, cov, None if dropped is None else float(dropped)
    )
