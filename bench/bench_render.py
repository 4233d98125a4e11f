"""Virtual-rig render speed: a full-size (3008 x 2000) stereo pair with shadows.

Prints wall and CPU seconds per stage, the embree ray throughput (Mrays/s) and, as peers
measured in the same run, trimesh's plain (non-embree) ray caster on a sample of the same
rays and a single-camera render, so the numbers read as ratios on whatever machine runs it.

    .venv/bin/python bench/bench_render.py [--scene default] [--scale 1.0] [--peer-rays 20000]

Target: the pair (left + right, shadows included) in < 60 s on the 2-core dev machine.
"""

from __future__ import annotations

import argparse
import threading
import time

import numpy as np


class _Clock:
    def __enter__(self):
        self.w0, self.c0 = time.perf_counter(), time.process_time()
        return self

    def __exit__(self, *exc):
        self.wall = time.perf_counter() - self.w0
        self.cpu = time.process_time() - self.c0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="default")
    ap.add_argument("--scale", type=float, default=1.0)
    ap.add_argument(
        "--peer-rays", type=int, default=20000, help="rays for the plain trimesh caster"
    )
    args = ap.parse_args()

    from trimesh.ray.ray_triangle import RayMeshIntersector as PlainIntersector

    from bctscan.sim import World, named_scene

    rows = []
    with _Clock() as c:
        world = World(named_scene(args.scene), seed=0, scale=args.scale)
        world.first_hits(world.rig.left.C[None, :], np.array([[0.0, 0.0, 1.0]]))  # builds the BVH
    rows.append((f"world (mesh {len(world.F)} faces, BVH)", c.wall, c.cpu, None))
    cam = world.rig.left
    with _Clock() as c:
        dirs = world.rays(cam)
    rows.append(("pixel rays, exact undistortion (left)", c.wall, c.cpu, None))
    world.rays(world.rig.right)

    # embree throughput on the primary rays alone
    n0 = world.rays_cast
    with _Clock() as c:
        tri = world.first_hits(cam.C[None, :], dirs)
    n_primary = world.rays_cast - n0
    rows.append(("embree primary rays (left)", c.wall, c.cpu, n_primary / c.wall / 1e6))
    embree_rate = n_primary / c.wall

    # peer 1: trimesh's plain ray caster on a sample of the same rays
    sel = np.random.default_rng(0).choice(len(dirs), min(args.peer_rays, len(dirs)), replace=False)
    plain = PlainIntersector(world.mesh)
    with _Clock() as c:
        ptri = plain.intersects_first(np.broadcast_to(cam.C, (len(sel), 3)), dirs[sel])
    plain_rate = len(sel) / c.wall
    agree = np.mean(ptri == tri[sel])
    rows.append((f"peer: trimesh plain caster, {len(sel)} rays", c.wall, c.cpu, plain_rate / 1e6))

    world._hits.clear()
    n0 = world.rays_cast
    with _Clock() as c:
        left = world.render("left")
    rows.append(
        (
            "render left (rays+shadows+shading+sensor)",
            c.wall,
            c.cpu,
            (world.rays_cast - n0) / c.wall / 1e6,
        )
    )
    single = c.wall
    with _Clock() as c:
        world.encode(left)
    rows.append(("JPEG encode (one image)", c.wall, c.cpu, None))

    world._hits.clear()
    n0 = world.rays_cast
    with _Clock() as c:
        world.render("left")
        world.render("right")
    pair_seq = c.wall
    rows.append(("stereo pair, sequential", c.wall, c.cpu, (world.rays_cast - n0) / c.wall / 1e6))

    world._hits.clear()
    n0 = world.rays_cast
    with _Clock() as c:
        ts = [threading.Thread(target=world.render, args=(r,)) for r in ("left", "right")]
        for t in ts:
            t.start()
        for t in ts:
            t.join()
    pair_thr = c.wall
    rows.append(
        (
            "stereo pair, two threads (as Rig.capture)",
            c.wall,
            c.cpu,
            (world.rays_cast - n0) / c.wall / 1e6,
        )
    )

    W, H = cam.width, cam.height
    print(f"scene {args.scene}, {W}x{H} px per camera, {W * H / 1e6:.1f} Mpx")
    print(
        f"{'stage':48s} {'wall s':>8s} {'cpu s':>8s} {'Mrays/s':>8s}  (rays cast / wall time of "
        "the stage)"
    )
    for name, wall, cpu, rate in rows:
        print(f"{name:48s} {wall:8.2f} {cpu:8.2f} {'' if rate is None else f'{rate:8.3g}':>8s}")
    print()
    print(
        f"embree vs plain trimesh caster: {embree_rate / plain_rate:.0f}x faster "
        f"({embree_rate / 1e6:.2f} vs {plain_rate / 1e6:.4f} Mrays/s; first hits agree on "
        f"{agree:.1%})"
    )
    print(
        f"stereo pair / single camera: sequential {pair_seq / single:.2f}x, threaded "
        f"{pair_thr / single:.2f}x"
    )
    ok = min(pair_seq, pair_thr) < 60.0
    print(
        f"stereo pair in {min(pair_seq, pair_thr):.1f} s: {'meets' if ok else 'MISSES'} the 60 s "
        "target"
    )


if __name__ == "__main__":
    main()
