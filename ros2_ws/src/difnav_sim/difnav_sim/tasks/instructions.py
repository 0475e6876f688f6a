"""R2R-style English instructions generated from a route and the scene's annotations.

A route (points about 0.25 m apart, z up) is first described as ordered events: the room left at
the start, turns (heading change at the corners of the simplified route), stairs (z change),
rooms entered (annotations.room_at along the route), landmarks passed (objects near the route, on
the left or right from the sign of the cross product of heading and offset) and the place to
stop (an object, a doorway or a room at the goal). The events are then realised with varied
phrasing, synonyms and sentence structures: three instructions of a route use three different
styles (step by step, room by room, brief) so they differ as R2R's three annotators do.
"""
from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
from shapely.geometry import LineString

from .landmarks import goal_landmark

COLOUR_NAMES = {
    "white": (235, 235, 235), "black": (25, 25, 25), "grey": (128, 128, 128),
    "red": (200, 30, 30), "green": (40, 150, 50), "blue": (40, 70, 200), "yellow": (230, 210, 40),
    "orange": (235, 130, 30), "brown": (120, 75, 40), "purple": (120, 50, 150), "pink": (235, 140, 170),
    "beige": (220, 200, 160), "dark green": (20, 80, 30), "light blue": (150, 190, 235),
}


def colour_name(colour) -> str:
    """A colour word for a name string, or the nearest named colour of [r, g, b] (0-255 or 0-1)."""
    if colour is None:
        return ""
    if isinstance(colour, str):
        return colour.strip().lower()
    rgb = np.asarray(colour, dtype=np.float64).ravel()[:3]
    if rgb.size < 3:
        return ""
    if rgb.max() <= 1.0:
        rgb = rgb * 255.0
    names = list(COLOUR_NAMES)
    palette = np.array([COLOUR_NAMES[n] for n in names], dtype=np.float64)
    return names[int(np.argmin(np.linalg.norm(palette - rgb, axis=1)))]


def _words(identifier: str) -> str:
    return str(identifier).replace("_", " ").strip().lower()


# room types that read badly after "the" on their own
ROOM_NAMES = {"storage": "storage room", "laundry": "laundry room", "dining": "dining room",
              "living": "living room", "utility": "utility room"}


def _room_name(room_type: str) -> str:
    name = _words(room_type)
    return ROOM_NAMES.get(name, name)


@dataclass
class RouteEvent:
    """One thing that happens along the route, at route index `index`."""

    kind: str  # start, turn, stairs, enter, landmark, straight, stop
    index: int
    direction: str = ""  # turn: left/right/around; stairs: up/down; landmark: left/right/""
    angle: float = 0.0  # turn: signed heading change [rad]
    room: str = ""  # the room involved (enter, start, stop) as words
    landmark: str = ""  # "red sofa"
    distance: float = 0.0  # straight: metres walked; stairs: height change
    target: str = ""  # stop: object, door or room
    end: int = -1  # stairs: route index of the top (or bottom) of the flight


@dataclass
class RouteDescription:
    events: list[RouteEvent] = field(default_factory=list)
    rooms: list[str] = field(default_factory=list)  # rooms visited in order

    def of_kind(self, kind: str) -> list[RouteEvent]:
        return [e for e in self.events if e.kind == kind]


def _route(route) -> np.ndarray:
    points = np.asarray(route, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3 or len(points) < 2:
        raise ValueError(f"route must be an [M, 3] array with M >= 2, got shape {points.shape}")
    if not np.all(np.isfinite(points)):
        raise ValueError("route contains NaN or infinite coordinates")
    return points


def _arc_length(points: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])


def _heading_at(points: np.ndarray, i: int, reach: int = 3) -> np.ndarray:
    a = points[max(i - reach, 0), :2]
    b = points[min(i + reach, len(points) - 1), :2]
    d = b - a
    n = np.linalg.norm(d)
    return d / n if n > 1e-9 else np.array([1.0, 0.0])


class RouteDescriber:
    """Turns a route and annotations into RouteEvents (no wording)."""

    def __init__(self, turn_threshold_deg: float = 40.0, simplify_tolerance: float = 0.35,
                 landmark_radius: float = 1.2, stop_radius: float = 1.5, stairs_min_rise: float = 0.5):
        self.turn_threshold = math.radians(turn_threshold_deg)
        self.simplify_tolerance = simplify_tolerance
        self.landmark_radius = landmark_radius
        self.stop_radius = stop_radius
        self.stairs_min_rise = stairs_min_rise

    def describe(self, route, annotations=None, start_yaw: float | None = None) -> RouteDescription:
        points = _route(route)
        arc = _arc_length(points)
        stairs = self._stairs(points)
        room_track = self._room_track(points, annotations)
        events: list[RouteEvent] = []
        start_room = room_track[0] if room_track else ""
        events.append(RouteEvent("start", 0, room=start_room))
        if start_yaw is not None:
            events.extend(self._initial_turn(points, start_yaw))
        events.extend(e for e in self._turns(points) if not any(a <= e.index <= b for a, b, _ in stairs))
        for a, b, rise in stairs:
            events.append(RouteEvent("stairs", a, direction="up" if rise > 0 else "down", distance=abs(rise),
                                     end=b))
        rooms = [start_room] if start_room else []
        if room_track:
            previous = start_room
            for i, name in enumerate(room_track):
                if name and name != previous:
                    events.append(RouteEvent("enter", i, room=name))
                    rooms.append(name)
                    previous = name
        stop = self._stop(points, annotations, room_track)
        used = {stop.landmark} if stop.landmark else set()
        events.extend(self._landmarks(points, annotations, used))
        # an initial turn on the spot comes before leaving the start room
        events.sort(key=lambda e: (e.index, ["turn", "start", "stairs", "enter", "landmark"].index(e.kind)))
        events = self._straights(events, arc)
        events.append(stop)
        return RouteDescription(events, rooms)

    def _initial_turn(self, points, start_yaw) -> list[RouteEvent]:
        d = _heading_at(points, 0, reach=4)
        change = math.remainder(math.atan2(d[1], d[0]) - float(start_yaw), 2 * math.pi)
        if abs(change) > math.radians(135):
            return [RouteEvent("turn", 0, direction="around", angle=change)]
        if abs(change) > math.radians(50):
            return [RouteEvent("turn", 0, direction="left" if change > 0 else "right", angle=change)]
        return []

    def _turns(self, points: np.ndarray) -> list[RouteEvent]:
        line = LineString(points[:, :2])
        corners = np.asarray(line.simplify(self.simplify_tolerance, preserve_topology=False).coords)
        if len(corners) < 3:
            return []
        # each corner of the simplified line is one of the route's points
        indices = [int(np.argmin(np.linalg.norm(points[:, :2] - c, axis=1))) for c in corners]
        events = []
        for k in range(1, len(corners) - 1):
            incoming = corners[k] - corners[k - 1]
            outgoing = corners[k + 1] - corners[k]
            change = math.remainder(math.atan2(outgoing[1], outgoing[0]) - math.atan2(incoming[1], incoming[0]),
                                    2 * math.pi)
            if abs(change) < self.turn_threshold or indices[k] >= len(points) - 2:
                continue
            # along a route even a hairpin (round a wall end) is a sharp left or right, not "around"
            events.append(RouteEvent("turn", indices[k], direction="left" if change > 0 else "right",
                                     angle=change))
        return events

    def _stairs(self, points: np.ndarray) -> list[tuple[int, int, float]]:
        """(first index, last index, rise) of each run of consecutive z changes."""
        dz = np.diff(points[:, 2])
        moving = np.abs(dz) > 0.02
        runs, i = [], 0
        while i < len(dz):
            if not moving[i]:
                i += 1
                continue
            j = i
            # a short flat landing (up to 1 m) between flights belongs to the same staircase
            while j + 1 < len(dz) and (moving[j + 1] or np.any(moving[j + 1:j + 5])):
                j += 1
            rise = float(points[j + 1, 2] - points[i, 2])
            if abs(rise) >= self.stairs_min_rise:
                runs.append((i, j + 1, rise))
            i = j + 1
        return runs

    def _room_track(self, points, annotations) -> list[str]:
        """Room name at each point; doorways (no room) take the previous room; visits under 0.5 m dropped."""
        if annotations is None or not getattr(annotations, "rooms", None):
            return []
        raw = []
        for p in points:
            room = annotations.room_at(p)
            raw.append(_room_name(room.type) if room is not None else "")
        filled, last = [], ""
        for name in raw:
            last = name or last
            filled.append(last)
        first = next((n for n in filled if n), "")
        filled = [n or first for n in filled]
        # drop visits of one or two points (corners clipped while passing a doorway)
        out = list(filled)
        i = 0
        while i < len(out):
            j = i
            while j + 1 < len(out) and filled[j + 1] == filled[i]:
                j += 1
            if j - i < 2 and 0 < i and j < len(out) - 1:
                for k in range(i, j + 1):
                    out[k] = out[i - 1]
            i = j + 1
        return out

    def _landmarks(self, points, annotations, exclude: set) -> list[RouteEvent]:
        if annotations is None or not getattr(annotations, "objects", None):
            return []
        arc = _arc_length(points)
        candidates = []
        for obj in annotations.objects:
            position = np.asarray(obj.position, dtype=np.float64)
            footprint = 0.5 * float(np.hypot(obj.size[0], obj.size[1]))
            same_floor = np.abs(points[:, 2] - position[2]) < max(1.5, 0.5 * obj.size[2] + 1.0)
            if not np.any(same_floor):
                continue
            d = np.linalg.norm(points[:, :2] - position[:2], axis=1) - footprint
            d[~same_floor] = np.inf
            i = int(np.argmin(d))
            name = " ".join(w for w in (colour_name(obj.colour), _words(obj.type)) if w)
            if d[i] > self.landmark_radius or name in exclude or i == 0:
                continue
            heading = _heading_at(points, i)
            offset = position[:2] - points[i, :2]
            bearing = math.atan2(heading[0] * offset[1] - heading[1] * offset[0], float(heading @ offset))
            side = ""
            if math.radians(30) <= abs(bearing) <= math.radians(150):
                side = "left" if bearing > 0 else "right"
            size = float(np.prod(obj.size))
            candidates.append((arc[i], -size, i, name, side))
        chosen: list[RouteEvent] = []
        names: set = set()
        last_arc = -np.inf
        # at most one landmark every 2.5 m, larger objects first among close ones
        for s, _, i, name, side in sorted(candidates):
            if s - last_arc < 2.5 or name in names:
                continue
            chosen.append(RouteEvent("landmark", i, direction=side, landmark=name))
            names.add(name)
            last_arc = s
        return chosen[:4]

    def _stop(self, points, annotations, room_track) -> RouteEvent:
        room = room_track[-1] if room_track else ""
        index = len(points) - 1
        landmark = goal_landmark(annotations, points[-1], self.stop_radius)
        if landmark is not None and landmark.kind == "object":
            name = " ".join(w for w in (colour_name(landmark.obj.colour), _words(landmark.obj.type)) if w)
            return RouteEvent("stop", index, room=room, landmark=name, target="object")
        if landmark is not None:
            return RouteEvent("stop", index, room=room, target="door")
        return RouteEvent("stop", index, room=room, target="room" if room else "")

    @staticmethod
    def _straights(events: list[RouteEvent], arc: np.ndarray) -> list[RouteEvent]:
        """A 'walk straight' event where more than 4 m pass without anything to say."""
        out, last = [], 0.0
        for e in events:
            gap = arc[e.index] - last
            if gap > 4.0 and e.kind != "start":
                out.append(RouteEvent("straight", e.index, distance=float(gap)))
            out.append(e)
            last = arc[max(e.index, e.end)]
        remaining = arc[-1] - last
        if remaining > 4.0:
            out.append(RouteEvent("straight", len(arc) - 1, distance=float(remaining)))
        return out


# ------------------------------------------------------------------ wording

TURN = {
    "left": ["turn left", "make a left", "take a left", "go left", "hang a left", "turn to your left"],
    "right": ["turn right", "make a right", "take a right", "go right", "hang a right", "turn to your right"],
    "around": ["turn around", "turn all the way around", "make a U-turn", "turn back"],
}
SLIGHT = {"left": ["bear left", "veer left", "go slightly left"],
          "right": ["bear right", "veer right", "go slightly right"]}
SHARP = {"left": ["make a sharp left", "turn sharply left", "take a hard left", "double back to the left"],
         "right": ["make a sharp right", "turn sharply right", "take a hard right", "double back to the right"]}
STAIRS = {
    "up": ["go up the stairs", "walk up the stairs", "climb the stairs", "take the stairs up",
           "head up the staircase", "go upstairs"],
    "down": ["go down the stairs", "walk down the stairs", "take the stairs down", "descend the stairs",
             "head down the staircase", "go downstairs"],
}
ENTER = ["enter the {room}", "go into the {room}", "walk into the {room}", "head into the {room}",
         "step into the {room}", "continue into the {room}"]
ENTER_DOOR = ["go through the doorway into the {room}", "walk through the door into the {room}",
              "pass through the doorway to the {room}"]
ONCE_IN = ["once you are in the {room}", "when you reach the {room}", "once inside the {room}",
           "after entering the {room}"]
LEAVE = ["exit the {room}", "leave the {room}", "walk out of the {room}", "head out of the {room}"]
PASS_SIDE = ["walk past the {thing} on your {side}", "pass the {thing} on your {side}",
             "keep the {thing} on your {side}", "go past the {thing}, which is on your {side}",
             "go by the {thing} on your {side}"]
PASS = ["pass the {thing}", "walk past the {thing}", "go by the {thing}", "continue past the {thing}",
        "walk towards the {thing}"]
STRAIGHT = ["walk straight ahead", "go straight", "continue straight", "keep walking forward",
            "walk forward", "keep going straight"]
STOP_OBJECT = ["stop next to the {thing}", "stop in front of the {thing}", "wait by the {thing}",
               "stand next to the {thing}", "stop when you reach the {thing}", "wait next to the {thing}"]
STOP_DOOR = ["wait at the doorway of the {room}", "stop in the doorway of the {room}",
             "stop at the door of the {room}", "wait in the doorway to the {room}"]
STOP_ROOM = ["stop in the {room}", "wait in the middle of the {room}", "stop once you are inside the {room}",
             "wait there in the {room}"]
STOP_PLAIN = ["stop there", "wait there", "stop", "come to a stop"]
CONNECT = [", then ", " and ", ", and then ", ". Then ", ". ", ", then ", ". "]
OPENERS = ["", "", "", "First, ", "Start by walking forward. ", "From where you are, "]
STYLES = ("steps", "rooms", "brief")


def _say(rng: np.random.Generator, options: Sequence[str], **slots) -> str:
    return options[int(rng.integers(len(options)))].format(**slots)


def _metres(distance: float) -> str:
    n = int(round(distance))
    words = ["zero", "one", "two", "three", "four", "five", "six", "seven", "eight", "nine", "ten"]
    return f"{words[n] if n < len(words) else n} meters"


class InstructionGenerator:
    """Deterministic per (seed, route): `generate(route, annotations, n=3)` gives n different instructions."""

    def __init__(self, seed: int = 0, describer: RouteDescriber | None = None):
        self.seed = int(seed)
        self.describer = describer or RouteDescriber()

    def _rng(self, points: np.ndarray, k: int) -> np.random.Generator:
        digest = hashlib.sha256(np.round(points, 3).tobytes()).digest()
        return np.random.default_rng([self.seed, int.from_bytes(digest[:8], "little"), k])

    def generate(self, route, annotations=None, n: int = 3, start_yaw: float | None = None) -> list[str]:
        if n < 1:
            raise ValueError(f"n must be >= 1, got {n}")
        points = _route(route)
        description = self.describer.describe(points, annotations, start_yaw)
        out: list[str] = []
        k = 0
        while len(out) < n:
            rng = self._rng(points, k)
            text = self.realise(description, STYLES[len(out) % len(STYLES)], rng)
            if text not in out or k >= 20 * n:
                out.append(text)
            k += 1
        return out

    def realise(self, description: RouteDescription, style: str, rng: np.random.Generator) -> str:
        """One instruction for the events in a given style."""
        if style not in STYLES:
            raise ValueError(f"style must be one of {STYLES}, got {style!r}")
        events = list(description.events)
        if style == "brief":
            # keep what a hurried annotator keeps: turns, stairs, the last room, the goal
            last_enter = [e for e in events if e.kind == "enter"][-1:]
            events = [e for e in events if e.kind in ("turn", "stairs", "stop")
                      or (e.kind == "landmark" and rng.random() < 0.3) or e in last_enter]
        elif style == "rooms":
            events = [e for e in events if e.kind != "straight" and (e.kind != "landmark" or rng.random() < 0.5)]
        clauses: list[str] = []
        i = 0
        while i < len(events):
            e = events[i]
            nxt = events[i + 1] if i + 1 < len(events) else None
            if e.kind == "start":
                if e.room and style != "brief" and rng.random() < 0.6 and any(x.kind == "enter" for x in events):
                    clauses.append(_say(rng, LEAVE, room=e.room))
            elif e.kind == "turn":
                clause = self._turn(e, rng)
                if nxt is not None and nxt.kind == "enter" and nxt.index - e.index <= 6 and rng.random() < 0.7:
                    clause += f" into the {nxt.room}"
                    i += 1
                elif nxt is not None and nxt.kind == "landmark" and abs(nxt.index - e.index) <= 3 and rng.random() < 0.7:
                    clause += f" at the {nxt.landmark}"
                    i += 1
                clauses.append(clause)
            elif e.kind == "stairs":
                clause = _say(rng, STAIRS[e.direction])
                if nxt is not None and nxt.kind == "enter" and rng.random() < 0.5:
                    clause += _say(rng, [" to the {room}", " and into the {room}", " and enter the {room}"],
                                   room=nxt.room)
                    i += 1
                clauses.append(clause)
            elif e.kind == "enter":
                if style == "rooms" and nxt is not None and nxt.kind in ("turn", "landmark") and rng.random() < 0.6:
                    follow = self._turn(nxt, rng) if nxt.kind == "turn" else self._landmark(nxt, rng)
                    clauses.append(f"{_say(rng, ONCE_IN, room=e.room)}, {follow}")
                    i += 1
                else:
                    clauses.append(_say(rng, ENTER_DOOR if rng.random() < 0.3 else ENTER, room=e.room))
            elif e.kind == "landmark":
                clauses.append(self._landmark(e, rng))
            elif e.kind == "straight":
                clause = _say(rng, STRAIGHT)
                if rng.random() < 0.5:
                    clause += f" for about {_metres(e.distance)}"
                clauses.append(clause)
            elif e.kind == "stop":
                clauses.append(self._stop(e, rng))
            i += 1
        turns_first = bool(events) and events[0].kind == "turn"
        return self._sentences(clauses, style, rng, opener=style == "steps" and not turns_first)

    @staticmethod
    def _turn(e: RouteEvent, rng) -> str:
        if e.direction in SLIGHT and abs(e.angle) < math.radians(60):
            return _say(rng, SLIGHT[e.direction])
        if e.direction in SHARP and e.index > 0 and abs(e.angle) > math.radians(135):
            return _say(rng, SHARP[e.direction])
        return _say(rng, TURN[e.direction])

    @staticmethod
    def _landmark(e: RouteEvent, rng) -> str:
        if e.direction:
            return _say(rng, PASS_SIDE, thing=e.landmark, side=e.direction)
        return _say(rng, PASS, thing=e.landmark)

    @staticmethod
    def _stop(e: RouteEvent, rng) -> str:
        if e.target == "object":
            clause = _say(rng, STOP_OBJECT, thing=e.landmark)
            if e.room and rng.random() < 0.6:
                clause += f" in the {e.room}"
            return clause
        if e.target == "door" and e.room:
            return _say(rng, STOP_DOOR, room=e.room)
        if e.target == "room":
            return _say(rng, STOP_ROOM, room=e.room)
        return _say(rng, STOP_PLAIN)

    @staticmethod
    def _sentences(clauses: list[str], style: str, rng, opener: bool) -> str:
        if not clauses:
            clauses = ["stop"]
        text = _say(rng, OPENERS) if opener else ""
        for k, clause in enumerate(clauses):
            if k == 0:
                piece = clause
            elif k == len(clauses) - 1:
                piece = _say(rng, [" and ", ", then ", ". Finally, ", ". ", " and then "]) + clause
            else:
                piece = _say(rng, CONNECT) + clause
            text += piece
        sentences = [s.strip() for s in text.split(". ") if s.strip()]
        text = ". ".join(s[0].upper() + s[1:] for s in sentences)
        return text if text.endswith(".") else text + "."
