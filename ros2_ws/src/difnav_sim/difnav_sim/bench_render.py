"""Panorama rendering speed on generated scenes, plus a top-down map and a panorama strip per category.

    python -m difnav_sim.bench_render [--out ./out/bench_sim] [--seed 0] [--repeats 20] [--workers 1 2]
        [--sizes 64 128 224] [--variants per_view "strip full" strip]

Variants: per_view (the reference: every pixel's own ray), "strip full" (one shared strip cast, every
strip sample cast) and strip (the default: the strip cast adaptively, a third of its rays).
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np

from .rendering.panorama import PanoramaRenderer
from .scenes.procedural import CATEGORIES, generate_scene
from .visualization import panorama_strip, plot_topdown


def viewpoint(annotations) -> tuple:
    """A pose that sees something: at the foot of the stairs looking up, else just inside the
    largest room's first door, looking into the room."""
    if annotations.stairs:
        stairs = annotations.stairs[0]
        bottom, top = np.asarray(stairs.bottom, float), np.asarray(stairs.top, float)
        axis = (top - bottom)[:2] / np.linalg.norm((top - bottom)[:2])
        start = bottom[:2] - 0.8 * axis
        return (float(start[0]), float(start[1]), float(bottom[2]), math.atan2(axis[1], axis[0]))
    room = max(annotations.rooms, key=lambda r: r.area)
    door = next(d for d in annotations.doors if room.id in d.rooms)
    centre = room.centroid
    towards = centre[:2] - np.asarray(door.position[:2])
    towards /= max(np.linalg.norm(towards), 1e-9)
    polygon = np.asarray(room.polygon)
    # step in perpendicular to the door's wall
    if np.isclose(polygon[:, 0], door.position[0], atol=0.02).any():
        normal = np.array([np.sign(towards[0]), 0.0])
    else:
        normal = np.array([0.0, np.sign(towards[1])])
    p = np.asarray(door.position[:2]) + 0.8 * normal
    return (float(p[0]), float(p[1]), float(room.floor_z), math.atan2(normal[1], normal[0]))


# (label, PanoramaRenderer settings): the reference first, the default (what the simulator uses) last
VARIANTS = (
    ("per_view", dict(method="per_view")),
    ("strip full", dict(method="strip", adaptive=False)),
    ("strip", dict()),
)


def time_render(renderer: PanoramaRenderer, pose, repeats: int) -> tuple:
    """Median wall and CPU milliseconds per panorama (CPU time of this process: on a busy machine it
    shows the cost; with worker processes it leaves their share out)."""
    (wall, cpu), = time_renders([renderer], pose, repeats)
    return wall, cpu


def time_renders(renderers, pose, repeats: int) -> list:
    """time_render for several renderers, their renders interleaved (one of each in turn), so that a
    change in the machine's load shifts them all alike and their ratios hold."""
    for renderer in renderers:
        renderer.render(pose)
    wall = [[] for _ in renderers]
    cpu = [[] for _ in renderers]
    for _ in range(repeats):
        for k, renderer in enumerate(renderers):
            start, start_cpu = time.perf_counter(), time.process_time()
            renderer.render(pose)
            wall[k].append(time.perf_counter() - start)
            cpu[k].append(time.process_time() - start_cpu)
    return [(1000.0 * float(np.median(w)), 1000.0 * float(np.median(c))) for w, c in zip(wall, cpu)]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path("out/bench_sim"))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--repeats", type=int, default=20, help="renders per measurement (median reported)")
    parser.add_argument("--sizes", type=int, nargs="+", default=[64, 128, 224])
    parser.add_argument("--views", type=int, default=12)
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2],
                        help="renderer worker processes to measure (1 = in-process)")
    parser.add_argument("--variants", nargs="+", default=[label for label, _ in VARIANTS],
                        choices=[label for label, _ in VARIANTS],
                        help="renderers to time; ratios are against the first one given")
    args = parser.parse_args(argv)
    if args.repeats < 1:
        parser.error("--repeats must be >= 1")
    args.out.mkdir(parents=True, exist_ok=True)
    variants = [(label, settings) for label, settings in VARIANTS if label in args.variants]
    variants.sort(key=lambda v: args.variants.index(v[0]))
    strip_size = 128 if 128 in args.sizes else args.sizes[0]
    print(f"{args.views}-view RGB-D panorama, median wall / CPU ms of {args.repeats} renders, the variants' "
          f"renders interleaved;\n(wall x / CPU x): {variants[0][0]}'s time / this variant's (CPU x with 1 worker "
          f"only: the CPU time leaves worker processes out)")
    described = [f"{label} ({', '.join(f'{k}={v!r}' for k, v in settings.items()) or 'the defaults'})"
                 for label, settings in variants]
    print(f"variants: {'; '.join(described)}")
    print(f"{'scene':<20}{'faces':>7}{'workers':>8}  {'variant':<12}"
          + "".join(f"{f'{s}px':>28}" for s in args.sizes))
    for category in CATEGORIES:
        scene = generate_scene(category, args.seed)
        pose = viewpoint(scene.annotations)
        for workers in args.workers:
            rows = [[] for _ in variants]
            for size in args.sizes:
                renderers = [PanoramaRenderer(scene.mesh, width=size, height=size, num_views=args.views,
                                              workers=workers, **settings) for _, settings in variants]
                try:
                    timings = time_renders(renderers, pose, args.repeats)
                    if size == strip_size and workers == args.workers[0]:
                        strip = renderers[-1].render(pose)
                finally:
                    for renderer in renderers:
                        renderer.close()
                for k, (wall, cpu) in enumerate(timings):
                    ratio = ""
                    if k and workers == 1:
                        ratio = f" ({timings[0][0] / wall:.1f}x / {timings[0][1] / max(cpu, 1e-6):.1f}x)"
                    elif k:
                        ratio = f" ({timings[0][0] / wall:.1f}x)"
                    rows[k].append(f"{wall:.1f} / {cpu:.1f}{ratio}")
            for k, (label, _) in enumerate(variants):
                first = f"{scene.scene_id:<20}{len(scene.mesh.faces):>7}{workers:>8}" if k == 0 else " " * 35
                print(f"{first}  {label:<12}" + "".join(f"{cell:>28}" for cell in rows[k]), flush=True)
        plot_topdown(scene, args.out / f"{scene.scene_id}_topdown.png", trajectory=[pose[:3]],
                     title=f"{scene.scene_id} (dot: panorama viewpoint)")
        panorama_strip(strip, args.out / f"{scene.scene_id}_panorama.png")
    print(f"pictures in {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
