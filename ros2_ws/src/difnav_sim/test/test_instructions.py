import math
import re

import numpy as np
import pytest

from difnav_sim.scenes.scene import Door, Room, SceneAnnotations, SceneObject, Staircase
from difnav_sim.tasks.instructions import InstructionGenerator, RouteDescriber, colour_name


def resample(corners, spacing=0.25):
    """Points every `spacing` metres along a polyline (as navigation.geodesic.shortest_path gives)."""
    corners = np.asarray(corners, dtype=float)
    out = [corners[0]]
    for a, b in zip(corners[:-1], corners[1:]):
        n = max(int(math.ceil(np.linalg.norm(b - a) / spacing)), 1)
        out.extend(a + (b - a) * t for t in np.linspace(0, 1, n + 1)[1:])
    return np.array(out)


def house():
    """Bedroom (0..4 x 0..4) -> door at x=4 -> hallway (4..10 x 0..2) -> stairs north at x=8, rising
    2 m from y=2 to y=6 -> kitchen upstairs (6..11 x 6..10, floor 2 m)."""
    rooms = [Room("r0", "bedroom", 0, [[0, 0], [4, 0], [4, 4], [0, 4]], 0.0),
             Room("r1", "hallway", 0, [[4, 0], [10, 0], [10, 2], [4, 2]], 0.0),
             Room("r2", "kitchen", 1, [[6, 6], [11, 6], [11, 10], [6, 10]], 2.0)]
    objects = [
        # left of the eastward walk along y = 1 (larger y is on the left when heading +x)
        SceneObject("o0", "sofa", [200, 30, 30], "r0", [2.5, 2.2, 0.4], [1.8, 0.8, 0.8]),
        # right of it (smaller y)
        SceneObject("o1", "potted_plant", [40, 150, 50], "r1", [6.0, 0.3, 0.5], [0.4, 0.4, 1.0]),
        # too far from the route to be mentioned
        SceneObject("o2", "bed", [40, 70, 200], "r0", [1.0, 3.7, 0.3], [2.0, 1.6, 0.6]),
        # beside the goal, upstairs
        SceneObject("o3", "fridge", [240, 240, 240], "r2", [8.9, 8.5, 2.9], [0.7, 0.7, 1.8]),
    ]
    doors = [Door("d0", ["r0", "r1"], [4.0, 1.0, 0.0], 0.9)]
    stairs = [Staircase("s0", 0, 1, [8.0, 2.0, 0.0], [8.0, 6.0, 2.0], 1.0)]
    return SceneAnnotations("house", "stairs", rooms, objects, doors, stairs, [0.0, 2.0])


ROUTE = resample([[1, 1, 0], [8, 1, 0], [8, 2, 0], [8, 6, 2], [8, 8.5, 2]])


def test_route_description_events():
    d = RouteDescriber().describe(ROUTE, house())
    assert d.rooms == ["bedroom", "hallway", "kitchen"]
    turns = d.of_kind("turn")
    # heading +x then +y: a counter-clockwise (left) turn of 90 degrees at (8, 1)
    assert [t.direction for t in turns] == ["left"]
    assert turns[0].angle == pytest.approx(math.pi / 2, abs=0.2)
    assert np.allclose(ROUTE[turns[0].index, :2], [8, 1], atol=0.5)
    (stairs,) = d.of_kind("stairs")
    assert stairs.direction == "up" and stairs.distance == pytest.approx(2.0)
    sides = {e.landmark: e.direction for e in d.of_kind("landmark")}
    assert sides == {"red sofa": "left", "green potted plant": "right"}
    stop = d.events[-1]
    assert stop.kind == "stop" and stop.landmark == "white fridge" and stop.room == "kitchen"


def test_downstairs_and_right_turn_when_reversed():
    d = RouteDescriber().describe(ROUTE[::-1], house())
    assert [t.direction for t in d.of_kind("turn")] == ["right"]
    assert d.of_kind("stairs")[0].direction == "down"
    assert d.rooms == ["kitchen", "hallway", "bedroom"]


def test_instructions_mention_rooms_turn_stairs_and_goal():
    texts = InstructionGenerator(seed=3).generate(ROUTE, house(), n=3)
    assert len(texts) == 3 and len(set(texts)) == 3
    for text in texts:
        low = text.lower()
        assert "left" in low and not re.search(r"(turn|make a|take a|go|hang a|bear|veer) right", low)
        assert re.search(r"\b(up|upstairs|climb)\b", low)
        assert "fridge" in low and "kitchen" in low
        assert "bed " not in low and "blue" not in low
        assert text[0].isupper() and text.endswith(".")
    # the step-by-step style names every room passed
    assert all(room in texts[0].lower() for room in ("hallway", "kitchen"))


def test_deterministic_per_seed_and_varied_across_seeds():
    a = InstructionGenerator(seed=11).generate(ROUTE, house())
    assert a == InstructionGenerator(seed=11).generate(ROUTE, house())
    others = {t for s in range(12) for t in InstructionGenerator(seed=s).generate(ROUTE, house())}
    # many seeds give many different wordings, not one template
    assert len(others) >= 20


def test_doorway_stop_and_start_turn():
    annotations = house()
    annotations.objects = []
    route = resample([[1, 1, 0], [3.9, 1, 0]])
    d = RouteDescriber().describe(route, annotations, start_yaw=math.pi)
    assert d.events[-1].target == "door"
    assert [t.direction for t in d.of_kind("turn")] == ["around"]
    text = InstructionGenerator(seed=0).generate(route, annotations, n=1, start_yaw=math.pi)[0].lower()
    assert "door" in text and "bedroom" in text


def test_without_annotations_and_bad_input():
    texts = InstructionGenerator(seed=0).generate(resample([[0, 0, 0], [5, 0, 0], [5, 5, 0]]), None)
    assert all("left" in t.lower() for t in texts)
    with pytest.raises(ValueError, match="route"):
        InstructionGenerator().generate(np.zeros((1, 3)), None)
    with pytest.raises(ValueError, match="NaN"):
        InstructionGenerator().generate(np.array([[0, 0, 0], [np.nan, 0, 0]]), None)


def test_colour_names():
    assert colour_name([250, 250, 250]) == "white"
    assert colour_name([0.8, 0.1, 0.1]) == "red"
    assert colour_name("Dark Green") == "dark green"
