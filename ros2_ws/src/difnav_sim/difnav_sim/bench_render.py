"""Panorama rendering speed on generated scenes, plus a top-down map and a panorama strip per category.

    python -m difnav_sim.bench_render [--out ./out/bench_sim] [--seed 0] [--repeats 20] [--workers 1 2]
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


def time_render(renderer: PanoramaRenderer, pose, repeats: int) -> tuple:
    """Median wall and CPU milliseconds per panorama (CPU time of this process: on a busy machine it
    shows the cost; with worker processes it leaves their share out)."""
    renderer.render(pose)
    wall, cpu = [], []
    for _ in range(repeats):
        start, start_cpu = time.perf_counter(), time.process_time()
        renderer.render(pose)
        wall.append(time.perf_counter() - start)
        cpu.append(time.process_time() - start_cpu)
    return 1000.0 * float(np.median(wall)), 1000.0 * float(np.median(cpu))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path("out/bench_sim"))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--repeats", type=int, default=20, help="renders per measurement (median reported)")
    parser.add_argument("--sizes", type=int, nargs="+", default=[64, 128, 224])
    parser.add_argument("--views", type=int, default=12)
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2],
                        help="renderer worker processes to measure (1 = in-process)")
    args = parser.parse_args(argv)
    if args.repeats < 1:
        parser.error("--repeats must be >= 1")
    args.out.mkdir(parents=True, exist_ok=True)
    strip_size = 128 if 128 in args.sizes else args.sizes[0]
    header = f"{'scene':<20}{'faces':>7}{'workers':>8}" + "".join(f"{f'{s}px wall/cpu ms':>22}" for s in args.sizes)
    print(f"{args.views}-view RGB-D panorama, median of {args.repeats} renders")
    print(header)
    for category in CATEGORIES:
        scene = generate_scene(category, args.seed)
        pose = viewpoint(scene.annotations)
        for workers in args.workers:
            row = f"{scene.scene_id:<20}{len(scene.mesh.faces):>7}{workers:>8}"
            for size in args.sizes:
                with PanoramaRenderer(scene.mesh, width=size, height=size, num_views=args.views,
                                      workers=workers) as renderer:
                    wall, cpu = time_render(renderer, pose, args.repeats)
                    row += f"{f'{wall:.1f} / {cpu:.1f}':>22}"
                    if size == strip_size:
                        strip = renderer.render(pose)
            print(row, flush=True)
        plot_topdown(scene, args.out / f"{scene.scene_id}_topdown.png", trajectory=[pose[:3]],
                     title=f"{scene.scene_id} (dot: panorama viewpoint)")
        panorama_strip(strip, args.out / f"{scene.scene_id}_panorama.png")
    print(f"pictures in {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
