"""Timings of the navigation core: ``python -m difnav_sim.bench_navigation``.

Prints (best of 3, milliseconds) the navigability build time, the 32-neighbour geodesic graph
build (once per floor), one full geodesic field, one shortest path given its cached goal field,
the mean oracle call along an expert walk (radius 0.5 m) and the mean executed 0.25 m step, for a 20 m x 20 m two-level mesh built here (box geometry: walls, an
upper floor slab over part of the lower floor, a staircase joining them) and, when
``difnav_sim.scenes.procedural`` is available, for its generated scenes. The mesh builders are
also used by the navigation tests.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
import trimesh


def box(lo, hi) -> trimesh.Trimesh:
    """Axis-aligned solid box between corners lo and hi (outward normals)."""
    lo = np.asarray(lo, dtype=np.float64)
    hi = np.asarray(hi, dtype=np.float64)
    if np.any(hi <= lo):
        raise ValueError(f"box needs hi > lo on every axis, got {lo} and {hi}")
    return trimesh.creation.box(extents=hi - lo,
                                transform=trimesh.transformations.translation_matrix((lo + hi) / 2))


def staircase(x_start, y0, y1, step_height, step_depth, steps, direction=-1.0):
    """Solid steps standing on z = 0, step k (1..steps) rising to k * step_height; the
    flight climbs from x_start towards decreasing x (direction -1) or increasing x (+1)."""
    parts = []
    for k in range(1, steps + 1):
        a = x_start + direction * (k - 1) * step_depth
        b = x_start + direction * k * step_depth
        parts.append(box((min(a, b), y0, 0.0), (max(a, b), y1, k * step_height)))
    return parts


def two_level_mesh(size=20.0, upper_x=8.0, step_height=0.17, steps=16, step_depth=0.3,
                   stairs_y=(2.0, 3.2), wall_height=2.5) -> trimesh.Trimesh:
    """Lower floor (z = 0) of size x size m; an upper floor slab over x in [0, upper_x] at
    z = steps * step_height, partly above the lower floor; a straight staircase along +x
    joining them, whose last step is level with the upper floor; a few lower-floor walls."""
    top = steps * step_height
    t = 0.1
    parts = [box((0, 0, -0.2), (size, size, 0.0)),
             box((0, 0, top - 0.2), (upper_x, size, top)),
             box((0, 0, 0), (t, size, top + wall_height)),
             box((size - t, 0, 0), (size, size, wall_height)),
             box((0, 0, 0), (size, t, top + wall_height)),
             box((0, size - t, 0), (size, size, top + wall_height)),
             # interior walls on the lower floor, one with a door gap
             box((0.7 * size, 0, 0), (0.7 * size + 0.1, 0.4 * size, wall_height)),
             box((0.7 * size, 0.45 * size, 0), (0.7 * size + 0.1, size, wall_height)),
             box((upper_x + 1.0, 0.3 * size, 0), (0.65 * size, 0.3 * size + 0.1, wall_height))]
    parts += staircase(upper_x + steps * step_depth, stairs_y[0], stairs_y[1],
                       step_height, step_depth, steps, direction=-1.0)
    return trimesh.util.concatenate(parts)


def _time(fn, repeat=3):
    best, value = math.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        value = fn()
        best = min(best, time.perf_counter() - t0)
    return best, value


def bench(name: str, mesh: trimesh.Trimesh, rng: np.random.Generator, steps: int = 400) -> dict:
    from difnav_sim.navigation.geodesic import GeodesicField, geodesic_graph, shortest_path
    from difnav_sim.navigation.motion import MotionModel
    from difnav_sim.navigation.navigability import NavigableFloor
    from difnav_sim.navigation.oracle import GeodesicOracle

    t_build, floor = _time(lambda: NavigableFloor.from_mesh(mesh))
    comp = floor.largest_component()
    goal = floor.sample_point(rng, comp)
    start = floor.sample_point(rng, comp)
    t_graph, _ = _time(lambda: geodesic_graph(floor, rebuild=True), repeat=1)
    t_field, _ = _time(lambda: GeodesicField(floor, goal))
    t_path, path = _time(lambda: shortest_path(floor, start, goal))
    oracle = GeodesicOracle(floor, goal, path)
    motion = MotionModel(floor)
    pose = (start[0], start[1], start[2], 0.0)
    oracle_calls, t_oracle = 0, 0.0
    for _ in range(200):
        t0 = time.perf_counter()
        answer = oracle.waypoint(pose, 0.5)
        t_oracle += time.perf_counter() - t0
        oracle_calls += 1
        if answer.stop:
            break
        pose = motion.step(pose, answer.waypoint).pose
    pose = (start[0], start[1], start[2], 0.0)
    executed, contacts, t_steps = 0, 0, 0.0
    while executed < steps:
        target = floor.sample_point(rng, comp)
        for _ in range(40):
            d = target[:2] - np.asarray(pose[:2])
            n = float(np.linalg.norm(d))
            if n < 0.05:
                break
            aim = np.array([pose[0], pose[1], pose[2]]) + np.append(d / n * min(n, 0.25), 0.0)
            t0 = time.perf_counter()
            result = motion.step(pose, aim)
            t_steps += time.perf_counter() - t0
            pose = result.pose
            contacts += result.contacts
            executed += 1
    row = {
        "scene": name,
        "cells": len(floor.nav_nodes),
        "components": floor.num_components,
        "build_ms": 1e3 * t_build,
        "geodesic_graph_ms": 1e3 * t_graph,
        "field_ms": 1e3 * t_field,
        "path_ms": 1e3 * t_path,
        "path_points": len(path),
        "oracle_ms": 1e3 * t_oracle / oracle_calls,
        "step_ms": 1e3 * t_steps / executed,
        "contacts_per_step": contacts / executed,
    }
    return row


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--steps", type=int, default=400, help="executed steps per scene")
    args = parser.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    scenes = [("two_level_20m", two_level_mesh())]
    try:
        from difnav_sim.scenes import procedural
    except ImportError:
        procedural = None
    if procedural is not None:
        for category in procedural.CATEGORIES:
            scenes.append((f"procedural/{category}", procedural.generate_scene(category, args.seed).mesh))
    header = ("scene", "cells", "components", "build_ms", "geodesic_graph_ms", "field_ms",
              "path_ms", "path_points", "oracle_ms", "step_ms", "contacts_per_step")
    print(" ".join(f"{h:>17}" for h in header))
    for name, mesh in scenes:
        row = bench(name, mesh, rng, args.steps)
        print(" ".join(f"{row[h]:>17.3f}" if isinstance(row[h], float) else f"{row[h]:>17}"
                       for h in header))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
