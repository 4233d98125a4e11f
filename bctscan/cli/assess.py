"""``bctscan assess``: accuracy of a reconstructed mesh against a virtual capture's ground truth."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from bctscan.errors import InputError

TARGETS = {"light": "LIGHT_SKIN_TARGETS", "hard": "HARD_SCENE_TARGETS"}


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "assess",
        help="accuracy of a mesh against a virtual capture's ground truth (and side-view contour error)",
        description="Point-to-triangle error, coverage and breast-ROI numbers of MESH against the "
                    "ground truth of a virtual capture folder, plus the side-view contour error "
                    "(against the true mesh and against the side photograph when present).",
    )
    p.add_argument("mesh", metavar="MESH", help="reconstructed mesh (PLY, STL or OBJ), mm, left camera frame")
    p.add_argument("--truth", required=True, metavar="CAPTURE_DIR", help="virtual capture folder (has truth/truth.npz)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    p.add_argument("--plots", metavar="DIR", help="write contour_error.png, error_histogram.png, error_map.png, report.pdf")
    p.add_argument("--targets", choices=sorted(TARGETS), help="also check the issue's target set (exit 1 if missed)")
    p.add_argument("--max-vertices", type=int, metavar="N", help="measure every k-th vertex so at most N are measured")
    p.set_defaults(func=run)


def load_mesh(path: str | Path) -> tuple[np.ndarray, np.ndarray | None]:
    """(vertices (V,3) float64, faces (F,3) int64 or None for a point cloud) from PLY/STL/OBJ."""
    import trimesh

    path = Path(path)
    if not path.is_file():
        raise InputError(f"mesh {path} does not exist")
    if path.suffix.lower() not in (".ply", ".stl", ".obj"):
        raise InputError(f"mesh {path} has suffix {path.suffix!r}; use PLY, STL or OBJ")
    if path.stat().st_size == 0:
        raise InputError(f"mesh {path} is empty (0 bytes)")
    try:
        m = trimesh.load(str(path), process=False)
    except Exception as exc:  # trimesh raises many kinds for damaged files
        raise InputError(f"mesh {path} cannot be read ({type(exc).__name__}: {exc}); is it a valid mesh?") from None
    if isinstance(m, trimesh.Scene):
        geoms = list(m.geometry.values())
        if not geoms:
            raise InputError(f"mesh {path} holds no geometry")
        m = trimesh.util.concatenate(geoms) if len(geoms) > 1 else geoms[0]
    v = np.asarray(getattr(m, "vertices", np.zeros((0, 3))), dtype=np.float64)
    if v.ndim != 2 or len(v) == 0:
        raise InputError(f"mesh {path} has no vertices")
    f = getattr(m, "faces", None)
    f = None if f is None or len(f) == 0 else np.asarray(f, dtype=np.int64)
    return v, f


def run(args: argparse.Namespace) -> int:
    from bctscan import assess
    from bctscan.sim import load_truth

    vertices, faces = load_mesh(args.mesh)
    finite = np.isfinite(vertices).all(axis=1)
    if not finite.all():
        raise InputError(f"mesh {args.mesh} has {int((~finite).sum())} vertices with NaN/inf coordinates")
    if args.max_vertices is not None and args.max_vertices < 1:
        raise InputError("--max-vertices must be at least 1")
    truth = load_truth(args.truth)
    query = assess.MeshQuery(truth.vertices, truth.faces, what="truth mesh")
    rep = assess.surface_accuracy(vertices, truth, max_vertices=args.max_vertices, query=query)

    contours, contour_notes = assess.capture_contours(vertices, faces, truth, args.truth)

    target = getattr(assess, TARGETS[args.targets]) if args.targets else None
    failures = rep.failures(target) if target is not None else []

    if args.plots:
        from bctscan.report import write_validation_plots

        write_validation_plots(args.plots, rep, contours, vertices, faces,
                               meta={"mesh": args.mesh, "truth": args.truth},
                               targets=[target] if target is not None else None)

    if args.json:
        out = {"mesh": str(args.mesh), "truth": str(args.truth), **rep.as_dict()}
        out["contour"] = {c.source: c.as_dict() for c in contours}
        if contour_notes:
            out["contour_notes"] = contour_notes
        if target is not None:
            out["targets"] = {"name": target.name, "met": not failures, "failures": failures}
        if args.plots:
            out["plots"] = str(args.plots)
        print(json.dumps(out))
    else:
        print(f"{args.mesh} against the ground truth of {args.truth}")
        print(rep.format())
        for c in contours:
            print(c.format())
        for k, v in contour_notes.items():
            print(f"contour ({k}): not computed: {v}")
        if target is not None:
            print(f"targets '{target.name}': " + ("met" if not failures else "NOT met: " + "; ".join(failures)))
        if args.plots:
            print(f"plots in {args.plots}")
    sys.stdout.flush()
    return 1 if failures else 0

