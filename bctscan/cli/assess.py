"""``bctscan assess``: a reconstructed mesh against ground truth or another scanner's mesh.

Accuracy against a virtual capture's ground truth, or comparison with another scanner's mesh.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from bctscan.errors import InputError

TARGETS = {"light": "LIGHT_SKIN_TARGETS", "hard": "HARD_SCENE_TARGETS"}


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``bctscan assess`` sub-command to the command line.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The ``bctscan`` parser's sub-commands.
    """
    p = sub.add_parser(
        "assess",
        help="accuracy of a mesh against a virtual capture's ground truth, or against another"
        " scanner's mesh",
        description="With --truth: point-to-triangle error, coverage and breast-ROI numbers of "
        "MESH against the ground truth of a virtual capture folder, plus the side-view contour "
        "error (against the true mesh and against the side photograph when present). "
        "With --reference: MESH registered rigidly onto another scanner's mesh, the "
        "distances both ways and the coverage.",
    )
    p.add_argument(
        "mesh", metavar="MESH", help="reconstructed mesh (PLY, STL or OBJ), mm, left camera frame"
    )
    which = p.add_mutually_exclusive_group(required=True)
    which.add_argument(
        "--truth", metavar="CAPTURE_DIR", help="virtual capture folder (has truth/truth.npz)"
    )
    which.add_argument(
        "--reference", metavar="OTHER_MESH", help="another scanner's mesh (PLY, STL or OBJ), mm"
    )
    add_unit_argument(p, "--reference-unit", "OTHER_MESH")
    p.add_argument(
        "--reference-y-up",
        action="store_true",
        help="OTHER_MESH has y up and faces +z (to start the registration from landmarks)",
    )
    p.add_argument(
        "--coverage-mm",
        type=float,
        default=3.0,
        metavar="MM",
        help="distance within which a surface counts as covered (--reference; default 3)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    p.add_argument(
        "--plots",
        metavar="DIR",
        help="write contour_error.png, error_histogram.png, error_map.png, report.pdf "
        "(--reference: distance_map.png, distance_histogram.png)",
    )
    p.add_argument(
        "--targets",
        choices=sorted(TARGETS),
        help="also check a target set (exit 1 if missed; --truth only)",
    )
    p.add_argument(
        "--max-vertices",
        type=int,
        metavar="N",
        help="measure every k-th vertex so at most N are measured (a quicker look than the"
        " app's check, which measures them all)",
    )
    p.set_defaults(func=run)


#: Millimetres per unit of a mesh file (``--unit``).
MESH_UNITS = {"mm": 1.0, "cm": 10.0, "m": 1000.0, "in": 25.4}

#: A torso front spans 300-700 mm; a mesh whose largest side is below this is in another unit.
SMALLEST_TORSO_MM = 100.0


def add_unit_argument(p: argparse.ArgumentParser, flag: str = "--unit", what: str = "MESH") -> None:
    """The ``--unit`` option of a command that reads meshes of other tools.

    Parameters
    ----------
    p : argparse.ArgumentParser
        The command's parser.
    flag : str
        The option's name.
    what : str
        The meshes it applies to, in the help text.
    """
    p.add_argument(
        flag,
        choices=sorted(MESH_UNITS),
        default="mm",
        help=f"length unit of {what} (default mm; phone and CAD tools often write m)",
    )


def load_mesh(
    path: str | Path, unit: str = "mm", *, flag: str = "--unit"
) -> tuple[np.ndarray, np.ndarray | None]:
    """Read a mesh or point cloud from PLY, STL or OBJ, in mm.

    Parameters
    ----------
    path : str or Path
        The mesh file.
    unit : {"mm", "cm", "m", "in"}
        Its length unit (:data:`MESH_UNITS`); the vertices are returned in mm.
    flag : str
        The option that sets ``unit``, named in the error for a mesh in another unit.

    Returns
    -------
    vertices : (V, 3) float64 ndarray, mm
        The vertices (a scene's geometries concatenated).
    faces : (F, 3) int64 ndarray or None
        The triangles; None for a point cloud.

    Raises
    ------
    InputError
        When the file is missing, empty, of another kind or cannot be read, or so small in
        mm that it must be in another unit (a torso spans 300-700 mm).
    """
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
    except Exception as exc:  # noqa: BLE001  trimesh raises many kinds for damaged files
        raise InputError(
            f"mesh {path} cannot be read ({type(exc).__name__}: {exc}); is it a valid mesh?"
        ) from None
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
    v = v * MESH_UNITS[unit]
    finite = v[np.isfinite(v).all(axis=1)]
    span = float(np.ptp(finite, axis=0).max()) if len(finite) else 0.0
    if 0.0 < span < SMALLEST_TORSO_MM:
        guess = next(
            (
                u
                for u in ("m", "in", "cm")
                if 300.0 <= span * MESH_UNITS[u] / MESH_UNITS[unit] <= 1500.0
            ),
            None,
        )
        words = {"m": "metres", "in": "inches", "cm": "centimetres"}
        raise InputError(
            f"mesh {path} is only {span:.3g} mm across at its largest, read as {unit}; a torso "
            "front is 300-700 mm"
            + (f": it looks like {words[guess]}, so pass {flag} {guess}" if guess else "")
        )
    return v, f


def run(args: argparse.Namespace) -> int:
    """Run ``bctscan assess`` with its parsed arguments.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line.

    Returns
    -------
    int
        0, or 1 when ``--targets`` are missed (the others are
        :data:`bctscan.errors.EXIT_CODES`).
    """
    from bctscan import assess
    from bctscan.sim import load_truth

    vertices, faces = load_mesh(args.mesh)
    finite = np.isfinite(vertices).all(axis=1)
    if not finite.all():
        raise InputError(
            f"mesh {args.mesh} has {int((~finite).sum())} vertices with NaN/inf coordinates"
        )
    if args.max_vertices is not None and args.max_vertices < 1:
        raise InputError("--max-vertices must be at least 1")
    if args.reference:
        return run_reference(args, vertices, faces)
    truth = load_truth(args.truth)
    if args.max_vertices is None:
        # the app's check, as the validation run makes it (the contours are drawn below)
        tri = faces if faces is not None else np.zeros((0, 3), np.int64)  # a point cloud
        rep = assess.check_surface(vertices, tri, truth=truth, contour=False).accuracy
    else:  # a quicker look at a subsample: the error of every k-th vertex
        query = assess.MeshQuery(truth.vertices, truth.faces, what="truth mesh")
        rep = assess.surface_accuracy(vertices, truth, max_vertices=args.max_vertices, query=query)

    contours, contour_notes = assess.capture_contours(vertices, faces, truth, args.truth)

    target = getattr(assess, TARGETS[args.targets]) if args.targets else None
    failures = rep.failures(target) if target is not None else []

    if args.plots:
        from bctscan.report import write_validation_plots

        write_validation_plots(
            args.plots,
            rep,
            contours,
            vertices,
            faces,
            meta={"mesh": args.mesh, "truth": args.truth},
            targets=[target] if target is not None else None,
        )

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
            print(
                f"targets '{target.name}': "
                + ("met" if not failures else "NOT met: " + "; ".join(failures))
            )
        if args.plots:
            print(f"plots in {args.plots}")
    sys.stdout.flush()
    return 1 if failures else 0


def run_reference(args: argparse.Namespace, vertices: np.ndarray, faces: np.ndarray | None) -> int:
    """``--reference``: register MESH onto OTHER_MESH, distances both ways, coverage, plots.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line.
    vertices : (V, 3) float64 ndarray, mm
        MESH's vertices.
    faces : (F, 3) int64 ndarray or None
        MESH's triangles (None: a point cloud, refused).

    Returns
    -------
    int
        The exit code (0: done).
    """
    from bctscan.assess import CAMERA_FRAME, Y_UP_FRAME, compare_with_reference

    if args.targets:
        raise InputError("--targets applies to --truth only")
    if faces is None:
        raise InputError(
            f"mesh {args.mesh} has no triangles; comparing with a reference needs a surface mesh"
        )
    rv, rf = load_mesh(args.reference, args.reference_unit, flag="--reference-unit")
    if rf is None:
        raise InputError(f"reference {args.reference} has no triangles; give a surface mesh")
    if not np.isfinite(rv).all():
        raise InputError(f"reference {args.reference} has vertices with NaN/inf coordinates")
    if not args.coverage_mm > 0:
        raise InputError("--coverage-mm must be positive")
    frames = (CAMERA_FRAME, Y_UP_FRAME if args.reference_y_up else CAMERA_FRAME)
    res = compare_with_reference(
        vertices, faces, rv, rf, landmark_frames=frames, coverage_mm=args.coverage_mm
    )
    if args.plots:
        from bctscan.report import plot_error_histogram, plot_error_map

        out = Path(args.plots)
        out.mkdir(parents=True, exist_ok=True)
        plot_error_map(
            res.vertices,
            faces,
            res.to_reference.signed,
            out / "distance_map.png",
            signed=True,
            label="distance to the reference (mm)",
            title=f"{Path(args.mesh).name} against {Path(args.reference).name}",
        )
        plot_error_histogram(
            res.to_reference.unsigned,
            out / "distance_histogram.png",
            title="Distance to the reference (mm)",
        )
    if args.json:
        d = {"mesh": str(args.mesh), "reference": str(args.reference), **res.as_dict()}
        if args.plots:
            d["plots"] = str(args.plots)
        print(json.dumps(d))
    else:
        print(f"{args.mesh} against the reference {args.reference}")
        print(res.format())
        if args.plots:
            print(f"plots in {args.plots}")
    sys.stdout.flush()
    return 0
