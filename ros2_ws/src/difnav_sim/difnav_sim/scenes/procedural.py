"""Seeded procedural indoor scenes in the paper's three categories.

open_area    large rooms, wide openings, few obstacles, central furniture to pass on either side
narrow_space a ~1 m corridor with tight (0.8-0.9 m) doors into cluttered rooms, loops via extra doors
stairs       two floors joined by a straight staircase (riser <= 0.18 m, tread 0.3 m, 1.2 m wide);
             the upper floor is a real slab above part of the lower floor

Everything is built from axis-aligned coloured boxes: per-room half-thickness walls (so each side
of a wall shows its room's colour), floor and ceiling slabs, compound furniture. The layout is a
set of rectangles per level; doors are openings cut into the walls both rooms share.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import trimesh
from scipy import ndimage

from .scene import Door, Room, Scene, SceneAnnotations, SceneObject, Staircase

CATEGORIES = ("open_area", "narrow_space", "stairs")

WALL_THICKNESS = 0.1
HALF_WALL = WALL_THICKNESS / 2
ROOM_HEIGHT = 2.6
SLAB = 0.1  # floor and ceiling slab thickness
LEVEL_HEIGHT = ROOM_HEIGHT + 2 * SLAB  # floor-to-floor
DOOR_HEIGHT = 2.1
MAX_RISER = 0.18
TREAD = 0.3
STAIR_RECT = 1.3  # stairwell strip, wall centre to wall centre: 1.2 m clear
AGENT_CLEARANCE = 0.25  # half the narrowest gap furniture may leave (agent radius 0.15 + margin)

FLOOR_COLOURS = {
    "bedroom": (150, 110, 170),
    "kitchen": (222, 200, 150),
    "bathroom": (165, 210, 228),
    "living room": (150, 100, 60),
    "hallway": (128, 128, 128),
    "office": (85, 130, 100),
    "dining room": (105, 68, 45),
    "storage": (92, 92, 80),
    "stairwell": (175, 160, 135),
}
WALL_COLOURS = {
    "bedroom": (205, 190, 225),
    "kitchen": (238, 232, 195),
    "bathroom": (205, 235, 242),
    "living room": (228, 210, 178),
    "hallway": (212, 212, 204),
    "office": (196, 216, 198),
    "dining room": (232, 198, 186),
    "storage": (180, 178, 168),
    "stairwell": (200, 192, 180),
}
CEILING_COLOUR = (246, 246, 240)
TREAD_COLOUR = (165, 122, 80)
RISER_COLOUR = (110, 82, 55)

# name: (size ranges (along wall, depth, height), main colour, placement)
FURNITURE = {
    "bed": (((1.4, 1.8), (1.9, 2.1), (0.5, 0.5)), (70, 90, 150), "wall"),
    "nightstand": (((0.4, 0.5), (0.4, 0.45), (0.55, 0.55)), (120, 85, 55), "wall"),
    "wardrobe": (((1.0, 1.6), (0.55, 0.6), (2.0, 2.0)), (225, 225, 215), "wall"),
    "desk": (((1.1, 1.4), (0.6, 0.7), (0.75, 0.75)), (160, 120, 80), "wall"),
    "chair": (((0.45, 0.45), (0.45, 0.45), (0.9, 0.9)), (60, 60, 60), "free"),
    "kitchen counter": (((1.6, 2.6), (0.6, 0.6), (0.9, 0.9)), (240, 240, 235), "wall"),
    "stove": (((0.6, 0.6), (0.6, 0.6), (0.9, 0.9)), (40, 40, 45), "wall"),
    "fridge": (((0.7, 0.75), (0.7, 0.7), (1.8, 1.8)), (200, 205, 210), "wall"),
    "kitchen island": (((1.6, 2.2), (0.9, 1.0), (0.9, 0.9)), (95, 60, 40), "centre"),
    "bathtub": (((1.6, 1.7), (0.75, 0.8), (0.55, 0.55)), (250, 250, 250), "wall"),
    "toilet": (((0.4, 0.4), (0.65, 0.65), (0.8, 0.8)), (245, 245, 245), "wall"),
    "sink": (((0.6, 0.8), (0.45, 0.5), (0.85, 0.85)), (230, 230, 225), "wall"),
    "sofa": (((1.8, 2.4), (0.85, 0.95), (0.85, 0.85)), (180, 60, 50), "wall"),
    "armchair": (((0.8, 0.9), (0.8, 0.85), (0.85, 0.85)), (200, 140, 40), "wall"),
    "coffee table": (((1.0, 1.3), (0.6, 0.7), (0.45, 0.45)), (90, 55, 30), "centre"),
    "tv": (((1.2, 1.6), (0.4, 0.45), (1.2, 1.2)), (20, 20, 25), "wall"),
    "shelf": (((0.8, 1.2), (0.3, 0.35), (1.8, 2.0)), (140, 100, 60), "wall"),
    "dining table": (((1.4, 1.8), (0.85, 1.0), (0.75, 0.75)), (130, 80, 45), "centre"),
    "cabinet": (((0.8, 1.2), (0.45, 0.5), (0.9, 1.0)), (170, 150, 120), "wall"),
    "plant": (((0.45, 0.6), (0.45, 0.6), (1.1, 1.4)), (40, 140, 50), "corner"),
    "lamp": (((0.35, 0.35), (0.35, 0.35), (1.6, 1.6)), (240, 220, 120), "corner"),
    "washing machine": (((0.6, 0.6), (0.6, 0.6), (0.85, 0.85)), (235, 235, 240), "wall"),
    "boxes": (((0.5, 0.8), (0.4, 0.6), (0.4, 0.9)), (175, 140, 90), "wall"),
}

# room type -> [(furniture, probability)], in placement order (big things first)
ROOM_FURNITURE = {
    "bedroom": [("bed", 1.0), ("wardrobe", 0.8), ("nightstand", 0.7), ("desk", 0.4), ("plant", 0.4), ("lamp", 0.3)],
    "kitchen": [("kitchen counter", 1.0), ("fridge", 1.0), ("stove", 0.9), ("kitchen island", 0.7), ("plant", 0.3)],
    "bathroom": [("bathtub", 0.8), ("toilet", 1.0), ("sink", 1.0), ("shelf", 0.3)],
    "living room": [("sofa", 1.0), ("tv", 0.9), ("coffee table", 0.9), ("armchair", 0.6), ("shelf", 0.5),
                    ("plant", 0.6), ("lamp", 0.4)],
    "dining room": [("dining table", 1.0), ("cabinet", 0.6), ("shelf", 0.4), ("plant", 0.5)],
    "office": [("desk", 1.0), ("shelf", 0.9), ("cabinet", 0.5), ("plant", 0.5), ("armchair", 0.3)],
    "hallway": [("plant", 0.3)],
    "storage": [("shelf", 0.9), ("washing machine", 0.6), ("boxes", 0.8)],
    "stairwell": [],
}
CLUTTER = ["boxes", "plant", "cabinet", "shelf", "armchair", "lamp", "chair"]


@dataclass
class Rect:
    x0: float
    y0: float
    x1: float
    y1: float

    @property
    def w(self) -> float:
        return self.x1 - self.x0

    @property
    def h(self) -> float:
        return self.y1 - self.y0

    @property
    def area(self) -> float:
        return self.w * self.h

    def contains(self, x: float, y: float) -> bool:
        return self.x0 <= x <= self.x1 and self.y0 <= y <= self.y1

    def overlaps(self, other: "Rect", gap: float = 0.0) -> bool:
        return (
            self.x0 < other.x1 + gap and other.x0 < self.x1 + gap
            and self.y0 < other.y1 + gap and other.y0 < self.y1 + gap
        )

    def inside(self, other: "Rect") -> bool:
        return self.x0 >= other.x0 and self.y0 >= other.y0 and self.x1 <= other.x1 and self.y1 <= other.y1

    def shrunk(self, d: float) -> "Rect":
        return Rect(self.x0 + d, self.y0 + d, self.x1 - d, self.y1 - d)


@dataclass
class Opening:
    edge: str  # "W", "E", "S", "N": the room edge it is cut into
    s0: float  # along the edge (y for W/E, x for S/N)
    s1: float
    z0: float
    z1: float


@dataclass
class RoomPlan:
    id: str
    type: str
    level: int
    rect: Rect
    floor_z: float
    height: float = ROOM_HEIGHT
    openings: list = field(default_factory=list)
    keep_clear: list = field(default_factory=list)  # Rects furniture must leave free (door approaches)
    approaches: list = field(default_factory=list)  # Rects that must stay mutually reachable


class _Builder:
    """Accumulates coloured boxes into one mesh."""

    _template = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
    _up = _template.face_normals[:, 2] > 0.5
    _down = _template.face_normals[:, 2] < -0.5

    def __init__(self):
        self.vertices, self.faces, self.colours = [], [], []
        self._count = 0

    def box(self, lo, hi, side, top=None, bottom=None):
        lo, hi = np.asarray(lo, float), np.asarray(hi, float)
        if np.any(hi - lo <= 1e-6):
            return
        self.vertices.append(self._template.vertices * (hi - lo) + (lo + hi) / 2)
        self.faces.append(self._template.faces + self._count)
        self._count += len(self._template.vertices)
        colours = np.tile(np.array([*side, 255], np.uint8), (12, 1))
        if top is not None:
            colours[self._up, :3] = top
        if bottom is not None:
            colours[self._down, :3] = bottom
        self.colours.append(colours)

    def mesh(self) -> trimesh.Trimesh:
        return trimesh.Trimesh(
            vertices=np.vstack(self.vertices),
            faces=np.vstack(self.faces),
            face_colors=np.vstack(self.colours),
            process=False,
        )


def _jitter(rng, colour, amount=12):
    return tuple(int(np.clip(c + rng.integers(-amount, amount + 1), 0, 255)) for c in colour)


def _round(v: float) -> float:
    return round(float(v), 2)


def _split(rect: Rect, n: int, rng, min_dim: float) -> list:
    """Binary space partition of rect into up to n rooms, none thinner than min_dim."""
    if n <= 1:
        return [rect]
    n_a = n // 2 if rng.random() < 0.5 else n - n // 2
    n_b = n - n_a
    axes = ["x", "y"] if rect.w >= rect.h else ["y", "x"]
    if rng.random() < 0.2:
        axes.reverse()
    for axis in axes:
        length = rect.w if axis == "x" else rect.h
        lo, hi = n_a * min_dim, length - n_b * min_dim
        if hi < lo:
            continue
        target = length * n_a / n + rng.uniform(-0.1, 0.1) * length
        cut = _round(np.clip(target, lo, hi))
        if axis == "x":
            a, b = Rect(rect.x0, rect.y0, rect.x0 + cut, rect.y1), Rect(rect.x0 + cut, rect.y0, rect.x1, rect.y1)
        else:
            a, b = Rect(rect.x0, rect.y0, rect.x1, rect.y0 + cut), Rect(rect.x0, rect.y0 + cut, rect.x1, rect.y1)
        return _split(a, n_a, rng, min_dim) + _split(b, n_b, rng, min_dim)
    # n rooms of min_dim do not fit this way: fewer, larger rooms
    return _split(rect, n - 1, rng, min_dim)


def _shared_edge(a: Rect, b: Rect):
    """(edge of a, fixed coordinate, s0, s1) of the wall a and b share, or None."""
    eps = 1e-6
    if abs(a.x1 - b.x0) < eps or abs(a.x0 - b.x1) < eps:
        s0, s1 = max(a.y0, b.y0), min(a.y1, b.y1)
        if s1 - s0 > eps:
            return ("E", a.x1, s0, s1) if abs(a.x1 - b.x0) < eps else ("W", a.x0, s0, s1)
    if abs(a.y1 - b.y0) < eps or abs(a.y0 - b.y1) < eps:
        s0, s1 = max(a.x0, b.x0), min(a.x1, b.x1)
        if s1 - s0 > eps:
            return ("N", a.y1, s0, s1) if abs(a.y1 - b.y0) < eps else ("S", a.y0, s0, s1)
    return None


OPPOSITE = {"E": "W", "W": "E", "N": "S", "S": "N"}


def _approach(rect: Rect, edge: str, s0: float, s1: float, depth: float) -> Rect:
    """The strip inside rect in front of an opening [s0, s1] on edge, depth metres deep."""
    if edge == "W":
        return Rect(rect.x0, s0, rect.x0 + depth, s1)
    if edge == "E":
        return Rect(rect.x1 - depth, s0, rect.x1, s1)
    if edge == "S":
        return Rect(s0, rect.y0, s1, rect.y0 + depth)
    return Rect(s0, rect.y1 - depth, s1, rect.y1)


class _Layout:
    """Rooms and doors of one scene before meshing."""

    def __init__(self, rng, category: str):
        self.rng = rng
        self.category = category
        self.rooms: list[RoomPlan] = []
        self.doors: list[Door] = []
        self.stairs: list[Staircase] = []
        self.levels = [0.0]
        self._door_spans: dict = {}

    def add_room(self, type_: str, level: int, rect: Rect, floor_z: float, height: float = ROOM_HEIGHT) -> RoomPlan:
        room = RoomPlan(f"room_{len(self.rooms)}", str(type_), level, rect, floor_z, height)
        self.rooms.append(room)
        return room

    def adjacent_pairs(self, rooms, min_overlap: float):
        pairs = []
        for i, a in enumerate(rooms):
            for b in rooms[i + 1:]:
                shared = _shared_edge(a.rect, b.rect)
                if shared is not None and shared[3] - shared[2] >= min_overlap:
                    pairs.append((a, b, shared))
        return pairs

    def add_door(self, a: RoomPlan, b: RoomPlan, width_range, s_range=None, full_opening=False) -> bool:
        """Cut an opening in the wall a and b share; False when it does not fit there."""
        shared = _shared_edge(a.rect, b.rect)
        if shared is None:
            return False
        edge, fixed, s0, s1 = shared
        if s_range is not None:
            s0, s1 = max(s0, s_range[0]), min(s1, s_range[1])
        margin = 0.3
        room_for = s1 - s0 - 2 * margin
        if full_opening:
            width = room_for
        else:
            width = min(self.rng.uniform(*width_range), room_for)
        if width < width_range[0] - 1e-9:
            return False
        spans = self._door_spans.setdefault(frozenset((a.id, b.id)), [])
        for _ in range(20):
            start = s0 + margin + self.rng.uniform(0.0, max(room_for - width, 0.0))
            if all(start + width + 0.5 < u0 or start > u1 + 0.5 for u0, u1 in spans):
                break
        else:
            return False
        start, width = _round(start), _round(width)
        spans.append((start, start + width))
        z0 = a.floor_z
        for room, room_edge in ((a, edge), (b, OPPOSITE[edge])):
            room.openings.append(Opening(room_edge, start, start + width, z0, z0 + DOOR_HEIGHT))
            depth = min(1.0, 0.45 * (room.rect.w if room_edge in "WE" else room.rect.h))
            clear = _approach(room.rect, room_edge, start - 0.2, start + width + 0.2, depth)
            room.keep_clear.append(clear)
            room.approaches.append(_approach(room.rect, room_edge, start, start + width, 0.7))
        centre = start + width / 2
        position = [fixed, centre, z0] if edge in "WE" else [centre, fixed, z0]
        self.doors.append(Door(f"door_{len(self.doors)}", [a.id, b.id], [_round(p) for p in position], width))
        return True

    def connect(self, rooms, width_range, loop_probability: float, full_probability: float = 0.0):
        """Doors along a random spanning tree of the adjacency graph, plus extra doors making loops."""
        pairs = self.adjacent_pairs(rooms, min_overlap=width_range[0] + 0.6)
        order = self.rng.permutation(len(pairs))
        parent = {r.id: r.id for r in rooms}

        def find(k):
            while parent[k] != k:
                parent[k] = parent[parent[k]]
                k = parent[k]
            return k

        extra = []
        for i in order:
            a, b, _ = pairs[i]
            full = self.rng.random() < full_probability
            if find(a.id) != find(b.id):
                if self.add_door(a, b, width_range, full_opening=full) or self.add_door(a, b, width_range):
                    parent[find(a.id)] = find(b.id)
            else:
                extra.append((a, b, full))
        for a, b, full in extra:
            if self.rng.random() < loop_probability:
                self.add_door(a, b, width_range, full_opening=full)


def _layout_open_area(rng) -> _Layout:
    layout = _Layout(rng, "open_area")
    length, depth = _round(rng.uniform(12.0, 18.0)), _round(rng.uniform(9.0, 14.0))
    rects = _split(Rect(0.0, 0.0, length, depth), int(rng.integers(3, 6)), rng, min_dim=4.0)
    rects.sort(key=lambda r: -r.area)
    types = ["living room", "kitchen", "dining room"] + list(rng.permutation(["bedroom", "office"]))
    if len(rects) >= 5:
        types[4] = "bathroom"
    for rect, type_ in zip(rects, types):
        layout.add_room(type_, 0, rect, 0.0)
    layout.connect(layout.rooms, (1.4, 2.6), loop_probability=0.7, full_probability=0.35)
    return layout


def _strip(x0: float, x1: float, y0: float, y1: float, count: int, rng, min_width: float) -> list:
    weights = rng.dirichlet(np.full(count, 3.0))
    widths = min_width + (x1 - x0 - count * min_width) * weights
    cuts = x0 + np.concatenate([[0.0], np.cumsum(widths)])
    cuts = [_round(c) for c in cuts[:-1]] + [x1]
    return [Rect(cuts[i], y0, cuts[i + 1], y1) for i in range(count)]


def _layout_narrow_space(rng) -> _Layout:
    layout = _Layout(rng, "narrow_space")
    length, depth = _round(rng.uniform(10.0, 16.0)), _round(rng.uniform(8.0, 10.0))
    corridor_rect = 1.0 + WALL_THICKNESS  # 1.0 m clear between the two half walls
    y_c = _round(rng.uniform(3.0, depth - corridor_rect - 3.0))
    corridor = layout.add_room("hallway", 0, Rect(0.0, y_c, length, y_c + corridor_rect), 0.0)
    per_side = [max(1, min(4, int(length // rng.uniform(3.0, 4.2)))) for _ in range(2)]
    while sum(per_side) > 7:
        per_side[int(np.argmax(per_side))] -= 1
    rects = _strip(0.0, length, 0.0, y_c, per_side[0], rng, 2.6)
    rects += _strip(0.0, length, y_c + corridor_rect, depth, per_side[1], rng, 2.6)
    types = ["kitchen", "living room", "bathroom", "bedroom"] + list(
        rng.choice(["bedroom", "office", "storage", "dining room", "bathroom"], size=3, replace=False)
    )
    order = sorted(range(len(rects)), key=lambda i: -rects[i].area)
    side_rooms = [None] * len(rects)
    for type_, i in zip(types, order):
        side_rooms[i] = (rects[i], type_)
    rooms = [layout.add_room(type_, 0, rect, 0.0) for rect, type_ in side_rooms]
    tight = (0.8, 0.9)
    loops = 0
    for room in rooms:
        layout.add_door(room, corridor, tight, s_range=(room.rect.x0, room.rect.x0 + room.rect.w / 2 + 0.5)
                        if room.rect.w >= 3.4 else None)
        if room.rect.w >= 3.4 and rng.random() < 0.5:
            loops += layout.add_door(room, corridor, tight, s_range=(room.rect.x1 - room.rect.w / 2 + 0.5, room.rect.x1))
    for a, b, _ in layout.adjacent_pairs(rooms, min_overlap=1.5):
        if rng.random() < 0.35:
            loops += layout.add_door(a, b, tight)
    if loops == 0:
        # at least one loop: a second corridor door into the widest room
        widest = max(rooms, key=lambda r: r.rect.w)
        layout.add_door(widest, corridor, tight, s_range=(widest.rect.x1 - widest.rect.w / 2 + 0.5, widest.rect.x1))
    return layout


def _layout_stairs(rng) -> _Layout:
    layout = _Layout(rng, "stairs")
    num_risers = math.ceil(LEVEL_HEIGHT / MAX_RISER - 1e-9)
    riser = LEVEL_HEIGHT / num_risers
    run = (num_risers - 1) * TREAD  # the last riser steps onto the upper slab
    upper_length = _round(rng.uniform(6.0, 8.5))
    length = _round(min(19.5, upper_length + run + rng.uniform(1.7, 4.5)))
    depth = _round(rng.uniform(8.0, 11.0))
    upper_z = LEVEL_HEIGHT
    layout.levels = [0.0, upper_z]

    lower_rects = _split(Rect(0.0, STAIR_RECT, length, depth), 3, rng, min_dim=3.5)
    lower_rects.sort(key=lambda r: -r.area)
    lower = [layout.add_room(t, 0, r, 0.0) for r, t in zip(lower_rects, ["living room", "kitchen", "dining room"])]
    storage = layout.add_room("storage", 0, Rect(0.0, 0.0, upper_length, STAIR_RECT), 0.0)
    stairwell = layout.add_room("stairwell", 0, Rect(upper_length, 0.0, length, STAIR_RECT), 0.0,
                                height=upper_z + ROOM_HEIGHT)
    upper_rects = _split(Rect(0.0, 0.0, upper_length, depth), int(rng.integers(2, 4)), rng, min_dim=3.0)
    upper_types = ["bedroom"] + list(rng.permutation(["bathroom", "office", "bedroom"]))
    upper = [layout.add_room(t, 1, r, upper_z) for r, t in zip(upper_rects, upper_types)]

    layout.connect(lower, (0.85, 1.2), loop_probability=0.6)
    landing = (upper_length + run + 0.1, length)
    for room in lower:
        if layout.add_door(stairwell, room, (0.9, 1.1), s_range=landing):
            break
    for room in lower:
        if layout.add_door(storage, room, (0.8, 0.9)):
            break
    layout.connect(upper, (0.85, 1.2), loop_probability=0.6)

    # stair top: the stairwell's west wall is open over the whole stair width onto the upper floor
    top_room = next(r for r in upper if r.rect.contains(upper_length - 0.1, STAIR_RECT / 2))
    s0, s1 = HALF_WALL, STAIR_RECT - HALF_WALL
    stairwell.openings.append(Opening("W", s0, s1, upper_z, upper_z + DOOR_HEIGHT))
    top_room.openings.append(Opening("E", s0, s1, upper_z, upper_z + DOOR_HEIGHT))
    top_room.keep_clear.append(Rect(upper_length - 1.5, 0.0, upper_length, STAIR_RECT + 0.3))
    top_room.approaches.append(Rect(upper_length - 0.7, s0, upper_length, s1))
    width = _round(s1 - s0)
    layout.doors.append(Door(f"door_{len(layout.doors)}", [stairwell.id, top_room.id],
                             [upper_length, STAIR_RECT / 2, upper_z], width))
    layout.stairs.append(Staircase(
        "stairs_0", 0, 1,
        bottom=[_round(upper_length + run), STAIR_RECT / 2, 0.0],
        top=[upper_length, STAIR_RECT / 2, _round(upper_z)],
        width=width, riser=_round(riser * 1000) / 1000, tread=TREAD, num_steps=num_risers,
    ))
    stairwell.keep_clear.append(stairwell.rect)
    return layout


def _wall_pieces(room: RoomPlan, edge: str):
    """Solid (lo, hi) boxes of the room's half-thickness wall on one edge, openings cut out."""
    r = room.rect
    z_lo, z_hi = room.floor_z, room.floor_z + room.height
    s_lo, s_hi = (r.y0, r.y1) if edge in "WE" else (r.x0, r.x1)
    openings = [o for o in room.openings if o.edge == edge]
    cuts = sorted({s_lo, s_hi, *[min(max(v, s_lo), s_hi) for o in openings for v in (o.s0, o.s1)]})
    pieces = []
    for a, b in zip(cuts[:-1], cuts[1:]):
        if b - a < 1e-6:
            continue
        holes = sorted((o.z0, o.z1) for o in openings if o.s0 <= a + 1e-9 and o.s1 >= b - 1e-9)
        z = z_lo
        solid = []
        for h0, h1 in holes:
            if h0 > z:
                solid.append((z, min(h0, z_hi)))
            z = max(z, h1)
        if z < z_hi:
            solid.append((z, z_hi))
        for z0, z1 in solid:
            if edge == "W":
                pieces.append(((r.x0, a, z0), (r.x0 + HALF_WALL, b, z1)))
            elif edge == "E":
                pieces.append(((r.x1 - HALF_WALL, a, z0), (r.x1, b, z1)))
            elif edge == "S":
                pieces.append(((a, r.y0, z0), (b, r.y0 + HALF_WALL, z1)))
            else:
                pieces.append(((a, r.y1 - HALF_WALL, z0), (b, r.y1, z1)))
    return pieces


def _furniture_boxes(kind: str, size, colour, rng):
    """Boxes (lo, hi, colour) of a piece in its own frame: x along the wall, +y away from it, z up from 0."""
    sx, sy, sz = size
    hx, hy = sx / 2, sy / 2
    dark = tuple(int(c * 0.6) for c in colour)
    white = (235, 235, 230)
    if kind == "bed":
        return [((-hx, -hy, 0), (hx, hy, 0.3), (120, 90, 60)),
                ((-hx, -hy + 0.08, 0.3), (hx, hy, sz), colour),
                ((-hx, -hy, 0), (hx, -hy + 0.08, 1.0), (120, 90, 60)),
                ((-hx + 0.1, -hy + 0.1, sz), (hx - 0.1, -hy + 0.55, sz + 0.12), white)]
    if kind in ("sofa", "armchair"):
        arm = 0.16
        return [((-hx, -hy, 0), (hx, hy, 0.42), colour),
                ((-hx, -hy, 0.42), (hx, -hy + 0.22, sz), dark),
                ((-hx, -hy, 0.42), (-hx + arm, hy, 0.62), dark),
                ((hx - arm, -hy, 0.42), (hx, hy, 0.62), dark)]
    if kind in ("desk", "dining table", "coffee table"):
        leg = 0.06
        boxes = [((-hx, -hy, sz - 0.04), (hx, hy, sz), colour)]
        for lx in (-hx, hx - leg):
            for ly in (-hy, hy - leg):
                boxes.append(((lx, ly, 0), (lx + leg, ly + leg, sz - 0.04), dark))
        return boxes
    if kind == "chair":
        leg = 0.04
        boxes = [((-hx, -hy, 0.42), (hx, hy, 0.47), colour), ((-hx, -hy, 0.47), (hx, -hy + 0.05, sz), colour)]
        for lx in (-hx, hx - leg):
            for ly in (-hy, hy - leg):
                boxes.append(((lx, ly, 0), (lx + leg, ly + leg, 0.42), dark))
        return boxes
    if kind == "tv":
        return [((-hx, -hy, 0), (hx, hy, 0.5), (90, 60, 40)),
                ((-hx + 0.05, -0.03, 0.5), (hx - 0.05, 0.03, sz), colour)]
    if kind == "plant":
        return [((-0.17, -0.17, 0), (0.17, 0.17, 0.35), (180, 90, 50)),
                ((-hx, -hy, 0.35), (hx, hy, sz), colour)]
    if kind == "lamp":
        return [((-0.05, -0.05, 0), (0.05, 0.05, sz - 0.35), (60, 60, 60)),
                ((-hx, -hy, sz - 0.35), (hx, hy, sz), colour)]
    if kind == "toilet":
        return [((-hx, -hy + 0.2, 0), (hx, hy, 0.42), colour), ((-hx, -hy, 0), (hx, -hy + 0.2, sz), colour)]
    if kind == "kitchen counter":
        return [((-hx, -hy, 0), (hx, hy, sz - 0.04), colour), ((-hx, -hy, sz - 0.04), (hx, hy, sz), (70, 70, 75))]
    if kind == "shelf":
        boxes = [((-hx, -hy, 0), (hx, hy, sz), colour)]
        for k, z in enumerate(np.arange(0.35, sz - 0.2, 0.4)):
            books = tuple(int(v) for v in rng.integers(40, 220, 3))
            boxes.append(((-hx + 0.05, hy, z), (hx - 0.05, hy + 0.01, z + 0.25), books))
        return boxes
    return [((-hx, -hy, 0), (hx, hy, sz), colour)]


def _rotate_box(lo, hi, quarter_turns: int):
    """A local box turned by quarter_turns * 90 deg about z (stays axis-aligned)."""
    corners = np.array([[lo[0], lo[1]], [hi[0], hi[1]]])
    for _ in range(quarter_turns % 4):
        corners = np.stack([-corners[:, 1], corners[:, 0]], axis=1)
    return (corners[:, 0].min(), corners[:, 1].min(), lo[2]), (corners[:, 0].max(), corners[:, 1].max(), hi[2])


class _Furnisher:
    """Places furniture in one room: by room type, off door approaches, keeping every door reachable."""

    def __init__(self, room: RoomPlan, rng, gap: float, centre_clearance: float):
        self.room = room
        self.rng = rng
        self.gap = gap
        self.centre_clearance = centre_clearance
        self.inner = room.rect.shrunk(HALF_WALL)
        self.footprints: list[Rect] = []
        self.placed: list = []  # (kind, centre xy, size, quarter_turns, footprint)
        cell = 0.1
        self.cell = cell
        self.nx = max(1, int(round(self.inner.w / cell)))
        self.ny = max(1, int(round(self.inner.h / cell)))
        xs = self.inner.x0 + (np.arange(self.nx) + 0.5) * self.inner.w / self.nx
        ys = self.inner.y0 + (np.arange(self.ny) + 0.5) * self.inner.h / self.ny
        self.gx, self.gy = np.meshgrid(xs, ys, indexing="ij")
        wall_distance = np.minimum.reduce([self.gx - self.inner.x0, self.inner.x1 - self.gx,
                                           self.gy - self.inner.y0, self.inner.y1 - self.gy])
        self.free = wall_distance >= AGENT_CLEARANCE - 0.05
        self.seeds = [self._mask(a) & self.free for a in room.approaches]

    def _mask(self, rect: Rect, pad: float = 0.0):
        return ((self.gx >= rect.x0 - pad) & (self.gx <= rect.x1 + pad)
                & (self.gy >= rect.y0 - pad) & (self.gy <= rect.y1 + pad))

    def _connected(self, free) -> bool:
        seeds = [s & free for s in self.seeds]
        if len(seeds) == 0:
            return True
        if any(not s.any() for s in seeds):
            return False
        labels, _ = ndimage.label(free)
        first = np.unique(labels[seeds[0]])
        return all(np.intersect1d(first, np.unique(labels[s])).size > 0 for s in seeds[1:])

    def _fits(self, footprint: Rect) -> bool:
        if not footprint.inside(self.inner):
            return False
        if any(footprint.overlaps(k) for k in self.room.keep_clear):
            return False
        return not any(footprint.overlaps(f, self.gap) for f in self.footprints)

    def _commit(self, kind, centre, size, turns, footprint) -> bool:
        free = self.free & ~self._mask(footprint, AGENT_CLEARANCE)
        if not self._connected(free):
            return False
        self.free = free
        self.footprints.append(footprint)
        self.placed.append((kind, centre, size, turns, footprint))
        return True

    @staticmethod
    def _footprint(centre, size, turns) -> Rect:
        sx, sy = (size[0], size[1]) if turns % 2 == 0 else (size[1], size[0])
        return Rect(centre[0] - sx / 2, centre[1] - sy / 2, centre[0] + sx / 2, centre[1] + sy / 2)

    def _sample_size(self, kind):
        ranges = FURNITURE[kind][0]
        return [_round(self.rng.uniform(lo, hi)) for lo, hi in ranges]

    def place(self, kind: str) -> bool:
        placement = FURNITURE[kind][2]
        size = self._sample_size(kind)
        inner = self.inner
        for _ in range(25):
            if placement == "centre":
                turns = int(self.rng.integers(0, 2))
                fp0 = self._footprint((0, 0), size, turns)
                margin = self.centre_clearance
                lo_x, hi_x = inner.x0 + margin - fp0.x0, inner.x1 - margin - fp0.x1
                lo_y, hi_y = inner.y0 + margin - fp0.y0, inner.y1 - margin - fp0.y1
                if hi_x < lo_x or hi_y < lo_y:
                    return False
                mid = np.array([(lo_x + hi_x) / 2, (lo_y + hi_y) / 2])
                spread = np.array([(hi_x - lo_x) / 2, (hi_y - lo_y) / 2]) * 0.5
                centre = mid + self.rng.uniform(-1, 1, 2) * spread
                fp = self._footprint(centre, size, turns)
                clear = Rect(fp.x0 - margin, fp.y0 - margin, fp.x1 + margin, fp.y1 + margin)
                if any(clear.overlaps(f) for f in self.footprints) or not self._fits(fp):
                    continue
            else:
                # against a wall: turns chosen so the object's +y points into the room
                edge = ["S", "E", "N", "W"][int(self.rng.integers(0, 4))]
                turns = {"S": 0, "E": 1, "N": 2, "W": 3}[edge]
                sx, sy = size[0], size[1]
                along_lo, along_hi = (inner.x0, inner.x1) if edge in "SN" else (inner.y0, inner.y1)
                if placement == "corner":
                    s = along_lo + sx / 2 + 0.02 if self.rng.random() < 0.5 else along_hi - sx / 2 - 0.02
                else:
                    s = self.rng.uniform(along_lo + sx / 2, along_hi - sx / 2) if along_hi - along_lo > sx else None
                if s is None:
                    continue
                off = sy / 2 + 0.02
                centre = {"S": (s, inner.y0 + off), "N": (s, inner.y1 - off),
                          "W": (inner.x0 + off, s), "E": (inner.x1 - off, s)}[edge]
                fp = self._footprint(centre, size, turns)
                if not self._fits(fp):
                    continue
            if self._commit(kind, tuple(centre), size, turns, fp):
                if kind == "dining table":
                    self._chairs_around(fp)
                elif kind == "desk":
                    self._chair_at_desk(centre, size, turns)
                return True
        return False

    def _chairs_around(self, table: Rect):
        chair = FURNITURE["chair"][0]
        size = [chair[0][0], chair[1][0], chair[2][0]]
        long_x = table.w >= table.h
        n_side = 2 if max(table.w, table.h) >= 1.4 else 1
        for side in (0, 1):
            for k in range(n_side):
                t = (k + 0.5) / n_side
                if long_x:
                    x = table.x0 + t * table.w
                    centre, turns = ((x, table.y0 - 0.2), 0) if side == 0 else ((x, table.y1 + 0.2), 2)
                else:
                    y = table.y0 + t * table.h
                    centre, turns = ((table.x0 - 0.2, y), 3) if side == 0 else ((table.x1 + 0.2, y), 1)
                fp = self._footprint(centre, size, turns)
                others = [f for f in self.footprints if f is not table]
                if (fp.inside(self.inner) and not any(fp.overlaps(k) for k in self.room.keep_clear)
                        and not any(fp.overlaps(f, self.gap) for f in others)):
                    self._commit("chair", centre, size, turns, fp)

    def _chair_at_desk(self, centre, size, turns):
        chair = FURNITURE["chair"][0]
        csize = [chair[0][0], chair[1][0], chair[2][0]]
        forward = np.array([[0, 1], [-1, 0], [0, -1], [1, 0]][turns % 4], dtype=float)
        c = np.asarray(centre) + forward * (size[1] / 2 + 0.15)
        fp = self._footprint(c, csize, turns + 2)
        if self._fits(fp):
            self._commit("chair", tuple(c), csize, turns + 2, fp)


def _furnish(layout: _Layout, builder: _Builder, rng) -> list:
    category = layout.category
    gap = {"open_area": 0.3, "narrow_space": 0.05, "stairs": 0.15}[category]
    centre_clearance = {"open_area": 1.0, "narrow_space": 0.7, "stairs": 0.9}[category]
    keep = {"open_area": 0.75, "narrow_space": 1.0, "stairs": 0.9}[category]
    objects = []
    for room in layout.rooms:
        if room.type == "stairwell" or (category == "narrow_space" and room.type == "hallway"):
            continue
        furnisher = _Furnisher(room, rng, gap, centre_clearance)
        wanted = ROOM_FURNITURE[room.type]
        if category == "open_area":
            # few obstacles, but one central piece per big room to pass on either side
            wanted = [(k, p) for k, p in wanted if FURNITURE[k][2] == "centre" or (p >= 0.9 and rng.random() < keep)]
            centre_piece = {"living room": "coffee table", "kitchen": "kitchen island"}.get(room.type)
            if centre_piece is not None:
                wanted = [(k, 1.0 if k == centre_piece else p) for k, p in wanted]
        for kind, probability in wanted:
            if rng.random() < probability * (1.0 if FURNITURE[kind][2] == "centre" else keep):
                furnisher.place(kind)
        if category == "narrow_space":
            for _ in range(int(rng.integers(2, 5))):
                furnisher.place(str(rng.choice(CLUTTER)))
        for kind, centre, size, turns, fp in furnisher.placed:
            colour = _jitter(rng, FURNITURE[kind][1], 15)
            origin = np.array([centre[0], centre[1], room.floor_z])
            top = room.floor_z
            for lo, hi, c in _furniture_boxes(kind, size, colour, rng):
                wlo, whi = _rotate_box(lo, hi, turns)
                builder.box(np.asarray(wlo) + origin, np.asarray(whi) + origin, c)
                top = max(top, room.floor_z + hi[2])
            height = top - room.floor_z
            objects.append(SceneObject(
                id=f"obj_{len(objects)}", type=kind, colour=list(colour), room=room.id,
                position=[_round(centre[0]), _round(centre[1]), _round(room.floor_z + height / 2)],
                size=[_round(size[0]), _round(size[1]), _round(height)],
                yaw=_round((turns % 4) * math.pi / 2),
            ))
    return objects


def _mesh_rooms(layout: _Layout, builder: _Builder, rng):
    wall_colours = {t: _jitter(rng, c, 10) for t, c in WALL_COLOURS.items()}
    for room in layout.rooms:
        r = room.rect
        floor = FLOOR_COLOURS[room.type]
        wall = wall_colours[room.type]
        builder.box((r.x0, r.y0, room.floor_z - SLAB), (r.x1, r.y1, room.floor_z), CEILING_COLOUR, top=floor)
        ceiling_z = room.floor_z + room.height
        builder.box((r.x0, r.y0, ceiling_z), (r.x1, r.y1, ceiling_z + SLAB), CEILING_COLOUR, bottom=CEILING_COLOUR)
        for edge in "WESN":
            for lo, hi in _wall_pieces(room, edge):
                builder.box(lo, hi, wall, top=wall, bottom=wall)
    for stairs in layout.stairs:
        top_x, bottom_x = stairs.top[0], stairs.bottom[0]
        direction = 1.0 if bottom_x > top_x else -1.0
        y0, y1 = stairs.top[1] - stairs.width / 2, stairs.top[1] + stairs.width / 2
        for k in range(1, stairs.num_steps):
            # step k (height k * riser) counted from the bottom; the top riser meets the slab
            near = top_x + direction * (stairs.num_steps - 1 - k) * stairs.tread
            far = near + direction * stairs.tread
            x_lo, x_hi = min(near, far), max(near, far)
            builder.box((x_lo, y0, stairs.bottom[2]), (x_hi, y1, stairs.bottom[2] + k * (stairs.top[2] - stairs.bottom[2]) / stairs.num_steps),
                        RISER_COLOUR, top=TREAD_COLOUR)


def generate_scene(category: str, seed: int) -> Scene:
    """A new indoor scene of the category; the same (category, seed) always gives the same scene."""
    if category not in CATEGORIES:
        raise ValueError(f"category must be one of {CATEGORIES}, got {category!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    rng = np.random.default_rng([int(seed), CATEGORIES.index(category)])
    layout = {"open_area": _layout_open_area, "narrow_space": _layout_narrow_space, "stairs": _layout_stairs}[category](rng)
    builder = _Builder()
    _mesh_rooms(layout, builder, rng)
    objects = _furnish(layout, builder, rng)
    scene_id = f"{category}_{int(seed):04d}"
    rooms = [
        Room(id=r.id, type=r.type, level=r.level, floor_z=_round(r.floor_z), height=_round(r.height),
             polygon=[[r.rect.x0, r.rect.y0], [r.rect.x1, r.rect.y0], [r.rect.x1, r.rect.y1], [r.rect.x0, r.rect.y1]])
        for r in layout.rooms
    ]
    annotations = SceneAnnotations(
        scene_id=scene_id, category=category, rooms=rooms, objects=objects,
        doors=layout.doors, stairs=layout.stairs, levels=[_round(h) for h in layout.levels],
    )
    return Scene(scene_id=scene_id, mesh=builder.mesh(), annotations=annotations, path=None)
