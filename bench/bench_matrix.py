"""The robustness matrix as a table: every case of ``bctscan.sim.matrix_cases()`` rendered,
reconstructed with the rig's true calibration, and measured against the ground truth.

    .venv/bin/python bench/bench_matrix.py                 # full size, 3008x2000 (long)
    .venv/bin/python bench/bench_matrix.py --scale 0.5     # half size, 1504x1000 (as the tests)
    .venv/bin/python bench/bench_matrix.py --cases wall-600 arms --json out.json

Renders are cached under ``bench/out/matrix/`` (keyed by case, scale and seed). The rule
for every case: no vertex more than 5 mm off, or a clear refusal; the exit code is 1 when
a case breaks it.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def render(name, cfg, scale: float, seed: int, root: Path) -> Path:
    from bctscan.sim import simulate

    out = root / f"{name}-x{scale:g}-s{seed}"
    if not (out / "scene.json").exists():
        simulate(cfg, out, seed=seed, scale=scale, calibration=False)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scale", type=float, default=1.0, help="image scale (1 = 3008x2000)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--cases", nargs="*", help="case names (default: all)")
    ap.add_argument("--json", type=Path, help="also write the rows as JSON")
    ap.add_argument("--out", type=Path, default=HERE / "out" / "matrix", help="render cache folder")
    a = ap.parse_args(argv)

    from bctscan.matrix import as_dicts, format_table, run_case
    from bctscan.sim import MATRIX_NOTES, matrix_cases

    cases = matrix_cases()
    names = a.cases or list(cases)
    unknown = [n for n in names if n not in cases]
    if unknown:
        print(
            f"bench_matrix: unknown case(s) {', '.join(unknown)}; choose from {', '.join(cases)}",
            file=sys.stderr,
        )
        return 2
    rows = []
    t0 = time.perf_counter()
    for n in names:
        cap = render(n, cases[n], a.scale, a.seed, a.out)
        rows.append(run_case(n, cap))
        print(format_table(rows[-1:]).splitlines()[-1], flush=True)
    print(f"\nmatrix at scale {a.scale:g} ({len(rows)} cases, {time.perf_counter() - t0:.0f} s):\n")
    print(format_table(rows))
    bad = [r.name for r in rows if not r.refused and r.n_gross > 0]
    refused = [r.name for r in rows if r.refused]
    print(
        f"\nvertices > 5 mm in: {', '.join(bad) or 'none'}; refused: {', '.join(refused) or 'none'}"
    )
    for n in names:
        print(f"  {n:<16} {MATRIX_NOTES.get(n, '')}")
    if a.json:
        a.json.write_text(json.dumps(as_dicts(rows), indent=2))
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
