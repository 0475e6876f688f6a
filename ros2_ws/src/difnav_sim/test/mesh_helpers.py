"""Test meshes of the navigation tests (the benchmark's own meshes stay in bench_navigation)."""

import trimesh

from difnav_sim.bench_navigation import box


def room_mesh(size_x=10.0, size_y=10.0, wall_height=2.5, wall_thickness=0.1, walls=()) -> trimesh.Trimesh:
    """A floor slab (top at z = 0) with walls around it and extra wall boxes ``walls``
    given as ((x0, y0), (x1, y1)) footprints."""
    t = wall_thickness
    parts = [box((0, 0, -0.2), (size_x, size_y, 0.0)),
             box((0, 0, 0), (t, size_y, wall_height)),
             box((size_x - t, 0, 0), (size_x, size_y, wall_height)),
             box((0, 0, 0), (size_x, t, wall_height)),
             box((0, size_y - t, 0), (size_x, size_y, wall_height))]
    for (x0, y0), (x1, y1) in walls:
        parts.append(box((x0, y0, 0), (x1, y1, wall_height)))
    return trimesh.util.concatenate(parts)
