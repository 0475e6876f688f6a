"""Pictures of scenes, paths and panoramas (matplotlib, Agg backend: no display needed)."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import PolyCollection  # noqa: E402
from matplotlib.patches import FancyArrowPatch, Polygon  # noqa: E402

from .scenes.procedural import FLOOR_COLOURS  # noqa: E402
from .scenes.scene import Scene  # noqa: E402


def _points(array, name: str):
    if array is None:
        return None
    p = np.asarray(array, dtype=float)
    if p.ndim == 1:
        p = p[None]
    if p.ndim != 2 or p.shape[1] < 2:
        raise ValueError(f"{name} must be an array of [x, y] or [x, y, z(, yaw)] rows, got shape {p.shape}")
    if p.shape[1] == 2:
        p = np.hstack([p, np.zeros((len(p), 1))])
    return p[:, :3]


def _rgb(colour):
    return tuple(float(c) / 255.0 for c in list(colour)[:3])


def _level_mask(points, levels, level):
    """Rows of points whose z is on this level (nearest floor at or below z + 0.5)."""
    if points is None:
        return None
    if len(levels) <= 1:
        return np.ones(len(points), dtype=bool)
    heights = np.asarray(levels)
    below = points[:, 2:3] + 0.5 >= heights[None, :]
    idx = np.where(below.any(axis=1), np.argmax(np.where(below, heights[None, :], -np.inf), axis=1), 0)
    return idx == level


def _masked_line(ax, points, mask, **style):
    if points is None or not mask.any():
        return
    xy = points[:, :2].copy()
    xy[~mask] = np.nan
    ax.plot(xy[:, 0], xy[:, 1], **style)


def _draw_mesh_floor(ax, scene: Scene, cut_height: float):
    """Without annotations: upward-facing triangles below cut_height, painted low to high."""
    mesh = scene.mesh
    normals = np.asarray(mesh.face_normals)
    triangles = np.asarray(mesh.triangles)
    z = triangles[:, :, 2].mean(axis=1)
    keep = (normals[:, 2] > 0.7) & (z < cut_height)
    order = np.argsort(z[keep])
    tris = triangles[keep][order][:, :, :2]
    colours = np.asarray(mesh.visual.face_colors, dtype=float)[keep][order][:, :3] / 255.0
    ax.add_collection(PolyCollection(tris, facecolors=colours, edgecolors="none"))


def _draw_annotations(ax, annotations, level: int):
    stairwell_ids = {r.id for r in annotations.rooms if r.type == "stairwell"}
    rooms = [r for r in annotations.rooms if r.level == level or r.id in stairwell_ids]
    for room in rooms:
        colour = _rgb(FLOOR_COLOURS.get(room.type, (200, 200, 200)))
        ax.add_patch(Polygon(room.polygon, closed=True, facecolor=colour, alpha=0.35, edgecolor="black", lw=1.5))
        c = room.centroid
        ax.text(c[0], c[1], f"{room.type}\n{room.id}", ha="center", va="center", fontsize=7, weight="bold",
                color="black", alpha=0.8)
    room_ids = {r.id for r in rooms}
    for obj in annotations.objects:
        if obj.room not in room_ids:
            continue
        hx, hy = obj.size[0] / 2, obj.size[1] / 2
        c, s = math.cos(obj.yaw), math.sin(obj.yaw)
        corners = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
        world = corners @ np.array([[c, s], [-s, c]]) + np.asarray(obj.position[:2])
        ax.add_patch(Polygon(world, closed=True, facecolor=_rgb(obj.colour), edgecolor="black", lw=0.5))
        ax.text(obj.position[0], obj.position[1], obj.type, ha="center", va="center", fontsize=5)
    by_id = {r.id: r for r in annotations.rooms}
    for door in annotations.doors:
        if not set(door.rooms) & room_ids:
            continue
        x, y = door.position[0], door.position[1]
        polygon = np.asarray(by_id[door.rooms[0]].polygon, dtype=float)
        # the door sits on a wall of its first room: vertical when its x is on one of that room's x edges
        vertical_wall = bool(np.isclose(polygon[:, 0], x, atol=0.02).any())
        dx, dy = (0.0, door.width / 2) if vertical_wall else (door.width / 2, 0.0)
        ax.plot([x - dx, x + dx], [y - dy, y + dy], color="white", lw=4, solid_capstyle="butt")
        ax.plot([x - dx, x + dx], [y - dy, y + dy], color="saddlebrown", lw=1.5, ls=":")
    for stairs in annotations.stairs:
        if level not in (stairs.from_level, stairs.to_level):
            continue
        bottom, top = np.asarray(stairs.bottom[:2]), np.asarray(stairs.top[:2])
        axis = (top - bottom) / max(np.linalg.norm(top - bottom), 1e-9)
        side = np.array([-axis[1], axis[0]]) * stairs.width / 2
        for k in range(stairs.num_steps):
            p = bottom + (top - bottom) * k / max(stairs.num_steps - 1, 1)
            ax.plot([p[0] - side[0], p[0] + side[0]], [p[1] - side[1], p[1] + side[1]], color="dimgray", lw=0.6)
        ax.add_patch(FancyArrowPatch(tuple(bottom), tuple(top), arrowstyle="-|>", mutation_scale=12, color="black"))
        ax.text(*(0.5 * (bottom + top)), f"{stairs.id} up", fontsize=6, ha="center", va="bottom")


def plot_topdown(scene: Scene, out_png, trajectory=None, reference_path=None, samples=None, title=None,
                 path=None) -> Path:
    """Top-down map (one panel per floor level) with the agent's trajectory (alias path), the
    reference path and candidate waypoint samples; rows are [x, y], [x, y, z] or poses [x, y, z, yaw]."""
    if trajectory is not None and path is not None:
        raise ValueError("give the trajectory either as trajectory or as path, not both")
    trajectory = _points(trajectory if trajectory is not None else path, "trajectory")
    reference = _points(reference_path, "reference_path")
    samples = _points(samples, "samples")
    annotations = scene.annotations
    levels = list(annotations.levels) if annotations is not None and annotations.levels else [float(scene.mesh.bounds[0, 2])]
    fig, axes = plt.subplots(1, len(levels), figsize=(7 * len(levels), 6), squeeze=False)
    bounds = scene.mesh.bounds
    for level, ax in enumerate(axes[0]):
        if annotations is not None:
            _draw_annotations(ax, annotations, level)
        else:
            zs = [p[:, 2].max() for p in (trajectory, reference) if p is not None]
            cut = (max(zs) if zs else float(bounds[0, 2])) + 1.0
            _draw_mesh_floor(ax, scene, cut)
        if reference is not None:
            _masked_line(ax, reference, _level_mask(reference, levels, level), color="tab:green", lw=2, ls="--",
                         label="reference path")
            ax.plot(*reference[-1, :2], marker="*", ms=14, color="tab:green")
        if trajectory is not None:
            _masked_line(ax, trajectory, _level_mask(trajectory, levels, level), color="tab:red", lw=2,
                         label="trajectory")
            ax.plot(*trajectory[0, :2], marker="o", ms=7, color="tab:red")
        if samples is not None:
            m = _level_mask(samples, levels, level)
            ax.scatter(samples[m, 0], samples[m, 1], s=10, color="tab:purple", alpha=0.7, label="samples")
        ax.set_xlim(bounds[0, 0] - 0.5, bounds[1, 0] + 0.5)
        ax.set_ylim(bounds[0, 1] - 0.5, bounds[1, 1] + 0.5)
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_title(f"level {level} (floor z = {levels[level]:.2f} m)" if len(levels) > 1 else scene.scene_id)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc="upper right", fontsize=7)
    fig.suptitle(title if title is not None else scene.scene_id)
    return save_figure(fig, out_png)


def save_figure(fig, out_png) -> Path:
    """Lay out, write (creating the folder) and close a matplotlib figure; returns the path."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    out_png = Path(out_png)
    out_png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_png, dpi=110)
    plt.close(fig)
    return out_png


def panorama_strip(frame, out_png) -> Path:
    """RGB row above a depth row, views ordered as one panorama: left is counter-clockwise."""
    rgb, depth = np.asarray(frame.rgb), np.asarray(frame.depth)
    if rgb.ndim != 4 or depth.ndim != 3 or rgb.shape[:3] != depth.shape:
        raise ValueError(f"frame needs rgb [V,H,W,3] and depth [V,H,W], got {rgb.shape} and {depth.shape}")
    views = rgb.shape[0]
    # view 0 (straight ahead) in the middle, higher indices (to the left) on the left
    order = [(views // 2 - k) % views for k in range(views)]
    fig, axes = plt.subplots(2, views, figsize=(1.4 * views, 3.2), squeeze=False)
    for col, i in enumerate(order):
        axes[0, col].imshow(rgb[i])
        axes[1, col].imshow(depth[i], cmap="viridis", vmin=0.0, vmax=float(frame.max_depth))
        heading = math.degrees(float(frame.headings[i]))
        heading = heading if heading <= 180.0 else heading - 360.0
        axes[0, col].set_title(f"view {i}: {heading:+.0f}°", fontsize=7)
        for row in (0, 1):
            axes[row, col].axis("off")
    fig.suptitle(f"RGB (top) and depth 0-{frame.max_depth:g} m (bottom)", fontsize=9)
    fig.tight_layout()
    out_png = Path(out_png)
    out_png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_png, dpi=110)
    plt.close(fig)
    return out_png
