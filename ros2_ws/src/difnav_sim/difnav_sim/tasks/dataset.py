"""Generate an R2R-CE dataset on procedural scenes (or one user mesh): scenes, routes, instructions, splits.

Layout of a dataset directory::

    <out>/scenes/<scene_id>/<scene_id>.glb (+ .json annotations)
    <out>/episodes/<split>/<split>.json.gz (+ <split>_gt.json.gz)   R2R-CE files, all categories
    <out>/dataset.json                                              manifest, written last

Per category, train and val_seen share scenes (different routes) and val_unseen uses new scenes,
as in R2R. Each route (trajectory) gets several instructions, each its own episode sharing the
trajectory_id.
"""
from __future__ import annotations

import fcntl
import json
import math
import os
import shutil
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from .episode import Episode, R2RDataset, Vocabulary, discrete_actions, save_r2r, split_path
from .instructions import InstructionGenerator

GENERATOR_VERSION = "1"
SPLITS = ("train", "val_seen", "val_unseen")
MANIFEST = "dataset.json"
# The default dataset follows the paper's protocol: one scene per category, many training routes
# in it, new routes in the same scene for val_seen; val_unseen adds a new scene per category.
DEFAULT_CONFIG = dict(categories=["open_area", "narrow_space", "stairs"], scenes_per_category=1,
                      unseen_scenes_per_category=1, episodes_per_scene=40,
                      val_episodes_per_scene=8, seed=0, min_distance=4.0, max_distance=14.0)


class RouteSamplingError(RuntimeError):
    """No route with the requested geodesic length exists in a scene."""


@dataclass
class Route:
    start: np.ndarray
    goal: np.ndarray
    geodesic_distance: float
    path: np.ndarray  # [M, 3], 0.25 m apart, start and goal included
    start_group: int = -1  # routes with the same group >= 0 share the start (and the start yaw)


def _scene_seed(seed: int, category_index: int, scene_index: int) -> int:
    return int(np.random.SeedSequence([seed, category_index, scene_index]).generate_state(1)[0])


class _IndoorSampler:
    """Navigable points inside the annotated rooms (when there are rooms), on one component.

    Without this a flat roof, walkable from the floor grid's point of view, can be the largest
    component; indoor routes are the ones instructions can describe.
    """

    def __init__(self, floor, annotations, rng: np.random.Generator, probes: int = 400):
        self.floor, self.rng = floor, rng
        self.rooms = annotations if annotations is not None and getattr(annotations, "rooms", None) else None
        self.component = floor.largest_component()
        if self.rooms is not None:
            points = [floor.sample_point(rng) for _ in range(probes)]
            labels = [floor.component(p) for p in points if self.rooms.room_at(p) is not None]
            labels = [c for c in labels if c >= 0]
            if labels:
                values, counts = np.unique(labels, return_counts=True)
                self.component = int(values[np.argmax(counts)])

    def sample(self, tries: int = 50) -> np.ndarray | None:
        for _ in range(tries):
            p = np.asarray(self.floor.sample_point(self.rng, self.component), dtype=np.float64)
            if self.rooms is None or self.rooms.room_at(p) is not None:
                return p
        return None


def sample_routes(floor, rng: np.random.Generator, count: int, min_distance: float, max_distance: float,
                  levels: Sequence[float] = (), between_floors: float = 0.0, spacing: float = 0.25,
                  start_candidates: int = 64, max_attempts: int | None = None,
                  annotations=None) -> list[Route]:
    """Start/goal pairs on one component with geodesic distance in [min, max]: the largest
    component, or with annotations the one holding most of the rooms' floor (points in rooms only).

    With between_floors > 0 (and more than one level) that fraction of routes must change level.
    """
    from ..navigation.geodesic import field_for, shortest_path

    sampler = _IndoorSampler(floor, annotations, rng)
    routes: list[Route] = []
    attempts = 0
    max_attempts = max_attempts or 40 * max(count, 1)
    level_heights = np.asarray(sorted(levels), dtype=np.float64)
    multi_level = len(level_heights) > 1
    while len(routes) < count and attempts < max_attempts:
        attempts += 1
        want_climb = multi_level and len(routes) < math.ceil(between_floors * count)
        # one geodesic field per goal serves all start candidates and then the path itself
        goal = sampler.sample()
        if goal is None:
            continue
        field = field_for(floor, goal)
        starts = [sampler.sample() for _ in range(start_candidates)]
        starts = np.array([p for p in starts if p is not None], dtype=np.float64).reshape(-1, 3)
        distances = np.asarray(field.distance(starts), dtype=np.float64).reshape(-1)
        ok = np.isfinite(distances) & (distances >= min_distance) & (distances <= max_distance)
        if want_climb:
            ok &= np.abs(starts[:, 2] - goal[2]) > 0.5 * float(np.min(np.diff(level_heights)))
        if not np.any(ok):
            continue
        k = int(rng.choice(np.flatnonzero(ok)))
        path = np.asarray(shortest_path(floor, starts[k], goal, spacing=spacing), dtype=np.float64)
        if len(path) < 2 or not np.all(np.isfinite(path)):
            continue
        routes.append(Route(path[0], path[-1], float(distances[k]), path))
    return routes


def sample_shared_start_routes(floor, rng: np.random.Generator, count: int, goals_per_start: int,
                               min_distance: float, max_distance: float, levels: Sequence[float] = (),
                               between_floors: float = 0.0, spacing: float = 0.25, goal_candidates: int = 96,
                               max_attempts: int | None = None, annotations=None) -> list[Route]:
    """Like sample_routes, but in groups of goals_per_start routes from one start to goals far
    apart. From a shared start (and start yaw) only the instruction says which way to go, so a
    policy cannot learn the expert's first moves from the start panorama alone; with one route
    per start it can, and then it never needs the language on its training routes."""
    from ..navigation.geodesic import field_for, shortest_path

    sampler = _IndoorSampler(floor, annotations, rng)
    routes: list[Route] = []
    attempts, group = 0, 0
    max_attempts = max_attempts or 40 * max(count, 1)
    level_heights = np.asarray(sorted(levels), dtype=np.float64)
    multi_level = len(level_heights) > 1
    while len(routes) < count and attempts < max_attempts:
        attempts += 1
        start = sampler.sample()
        if start is None:
            continue
        field = field_for(floor, start)  # geodesic distance is symmetric: one field serves all goals
        goals = [sampler.sample() for _ in range(goal_candidates)]
        goals = np.array([p for p in goals if p is not None], dtype=np.float64).reshape(-1, 3)
        distances = np.asarray(field.distance(goals), dtype=np.float64).reshape(-1)
        ok = np.flatnonzero(np.isfinite(distances) & (distances >= min_distance) & (distances <= max_distance))
        if len(ok) < goals_per_start:
            continue
        # farthest-point choice: goals spread apart, so the routes leave the start in different ways
        chosen = [int(rng.choice(ok))]
        while len(chosen) < goals_per_start:
            gap = np.min(np.linalg.norm(goals[ok][:, None, :2] - goals[chosen][None, :, :2], axis=2), axis=1)
            chosen.append(int(ok[int(np.argmax(gap))]))
        if multi_level and len(routes) < math.ceil(between_floors * count):
            rise = 0.5 * float(np.min(np.diff(level_heights)))
            if not any(abs(goals[k, 2] - start[2]) > rise for k in chosen):
                continue
        members = []
        for k in chosen[:count - len(routes)]:
            # the path back from the goal through the start's field, reversed: no field per goal
            path = np.asarray(shortest_path(floor, goals[k], start, spacing=spacing), dtype=np.float64)[::-1]
            if len(path) < 2 or not np.all(np.isfinite(path)):
                break
            members.append(Route(path[0], path[-1], float(distances[k]), np.ascontiguousarray(path), group))
        if len(members) == len(chosen[:count - len(routes)]):
            routes.extend(members)
            group += 1
    return routes


def _routes_or_raise(floor, rng, count, min_distance, max_distance, where: str, levels=(), between_floors=0.0,
                     annotations=None, goals_per_start: int = 1) -> list[Route]:
    if goals_per_start > 1:
        routes = sample_shared_start_routes(floor, rng, count, goals_per_start, min_distance, max_distance,
                                            levels, between_floors, annotations=annotations)
    else:
        routes = sample_routes(floor, rng, count, min_distance, max_distance, levels, between_floors,
                               annotations=annotations)
    if not routes:
        raise RouteSamplingError(f"{where}: no route with geodesic distance in [{min_distance}, {max_distance}] m")
    return routes


def _save_splits(out: Path, split_episodes: dict[str, list[Episode]]) -> Vocabulary:
    """One vocabulary over all splits; each split's R2R-CE file (+ gt) under out/episodes/."""
    vocab = Vocabulary.from_texts(e.instruction for episodes in split_episodes.values() for e in episodes)
    for split, episodes in split_episodes.items():
        for episode in episodes:
            episode.instruction_tokens = vocab.encode(episode.instruction)
        save_r2r(R2RDataset(episodes, vocab), split_path(out, split))
    return vocab


def _start_yaw(rng: np.random.Generator, path: np.ndarray, facing_away: float) -> float:
    """Uniformly random, or with probability facing_away turned away from the route's first leg."""
    if rng.random() < facing_away:
        k = min(4, len(path) - 1)
        d = path[k, :2] - path[0, :2]
        return math.remainder(math.atan2(d[1], d[0]) + math.pi + rng.uniform(-0.3, 0.3), 2 * math.pi)
    return float(rng.uniform(-math.pi, math.pi))


class _Counter:
    def __init__(self):
        self.episode = 0
        self.trajectory = 0


def _describable(annotations) -> bool:
    """Annotations with rooms or objects to name; without them routes are told by their geometry."""
    return annotations is not None and bool(getattr(annotations, "rooms", None) or getattr(annotations, "objects", None))


def geometric_instructions(route, start_yaw: float, rng: np.random.Generator, n: int = 1) -> list[str]:
    """Instructions for a route in a scene without annotations: legs, turns and stairs, with metres.

    RouteDescriber finds the turns and stairs; every leg between them is said with its length,
    since there are no rooms or objects to say where to stop. Phrasing varies with rng.
    """
    from .instructions import STAIRS, STOP_PLAIN, STRAIGHT, TURN, RouteDescriber

    def say(options):
        return options[int(rng.integers(len(options)))]

    points = np.asarray(route, dtype=np.float64)
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    events = [e for e in RouteDescriber().describe(points, None, start_yaw).events if e.kind in ("turn", "stairs")]
    texts = []
    for _ in range(n):
        clauses, walked = [], 0.0
        for e in events:
            if arc[e.index] - walked >= 0.75:
                clauses.append(f"{say(STRAIGHT)} for about {_metres_words(arc[e.index] - walked)}")
            clauses.append(say(TURN[e.direction] if e.kind == "turn" else STAIRS[e.direction]))
            walked = arc[max(e.index, e.end)]
        if arc[-1] - walked >= 0.75:
            clauses.append(f"{say(STRAIGHT)} for about {_metres_words(arc[-1] - walked)}")
        clauses.append(say(STOP_PLAIN))
        text = ", ".join(clauses[:-1]) + (" and " if len(clauses) > 1 else "") + clauses[-1]
        texts.append(text[0].upper() + text[1:] + ".")
    return texts


def _metres_words(distance: float) -> str:
    n = max(1, int(round(distance)))
    return "one meter" if n == 1 else f"{n} meters"


def _episodes_for_routes(routes: list[Route], scene, category: str, rng: np.random.Generator,
                         counter: _Counter, instructions_per_route: int, facing_away: float) -> list[Episode]:
    episodes = []
    group_yaw: dict[int, float] = {}
    for route in routes:
        yaw = _start_yaw(rng, route.path, facing_away)
        if route.start_group >= 0:  # one start pose per group: only the instruction differs
            yaw = group_yaw.setdefault(route.start_group, yaw)
        generator_seed = int(rng.integers(2**31))
        if _describable(scene.annotations):
            texts = InstructionGenerator(seed=generator_seed).generate(
                route.path, scene.annotations, n=instructions_per_route, start_yaw=yaw)
        else:
            texts = geometric_instructions(route.path, yaw, np.random.default_rng(generator_seed),
                                           n=instructions_per_route)
        trajectory_id = str(counter.trajectory)
        counter.trajectory += 1
        actions = discrete_actions(route.path, yaw)
        for text in texts:
            episodes.append(Episode(
                episode_id=str(counter.episode), trajectory_id=trajectory_id, scene_id=scene.scene_id,
                start_position=route.path[0], start_yaw=yaw, goal_position=route.path[-1],
                success_radius=3.0, geodesic_distance=route.geodesic_distance, instruction=text,
                instruction_tokens=[], reference_path=route.path, scene_category=category,
                gt_locations=route.path, gt_actions=actions,
                scene_file=f"{scene.scene_id}/{scene.scene_id}.glb"))
            counter.episode += 1
    return episodes


def make_dataset(out_dir, categories: Sequence[str] | None = None, scenes_per_category: int = 2,
                 episodes_per_scene: int = 4, seed: int = 0, min_distance: float = 4.0,
                 max_distance: float = 14.0, unseen_scenes_per_category: int | None = None,
                 val_episodes_per_scene: int | None = None, instructions_per_route: int = 3,
                 facing_away: float = 0.25, between_floors: float = 0.5, progress: bool = True,
                 extra_train_routes_per_scene: int = 0, extra_train_scenes_per_category: int = 0,
                 goals_per_start: int = 1) -> dict:
    """Generate scenes and R2R-CE splits under out_dir; returns the manifest (also dataset.json).

    episodes_per_scene counts routes (trajectories) per scene in train; val_seen and val_unseen
    use val_episodes_per_scene (default: half, at least 1). Each route becomes
    instructions_per_route episodes. Stairs scenes make between_floors of their routes change level.

    More training data without touching the evaluation splits: extra_train_routes_per_scene adds
    train routes to every seen scene and extra_train_scenes_per_category adds train-only scenes
    (each with episodes_per_scene + extra_train_routes_per_scene routes). Both are drawn after the
    standard splits from their own random streams, so val_seen, val_unseen and the first
    episodes_per_scene train routes (ids included) are the same as without them. With
    goals_per_start > 1 the extra routes come in groups that share a start pose and go to
    different goals (see sample_shared_start_routes).
    """
    from ..navigation.navigability import NavigableFloor
    from ..scenes.procedural import CATEGORIES, generate_scene
    from ..scenes.scene import save_scene

    categories = tuple(categories or CATEGORIES)
    unknown = [c for c in categories if c not in CATEGORIES]
    if unknown:
        raise ValueError(f"unknown scene categories {unknown}; known: {list(CATEGORIES)}")
    if scenes_per_category < 1 or episodes_per_scene < 1 or instructions_per_route < 1:
        raise ValueError("scenes_per_category, episodes_per_scene and instructions_per_route must be >= 1")
    if goals_per_start < 1:
        raise ValueError(f"goals_per_start must be >= 1, got {goals_per_start}")
    if extra_train_routes_per_scene < 0 or extra_train_scenes_per_category < 0:
        raise ValueError("extra_train_routes_per_scene and extra_train_scenes_per_category must be >= 0")
    if not 0 < min_distance < max_distance:
        raise ValueError(f"need 0 < min_distance < max_distance, got {min_distance}, {max_distance}")
    unseen = max(1, scenes_per_category // 2) if unseen_scenes_per_category is None else unseen_scenes_per_category
    val_routes = max(1, episodes_per_scene // 2) if val_episodes_per_scene is None else val_episodes_per_scene
    out = Path(out_dir)
    (out / MANIFEST).unlink(missing_ok=True)
    standard = scenes_per_category + unseen
    # (category, scene index, {split: routes}, route stream, extra): the standard splits first, then the
    # extra training routes and scenes, so that adding extras never changes the standard episodes.
    plan = [(c, k, {"train": episodes_per_scene, "val_seen": val_routes} if k < scenes_per_category
             else {"val_unseen": val_routes}, 0, False) for c in categories for k in range(standard)]
    if extra_train_routes_per_scene:
        plan += [(c, k, {"train": extra_train_routes_per_scene}, 1, True)
                 for c in categories for k in range(scenes_per_category)]
    plan += [(c, standard + j, {"train": episodes_per_scene + extra_train_routes_per_scene}, 0, True)
             for c in categories for j in range(extra_train_scenes_per_category)]
    split_episodes: dict[str, list[Episode]] = {s: [] for s in SPLITS}
    scenes_of: dict[str, dict[str, list[str]]] = {s: {c: [] for c in categories} for s in SPLITS}
    counter = _Counter()
    try:
        from tqdm import tqdm
        bar = tqdm(plan, desc="scenes", unit="scene", disable=not progress, file=sys.stderr)
    except ImportError:
        bar = plan
    scenes: dict[str, tuple] = {}
    for category, k, wanted, stream, extra in bar:
        scene_seed = _scene_seed(seed, CATEGORIES.index(category), k)
        scene_id = f"{category}_{k:03d}"
        if scene_id not in scenes:
            scene = generate_scene(category, scene_seed)
            scene.scene_id = scene_id
            if scene.annotations is not None:
                scene.annotations.scene_id = scene.scene_id
            save_scene(scene, out / "scenes" / scene.scene_id)
            scenes[scene_id] = (scene, NavigableFloor.from_mesh(scene.mesh))
        scene, floor = scenes[scene_id]
        rng = np.random.default_rng(scene_seed if stream == 0 else
                                    np.random.SeedSequence([scene_seed, stream]))
        levels = scene.annotations.levels if scene.annotations is not None else ()
        climb = between_floors if category == "stairs" else 0.0
        for split, count in wanted.items():
            routes = _routes_or_raise(floor, rng, count, min_distance, max_distance, f"scene {scene.scene_id}",
                                      levels, climb, scene.annotations, goals_per_start if extra else 1)
            split_episodes[split].extend(_episodes_for_routes(
                routes, scene, category, rng, counter, instructions_per_route, facing_away))
            if scene.scene_id not in scenes_of[split][category]:
                scenes_of[split][category].append(scene.scene_id)
    vocab = _save_splits(out, split_episodes)
    manifest = {
        "generator": "difnav_sim.tasks.dataset", "version": GENERATOR_VERSION,
        "config": dict(categories=list(categories), scenes_per_category=scenes_per_category,
                       unseen_scenes_per_category=unseen, episodes_per_scene=episodes_per_scene,
                       val_episodes_per_scene=val_routes, instructions_per_route=instructions_per_route,
                       seed=seed, min_distance=min_distance, max_distance=max_distance,
                       facing_away=facing_away, between_floors=between_floors,
                       extra_train_routes_per_scene=extra_train_routes_per_scene,
                       extra_train_scenes_per_category=extra_train_scenes_per_category,
                       goals_per_start=goals_per_start),
        "vocab_size": len(vocab),
        "splits": {},
    }
    for split in SPLITS:
        per_category = {}
        for category in categories:
            members = [e for e in split_episodes[split] if e.scene_category == category]
            per_category[category] = {"episodes": len(members),
                                      "trajectories": len({e.trajectory_id for e in members}),
                                      "scenes": scenes_of[split][category]}
        manifest["splits"][split] = {"episodes": len(split_episodes[split]),
                                     "trajectories": len({e.trajectory_id for e in split_episodes[split]}),
                                     "per_category": per_category}
    (out / MANIFEST).write_text(json.dumps(manifest, indent=1))
    return manifest


SCENE_SPLIT = "scene"
SCENE_CATEGORY = "custom"


def make_scene_dataset(mesh_path, out_dir, episodes: int = 20, seed: int = 0, up: str = "auto",
                       min_distance: float = 3.0, max_distance: float = 14.0,
                       instructions_per_route: int = 1, facing_away: float = 0.25) -> Path:
    """A one-scene R2R-CE dataset (split "scene") on a user's mesh; returns out_dir.

    Any trimesh-loadable mesh works (up as in load_scene); annotations (<stem>.json beside it)
    are optional. episodes counts routes, each giving instructions_per_route episodes. Routes lie
    on the largest navigable component (with rooms: the one holding most room floor).
    Instructions name rooms and objects when annotated, else say legs, turns and stairs.
    Raises SceneLoadError, NoNavigableFloorError (naming the file) or RouteSamplingError.
    """
    from ..navigation.navigability import NavigableFloor, NoNavigableFloorError
    from ..scenes.scene import Scene, SceneAnnotations, load_scene, save_scene

    if episodes < 1 or instructions_per_route < 1:
        raise ValueError(f"episodes and instructions_per_route must be >= 1, got {episodes}, {instructions_per_route}")
    if not 0 < min_distance < max_distance:
        raise ValueError(f"need 0 < min_distance < max_distance, got {min_distance}, {max_distance}")
    mesh_path = Path(mesh_path)
    scene = load_scene(mesh_path, up=up)
    try:
        floor = NavigableFloor.from_mesh(scene.mesh)
    except NoNavigableFloorError as error:
        raise NoNavigableFloorError(f"{mesh_path}: no navigable floor: {error}") from error
    rng = np.random.default_rng(seed)
    levels = scene.annotations.levels if scene.annotations is not None else ()
    routes = _routes_or_raise(floor, rng, episodes, min_distance, max_distance, str(mesh_path), levels,
                              annotations=scene.annotations)
    category = (scene.annotations.category if scene.annotations is not None else "") or SCENE_CATEGORY
    out = Path(out_dir)
    (out / MANIFEST).unlink(missing_ok=True)
    # the stored copy is z-up; an annotation file (empty without annotations) records that, so
    # reloading it never depends on guessing the up axis again
    stored = Scene(scene.scene_id, scene.mesh,
                   scene.annotations or SceneAnnotations(scene_id=scene.scene_id, category=category))
    save_scene(stored, out / "scenes" / scene.scene_id)
    split_episodes = {SCENE_SPLIT: _episodes_for_routes(routes, scene, category, rng, _Counter(),
                                                        instructions_per_route, facing_away)}
    vocab = _save_splits(out, split_episodes)
    episodes_out = split_episodes[SCENE_SPLIT]
    manifest = {
        "generator": "difnav_sim.tasks.dataset", "version": GENERATOR_VERSION,
        "config": dict(mesh=str(mesh_path.resolve()), up=up, episodes=episodes, seed=seed,
                       min_distance=min_distance, max_distance=max_distance,
                       instructions_per_route=instructions_per_route, facing_away=facing_away),
        "vocab_size": len(vocab),
        "splits": {SCENE_SPLIT: {"episodes": len(episodes_out), "trajectories": len(routes),
                                 "per_category": {category: {"episodes": len(episodes_out),
                                                             "trajectories": len(routes),
                                                             "scenes": [scene.scene_id]}}}},
    }
    (out / MANIFEST).write_text(json.dumps(manifest, indent=1))
    return out


def ensure_scene_dataset(mesh_path, episodes: int = 20, seed: int = 0, up: str = "auto",
                         cache_dir=None) -> Path:
    """make_scene_dataset into <cache_dir>/<stem>-<hash>/ once (default cache_dir:
    default_dataset_dir()/scenes_cache); the hash covers the mesh and annotation bytes and the
    parameters, so an edited mesh gets a new dataset and a restart reuses the old one.
    """
    import hashlib

    from ..scenes.scene import SceneLoadError

    mesh_path = Path(mesh_path)
    if not mesh_path.is_file():
        raise SceneLoadError(mesh_path, "no such file")
    digest = hashlib.sha256(json.dumps([GENERATOR_VERSION, episodes, seed, up]).encode())
    for path in (mesh_path, mesh_path.with_suffix(".json")):
        if path.is_file():
            digest.update(path.name.encode() + b"\0" + path.read_bytes())
    root = Path(cache_dir) if cache_dir is not None else default_dataset_dir() / "scenes_cache"
    target = root / f"{mesh_path.stem}-{digest.hexdigest()[:16]}"
    root.mkdir(parents=True, exist_ok=True)
    with open(root / f".{target.name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if (target / MANIFEST).is_file():
            return target
        partial = root / f".{target.name}.partial-{os.getpid()}"
        shutil.rmtree(partial, ignore_errors=True)
        try:
            make_scene_dataset(mesh_path, partial, episodes=episodes, seed=seed, up=up)
        except BaseException:
            shutil.rmtree(partial, ignore_errors=True)
            raise
        if target.exists():
            shutil.rmtree(target)
        os.replace(partial, target)
    return target


def load_manifest(dataset_dir) -> dict:
    path = Path(dataset_dir) / MANIFEST
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: no dataset manifest (not a generated dataset, or unfinished)") from None


def default_dataset_dir() -> Path:
    """$DIFNAV_DATA_DIR, else ~/.cache/difnav."""
    env = os.environ.get("DIFNAV_DATA_DIR")
    return Path(env).expanduser() if env else Path.home() / ".cache" / "difnav"


def ensure_default_dataset(progress: bool = False) -> Path:
    """The small default dataset in default_dataset_dir()/default, generated once.

    Safe to call from several processes: generation happens in a private directory under a file
    lock and is moved into place only when complete.
    """
    root = default_dataset_dir()
    target = root / "default"
    root.mkdir(parents=True, exist_ok=True)
    expected = dict(DEFAULT_CONFIG)
    with open(root / ".default.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if _is_current(target, expected):
            return target
        partial = root / f".default.partial-{os.getpid()}"
        shutil.rmtree(partial, ignore_errors=True)
        make_dataset(partial, progress=progress, **expected)
        if target.exists():
            shutil.rmtree(target)
        os.replace(partial, target)
    return target


def _is_current(target: Path, expected: dict) -> bool:
    try:
        manifest = load_manifest(target)
    except (FileNotFoundError, json.JSONDecodeError):
        return False
    config = manifest.get("config", {})
    return manifest.get("version") == GENERATOR_VERSION and all(config.get(k) == v for k, v in expected.items())


def manifest_summary(manifest: dict) -> str:
    """The table of scenes, routes and episodes per split and category that make_dataset prints."""
    lines = [f"{'split':<11}{'category':<14}{'scenes':>7}{'routes':>8}{'episodes':>10}"]
    for split, info in manifest["splits"].items():
        for category, c in info["per_category"].items():
            lines.append(f"{split:<11}{category:<14}{len(c['scenes']):>7}{c['trajectories']:>8}{c['episodes']:>10}")
        lines.append(f"{split:<11}{'all':<14}{'':>7}{info['trajectories']:>8}{info['episodes']:>10}")
    return "\n".join(lines)
