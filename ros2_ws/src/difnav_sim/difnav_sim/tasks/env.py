"""VLNCEEnv: the lock-step VLN-CE environment behind the simulator node (plain Python).

Like habitat-lab's Env, it holds an episode iterator over one split and the episode's measures.
The action space is DifNav's: one waypoint goal in the world frame per decision. The agent turns
toward it and walks at most max_step_length with sliding collisions (navigation.motion), then a
new RGB-D panorama is rendered. An episode ends on stop(), after max_steps decisions
("max_steps"), or when another episode starts ("new_episode").

Robot mode (difnav_sim.robot_mode) moves the agent continuously instead of by step(): move()
sets its pose (recording trajectory points, contacts and collisions as it says) and
count_decision() counts a decision without executing it; reset(observe=False) skips the panorama.

start_free() begins a free episode instead: a user's own instruction in the current scene, from
where the agent stands, with no goal. Its path, decisions and collisions are counted as in any
episode, but nothing is scored: result() has success False and NaN for every goal measure.
"""
from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np

from difnav_common.observation import DEFAULT_SPEC
from .episode import Episode, R2RDataset, load_r2r
from .metrics import EpisodeMetrics, compute_metrics, trajectory_length

# Decisions per episode: DifNav's limit, as the simulator node's (VLN-CE's 500 counts low-level
# 0.25 m actions, not waypoint decisions).
DEFAULT_MAX_STEPS = 75


class EpisodeNotFoundError(KeyError):
    """No episode with the requested id in the split."""

    def __init__(self, episode_id, split: str = ""):
        self.episode_id = episode_id
        super().__init__(f"no episode with episode_id {episode_id!r}" + (f" in split {split!r}" if split else ""))

    def __str__(self) -> str:
        return self.args[0]


class InvalidGoalError(ValueError):
    """A waypoint goal that cannot be executed (NaN, infinite, wrong shape)."""


class EpisodeNotRunningError(RuntimeError):
    """step/stop/oracle called with no episode running."""


class NoGoalError(ValueError):
    """A goal measure (oracle, distance to the goal) asked of a free episode, which has none."""


# Episode ids of free episodes (start_free) begin with this; a dataset's ids never do.
FREE_EPISODE_PREFIX = "free-"


class Observation(NamedTuple):
    frame: object  # rendering.panorama.PanoramaFrame
    pose: tuple  # (x, y, z_floor, yaw)


# A goal closer than this to the agent has no direction of its own: with a yaw it is a turn in place.
TURN_IN_PLACE_M = 0.01


@dataclass
class StepOutcome:
    observation: Observation
    collided: bool
    clipped: bool
    done: bool


@dataclass
class _SceneState:
    scene: object
    floor: object
    renderer: object
    motion: object


class VLNCEEnv:
    """Lock-step VLN-CE env over one split of an R2R-CE dataset.

    dataset: an R2RDataset, a `{split}.json.gz` path, or a dataset directory (then split picks
    `<dir>/episodes/<split>/<split>.json.gz`). Scenes, their navigable floor and renderer are
    loaded lazily and cached (the max_cached_scenes most recently used).
    """

    def __init__(self, dataset, split: str = "val_unseen", scenes_dir=None,
                 width: int = DEFAULT_SPEC.width, height: int = DEFAULT_SPEC.height,
                 num_views: int = DEFAULT_SPEC.num_views, hfov: float = DEFAULT_SPEC.hfov,
                 max_depth: float = DEFAULT_SPEC.max_depth, max_steps: int | None = DEFAULT_MAX_STEPS,
                 max_step_length: float = 0.75, seed: int = 0, max_cached_scenes: int = 4,
                 render_workers: int = 1):
        max_steps = DEFAULT_MAX_STEPS if max_steps is None else max_steps
        if max_steps < 1:
            raise ValueError(f"max_steps must be >= 1, got {max_steps}")
        if not max_step_length > 0:
            raise ValueError(f"max_step_length must be > 0, got {max_step_length}")
        self.scenes_dir = None if scenes_dir is None else Path(scenes_dir)
        self._root = self._dataset_root(dataset)
        self._splits: dict[str, R2RDataset] = {}
        self.split = split
        self.dataset = self._load(dataset, split)
        self.render_settings = dict(width=width, height=height, num_views=num_views, hfov=hfov,
                                    workers=render_workers,
                                    max_depth=max_depth)
        self.max_steps_default = int(max_steps)
        self.max_step_length = float(max_step_length)
        self.rng = np.random.default_rng(seed)
        self.max_cached_scenes = max(1, int(max_cached_scenes))
        self._scenes: OrderedDict[str, _SceneState] = OrderedDict()
        self._next = 0
        self._episode: Episode | None = None
        self._free = False
        self._state: _SceneState | None = None
        self._done = True
        self._pose: tuple | None = None
        self._trajectory: list = []
        self.steps = self.collisions = self.contacts = self.rejected_goals = self.clipped_goals = 0
        self.last_result: EpisodeMetrics | None = None

    @staticmethod
    def _dataset_root(dataset) -> Path | None:
        """The directory holding episodes/<split>/ (None for a dataset object or a lone file)."""
        if isinstance(dataset, R2RDataset):
            return None
        path = Path(dataset)
        if path.is_dir():
            return path
        root = path.resolve().parent.parent.parent
        return root if path.parent.parent.name == "episodes" else None

    def _load(self, dataset, split: str) -> R2RDataset:
        if split in self._splits:
            return self._splits[split]
        if isinstance(dataset, R2RDataset):
            loaded = dataset
        else:
            path = Path(dataset)
            if path.is_dir():
                path = path / "episodes" / split / f"{split}.json.gz"
            loaded = load_r2r(path, scenes_dir=self.scenes_dir)
        if self.scenes_dir is not None:
            loaded.scenes_dir = self.scenes_dir
        if len(loaded) == 0:
            raise ValueError(f"split {split!r} holds no episodes ({loaded.path})")
        self._splits[split] = loaded
        return loaded

    def use_split(self, split: str) -> None:
        """Serve another split of the same dataset directory (the episode order restarts)."""
        if split == self.split:
            return
        if split not in self._splits and self._root is None:
            raise ValueError(f"cannot switch to split {split!r}: the dataset was not given as a dataset "
                             f"directory (<dir>/episodes/<split>/<split>.json.gz)")
        self.dataset = self._load(self._root, split) if split not in self._splits else self._splits[split]
        self.split = split
        self._next = 0

    # ------------------------------------------------------------- scenes

    def _scene_state(self, episode: Episode) -> _SceneState:
        from ..navigation.motion import MotionModel
        from ..navigation.navigability import NavigableFloor
        from ..rendering.panorama import PanoramaRenderer
        from ..scenes.scene import load_scene

        key = episode.scene_file
        if key in self._scenes:
            self._scenes.move_to_end(key)
            return self._scenes[key]
        scene = load_scene(self.dataset.scene_path(episode))
        floor = NavigableFloor.from_mesh(scene.mesh)
        state = _SceneState(scene, floor, PanoramaRenderer(scene.mesh, **self.render_settings),
                            MotionModel(floor))
        self._scenes[key] = state
        while len(self._scenes) > self.max_cached_scenes:
            self._scenes.popitem(last=False)
        return state

    # ------------------------------------------------------------- properties

    @property
    def episode(self) -> Episode | None:
        return self._episode

    @property
    def pose(self) -> tuple:
        return self._pose

    @property
    def done(self) -> bool:
        return self._done

    @property
    def free(self) -> bool:
        """True while the episode is a free one (start_free): no goal, nothing scored."""
        return self._free

    @property
    def episode_ids(self) -> list[str]:
        return self.dataset.episode_ids

    @property
    def trajectory(self) -> np.ndarray:
        """Positions after each decision, start included [N, 3]."""
        return np.array(self._trajectory, dtype=np.float64)

    @property
    def max_steps(self) -> int:
        if self._episode is not None and self._episode.max_steps:
            return int(self._episode.max_steps)
        return self.max_steps_default

    @property
    def floor(self):
        return None if self._state is None else self._state.floor

    @property
    def scene(self):
        return None if self._state is None else self._state.scene

    @property
    def motion(self):
        """The current scene's MotionModel (the collision model of step() and robot mode)."""
        return None if self._state is None else self._state.motion

    # ------------------------------------------------------------- episode control

    def reset(self, episode_id=None, split: str | None = None, observe: bool = True) -> Observation | None:
        """Start an episode: the given one, or the next of the split in order (cycling).

        split (optional) switches to another split of the dataset directory first. Returns the
        panorama at the start, or None with observe=False (robot mode renders its own cameras).
        """
        if split:
            self.use_split(split)
        if episode_id is None or episode_id == "":
            episode = self.dataset.episodes[self._next % len(self.dataset)]
        else:
            if episode_id not in self.dataset:
                raise EpisodeNotFoundError(episode_id, self.split)
            episode = self.dataset.get(episode_id)
        if not self._done:
            self.end("new_episode")
        self._next = self.dataset.episodes.index(episode) + 1
        from ..navigation.geodesic import GeodesicField
        from ..navigation.oracle import GeodesicOracle

        state = self._scene_state(episode)
        start = state.floor.snap(episode.start_position, max_distance=1.0)
        if start is None:
            raise ValueError(f"episode {episode.episode_id}: start {episode.start_position.tolist()} is not on "
                             f"the navigable floor of scene {episode.scene_id}")
        goal = state.floor.snap(episode.goal_position, max_distance=1.0)
        goal = episode.goal_position if goal is None else np.asarray(goal, dtype=np.float64)
        self._episode, self._state = episode, state
        self._free = False
        self._goal = goal
        self._goal_field = GeodesicField(state.floor, goal)
        self._oracle = GeodesicOracle(state.floor, goal, episode.reference_path, episode.success_radius)
        start = np.asarray(start, dtype=np.float64)
        self._pose = (float(start[0]), float(start[1]), float(start[2]), float(episode.start_yaw))
        self._begin()
        return self.observation() if observe else None

    def _begin(self) -> None:
        """Counters and trajectory of a new episode that starts at the current pose."""
        self._trajectory = [np.array(self._pose[:3], dtype=np.float64)]
        self.steps = 0
        self.collisions = 0
        self.contacts = 0
        self.rejected_goals = 0
        self.clipped_goals = 0
        self._done = False
        self.last_result = None

    def start_free(self, instruction: str, episode_id: str) -> Episode:
        """Start a free episode for a user's instruction: the current scene, from the agent's
        current pose (the last episode's start pose when it took no step), no goal, no reference
        path, max_steps the default. A running episode ends first ("new_episode"). Nothing is
        rendered: the agent has not moved, so the last observation is still the current one.
        Returns the free Episode (goal NaN, success_radius 0, geodesic_distance NaN)."""
        if self._state is None or self._pose is None or self._episode is None:
            raise EpisodeNotRunningError("start_free: no scene yet (reset() an episode first)")
        if not str(episode_id).startswith(FREE_EPISODE_PREFIX):
            raise ValueError(f"a free episode's id starts with {FREE_EPISODE_PREFIX!r}, got {episode_id!r}")
        if not self._done:
            self.end("new_episode")
        scene = self._episode
        x, y, z, yaw = self._pose
        self._episode = Episode(
            episode_id=str(episode_id), trajectory_id="", scene_id=scene.scene_id,
            start_position=(x, y, z), start_yaw=yaw, goal_position=np.full(3, np.nan),
            success_radius=0.0, geodesic_distance=float("nan"), instruction=str(instruction),
            instruction_tokens=[], reference_path=np.zeros((0, 3)),
            scene_category=scene.scene_category, scene_file=scene.scene_file)
        self._free = True
        self._goal = self._goal_field = self._oracle = None
        self._begin()
        return self._episode

    def observation(self) -> Observation:
        """The panorama at the current pose."""
        if self._state is None:
            raise EpisodeNotRunningError("no episode has been started: call reset()")
        return Observation(self._state.renderer.render(self._pose), self._pose)

    def _require_running(self, what: str):
        if self._done or self._episode is None:
            raise EpisodeNotRunningError(f"{what}: no episode running (call reset())")

    def step(self, goal_xyz_world, yaw: float | None = None) -> StepOutcome:
        """Walk toward a world-frame waypoint goal (clipped to max_step_length); one decision.
        A goal within TURN_IN_PLACE_M of the agent with a yaw turns the agent in place to that
        yaw (the discrete TURN actions); otherwise the agent faces the way it walked."""
        self._require_running("step")
        goal = np.asarray(goal_xyz_world, dtype=np.float64)
        if goal.shape != (3,) or not np.all(np.isfinite(goal)):
            self.rejected_goals += 1
            raise InvalidGoalError(f"waypoint goal must be a finite [x, y, z], got {goal_xyz_world!r}")
        if yaw is not None and not math.isfinite(yaw):
            self.rejected_goals += 1
            raise InvalidGoalError(f"goal yaw must be finite, got {yaw!r}")
        x, y, z, _ = self._pose
        offset = goal[:2] - np.array([x, y])
        distance = float(np.hypot(*offset))
        if yaw is not None and distance < TURN_IN_PLACE_M:
            self._pose = (x, y, z, math.remainder(float(yaw), 2.0 * math.pi))
            return self._count_step(collided=False, contacts=0, clipped=False)
        clipped = distance > self.max_step_length
        if clipped:
            goal = goal.copy()
            goal[:2] = np.array([x, y]) + offset * (self.max_step_length / distance)
            self.clipped_goals += 1
        result = self._state.motion.step(self._pose, goal)
        self._pose = tuple(float(v) for v in result.pose)
        return self._count_step(bool(result.collided), int(getattr(result, "contacts", int(result.collided))),
                                bool(clipped))

    def _count_step(self, collided: bool, contacts: int, clipped: bool) -> StepOutcome:
        self._trajectory.append(np.array(self._pose[:3]))
        self.steps += 1
        if collided:
            self.collisions += 1
        self.contacts += contacts
        if self.steps >= self.max_steps:
            self.end("max_steps")
        return StepOutcome(self.observation(), collided, clipped, self._done)

    def move(self, pose, record: bool = False, contacts: int = 0, collision: bool = False) -> None:
        """Robot mode: the agent is at pose (x, y, z_floor, yaw) after continuous motion (no
        decision is counted). While an episode runs, record appends the position to the
        trajectory, contacts are added and collision counts one collision; after its end only
        the pose changes (a free episode would start from there)."""
        if self._state is None:
            raise EpisodeNotRunningError("move: no scene yet (reset() an episode first)")
        pose = tuple(float(v) for v in pose)
        if len(pose) != 4 or not all(math.isfinite(v) for v in pose):
            raise ValueError(f"pose must be a finite (x, y, z_floor, yaw), got {pose!r}")
        self._pose = pose
        if self._done:
            return
        if record:
            self._trajectory.append(np.array(pose[:3], dtype=np.float64))
        self.contacts += int(contacts)
        if collision:
            self.collisions += 1

    def count_decision(self) -> bool:
        """Robot mode: one decision of the navigator (a waypoint goal, followed by the robot, not
        executed here); the episode ends at max_steps as with step(). Returns done."""
        self._require_running("count_decision")
        self.steps += 1
        if self.steps >= self.max_steps:
            self.end("max_steps")
        return self._done

    def reject_goal(self, reason: str = "") -> None:
        """Count a waypoint goal refused before reaching step() (e.g. an unknown frame)."""
        self._require_running(f"reject_goal ({reason})" if reason else "reject_goal")
        self.rejected_goals += 1

    def stop(self) -> EpisodeMetrics:
        """The agent decides to stop: the episode ends and is scored."""
        self._require_running("stop")
        return self.end("stop")

    def end(self, end_reason: str) -> EpisodeMetrics:
        """End the running episode for end_reason (stop, max_steps, new_episode, shutdown)."""
        self._require_running("end")
        self.last_result = self.result(end_reason)
        self._done = True
        return self.last_result

    def distance_to_goal(self, point) -> float:
        """Geodesic distance from a point to the goal (Euclidean where the floor has no path)."""
        if self._free:
            raise NoGoalError(f"free episode {self._episode.episode_id} has no goal")
        d = float(np.asarray(self._goal_field.distance(np.asarray(point, dtype=np.float64))).reshape(-1)[0])
        if math.isfinite(d):
            return d
        return float(np.linalg.norm(np.asarray(point, dtype=np.float64) - self._goal))

    def result(self, end_reason: str) -> EpisodeMetrics:
        """The measures of the episode so far (ended or not)."""
        if self._episode is None:
            raise EpisodeNotRunningError("result: no episode has been started")
        if (not self._done or self.last_result is None) and self._free:
            nan = float("nan")
            points = self.trajectory
            episode = self._episode
            return EpisodeMetrics(
                episode_id=episode.episode_id, scene_id=str(episode.scene_id),
                scene_category=str(episode.scene_category), end_reason=end_reason, success=False,
                oracle_success=False, trajectory_length=trajectory_length(points),
                navigation_error=nan, spl=nan, ndtw=nan, sdtw=nan, collisions=self.collisions,
                steps=self.steps, rejected_goals=self.rejected_goals,
                clipped_goals=self.clipped_goals, trajectory=points.tolist())
        if not self._done or self.last_result is None:
            episode = self._episode
            reference = episode.gt_locations if episode.gt_locations is not None else episode.reference_path
            return compute_metrics(
                self.trajectory, episode.goal_position, reference, episode.geodesic_distance,
                episode_id=episode.episode_id, scene_id=episode.scene_id,
                scene_category=episode.scene_category, end_reason=end_reason,
                distance_to_goal=self.distance_to_goal, success_distance=episode.success_radius,
                collisions=self.collisions, steps=self.steps, rejected_goals=self.rejected_goals,
                clipped_goals=self.clipped_goals)
        return self.last_result

    def oracle(self, pose=None, radius: float = 0.5):
        """The geodesic expert's waypoint from pose (default: the agent's pose)."""
        if self._episode is None:
            raise EpisodeNotRunningError("oracle: no episode has been started")
        if self._free:
            raise NoGoalError(f"free episode {self._episode.episode_id} has no goal: no oracle waypoint")
        query = self._pose if pose is None else tuple(float(v) for v in pose)
        if len(query) != 4 or not all(math.isfinite(v) for v in query):
            raise ValueError(f"pose must be a finite (x, y, z, yaw), got {pose!r}")
        return self._oracle.waypoint(query, radius)
