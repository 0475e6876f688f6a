"""R2R-CE / VLN-CE episode files: reading, writing and the Habitat <-> scene frame conversion.

File format (VLN-CE, jacobkrantz/VLN-CE): ``{split}.json.gz`` holds ``{"episodes": [...],
"instruction_vocab": {"word_list": [...]}}``; each episode has ``episode_id``, ``trajectory_id``,
``scene_id`` (a scene file path relative to the scenes directory), ``start_position`` [x, y, z],
``start_rotation`` [x, y, z, w], ``info.geodesic_distance``, ``goals[{position, radius}]``,
``instruction{instruction_text, instruction_tokens}`` and ``reference_path``. The ground truth
``{split}_gt.json.gz`` maps episode_id -> {locations, actions}. Extra episode keys (our
``scene_category``, ``max_steps``) are kept and written back; real files simply lack them.

Coordinates. Files are in the Habitat convention: y up, and an agent with the identity rotation
looks along -z. Our scene frame is z up with yaw counter-clockwise from +x. The one conversion,
used for every position, path and rotation in this module:

    habitat (x, y, z)  ->  ours (x, -z, y)          ours (x, y, z)  ->  habitat (x, z, -y)
    habitat rotation q ->  ours yaw = heading of q applied to (0, 0, -1), i.e. theta + pi/2 for a
                           rotation by theta about +y;  yaw -> q = rotation by (yaw - pi/2) about +y

Positions round-trip bit for bit (a swap and a negation); yaw round-trips to float precision.
"""
from __future__ import annotations

import gzip
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator, Sequence

import numpy as np

PAD_TOKEN = "<PAD>"
UNK_TOKEN = "<UNK>"
DEFAULT_SUCCESS_RADIUS = 3.0

_KNOWN_KEYS = {"episode_id", "trajectory_id", "scene_id", "start_position", "start_rotation", "info",
               "goals", "instruction", "reference_path", "scene_category", "max_steps"}


class R2RFormatError(ValueError):
    """A malformed R2R-CE file: the message names the file, the episode and the key."""


# ---------------------------------------------------------------- coordinate conversion

def habitat_to_position(point) -> np.ndarray:
    """Habitat y-up [x, y, z] -> scene z-up [x, -z, y]."""
    p = np.asarray(point, dtype=np.float64)
    if p.shape[-1] != 3:
        raise ValueError(f"a position needs 3 coordinates, got shape {p.shape}")
    return np.stack([p[..., 0], -p[..., 2], p[..., 1]], axis=-1)


def position_to_habitat(point) -> np.ndarray:
    """Scene z-up [x, y, z] -> Habitat y-up [x, z, -y] (inverse of habitat_to_position)."""
    p = np.asarray(point, dtype=np.float64)
    if p.shape[-1] != 3:
        raise ValueError(f"a position needs 3 coordinates, got shape {p.shape}")
    return np.stack([p[..., 0], p[..., 2], -p[..., 1]], axis=-1)


def habitat_rotation_to_yaw(quaternion) -> float:
    """Habitat [x, y, z, w] agent rotation -> our yaw: the heading of the rotated -z (look) axis."""
    q = np.asarray(quaternion, dtype=np.float64)
    if q.shape != (4,) or not np.all(np.isfinite(q)) or np.linalg.norm(q) == 0.0:
        raise ValueError(f"start_rotation must be a finite non-zero [x, y, z, w] quaternion, got {quaternion!r}")
    q = q / np.linalg.norm(q)
    u, w = q[:3], q[3]
    look = np.array([0.0, 0.0, -1.0])
    t = 2.0 * np.cross(u, look)
    forward = look + w * t + np.cross(u, t)
    ours = habitat_to_position(forward)
    if math.hypot(ours[0], ours[1]) < 1e-9:
        raise ValueError(f"rotation {quaternion!r} points the agent straight up or down: no heading")
    return math.atan2(ours[1], ours[0])


def yaw_to_habitat_rotation(yaw: float) -> list[float]:
    """Our yaw -> Habitat [x, y, z, w]: a rotation by (yaw - pi/2) about the Habitat up axis +y."""
    theta = math.remainder(float(yaw) - math.pi / 2.0, 2.0 * math.pi)
    return [0.0, math.sin(theta / 2.0), 0.0, math.cos(theta / 2.0)]


# ---------------------------------------------------------------- vocabulary

def tokenize(text: str) -> list[str]:
    """Lower-case words; punctuation dropped (the R2R tokenisation keeps words only)."""
    return re.findall(r"[a-z0-9]+(?:'[a-z]+)?", text.lower())


class Vocabulary:
    """instruction_vocab.word_list with <PAD> = 0 and <UNK> = 1."""

    def __init__(self, word_list: Sequence[str]):
        words = list(word_list)
        if len(set(words)) != len(words):
            raise ValueError("word_list contains duplicate words")
        self.word_list = words
        self._index = {w: i for i, w in enumerate(words)}

    @classmethod
    def from_texts(cls, texts) -> "Vocabulary":
        words = sorted({t for text in texts for t in tokenize(text)})
        return cls([PAD_TOKEN, UNK_TOKEN] + [w for w in words if w not in (PAD_TOKEN, UNK_TOKEN)])

    def encode(self, text: str) -> list[int]:
        unknown = self._index.get(UNK_TOKEN, 0)
        return [self._index.get(t, unknown) for t in tokenize(text)]

    def decode(self, tokens) -> list[str]:
        return [self.word_list[i] for i in tokens if 0 <= i < len(self.word_list)
                and self.word_list[i] != PAD_TOKEN]

    def __len__(self) -> int:
        return len(self.word_list)

    def __eq__(self, other) -> bool:
        return isinstance(other, Vocabulary) and self.word_list == other.word_list


# ---------------------------------------------------------------- episodes

@dataclass(eq=False)
class Episode:
    """One R2R-CE episode in our z-up scene frame.

    scene_id is the scene's name (the file stem); scene_file is the path written in the file,
    relative to the scenes directory (R2R-CE style, e.g. "mp3d/X/X.glb").
    """

    episode_id: str
    trajectory_id: str
    scene_id: str
    start_position: np.ndarray
    start_yaw: float
    goal_position: np.ndarray
    success_radius: float
    geodesic_distance: float
    instruction: str
    instruction_tokens: list[int]
    reference_path: np.ndarray
    scene_category: str = ""
    gt_locations: np.ndarray | None = None
    gt_actions: list[int] | None = None
    scene_file: str = ""
    max_steps: int | None = None
    extra: dict = field(default_factory=dict)

    def __post_init__(self):
        self.episode_id = str(self.episode_id)
        self.trajectory_id = str(self.trajectory_id)
        self.start_position = np.asarray(self.start_position, dtype=np.float64).reshape(3)
        self.goal_position = np.asarray(self.goal_position, dtype=np.float64).reshape(3)
        self.reference_path = np.asarray(self.reference_path, dtype=np.float64).reshape(-1, 3)
        if self.gt_locations is not None:
            self.gt_locations = np.asarray(self.gt_locations, dtype=np.float64).reshape(-1, 3)
        self.start_yaw = float(self.start_yaw)
        if not self.scene_file:
            self.scene_file = f"{self.scene_id}/{self.scene_id}.glb"

    def __eq__(self, other) -> bool:
        if not isinstance(other, Episode):
            return NotImplemented
        arrays = ("start_position", "goal_position", "reference_path")
        for name in arrays:
            if not np.array_equal(getattr(self, name), getattr(other, name)):
                return False
        if (self.gt_locations is None) != (other.gt_locations is None):
            return False
        if self.gt_locations is not None and not np.array_equal(self.gt_locations, other.gt_locations):
            return False
        plain = ("episode_id", "trajectory_id", "scene_id", "start_yaw", "success_radius",
                 "geodesic_distance", "instruction", "instruction_tokens", "scene_category",
                 "gt_actions", "scene_file", "max_steps", "extra")
        return all(getattr(self, n) == getattr(other, n) for n in plain)


def _id_for_file(value: str):
    """R2R-CE ids are integers; keep ours as integers when they are."""
    return int(value) if re.fullmatch(r"-?[0-9]+", value) else value


def _floats(array) -> list:
    return np.asarray(array, dtype=np.float64).tolist()


def episode_to_habitat(episode: Episode, vocab: Vocabulary | None = None) -> dict:
    """The R2R-CE JSON object of an episode (Habitat frame)."""
    tokens = list(episode.instruction_tokens)
    if not tokens and vocab is not None:
        tokens = vocab.encode(episode.instruction)
    data = {
        "episode_id": _id_for_file(episode.episode_id),
        "trajectory_id": _id_for_file(episode.trajectory_id),
        "scene_id": episode.scene_file,
        "start_position": _floats(position_to_habitat(episode.start_position)),
        "start_rotation": yaw_to_habitat_rotation(episode.start_yaw),
        "info": {"geodesic_distance": float(episode.geodesic_distance)},
        "goals": [{"position": _floats(position_to_habitat(episode.goal_position)),
                   "radius": float(episode.success_radius)}],
        "instruction": {"instruction_text": episode.instruction, "instruction_tokens": tokens},
        "reference_path": _floats(position_to_habitat(episode.reference_path)),
    }
    if episode.scene_category:
        data["scene_category"] = episode.scene_category
    if episode.max_steps is not None:
        data["max_steps"] = int(episode.max_steps)
    data.update(episode.extra)
    return data


class _Reader:
    """Key access with errors that say which file, which episode and which key."""

    def __init__(self, path: Path):
        self.path = path

    def fail(self, where: str, message: str):
        raise R2RFormatError(f"{self.path}: {where}: {message}")

    def get(self, obj, key: str, where: str, kind=None):
        if not isinstance(obj, dict):
            self.fail(where, f"expected an object holding {key!r}, got {type(obj).__name__}")
        if key not in obj:
            self.fail(where, f"missing key {key!r}")
        value = obj[key]
        if kind is not None and not isinstance(value, kind):
            self.fail(where, f"key {key!r} should be {getattr(kind, '__name__', kind)}, got {type(value).__name__}")
        return value

    def points(self, value, key: str, where: str, single: bool) -> np.ndarray:
        try:
            array = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError):
            self.fail(where, f"key {key!r} is not numeric")
        expected = (3,) if single else None
        if (single and array.shape != expected) or (not single and (array.ndim != 2 or array.shape[1] != 3)):
            self.fail(where, f"key {key!r} should be {'[x, y, z]' if single else 'a list of [x, y, z]'}, "
                             f"got shape {array.shape}")
        if not np.all(np.isfinite(array)):
            self.fail(where, f"key {key!r} holds NaN or infinite values")
        return habitat_to_position(array)


def episode_from_habitat(data: dict, reader: _Reader, index: int) -> Episode:
    where = f"episodes[{index}]"
    if isinstance(data, dict) and "episode_id" in data:
        where = f"episodes[{index}] (episode_id {data['episode_id']!r})"
    get = reader.get
    episode_id = get(data, "episode_id", where)
    scene_file = get(data, "scene_id", where, str)
    start = reader.points(get(data, "start_position", where), "start_position", where, single=True)
    try:
        yaw = habitat_rotation_to_yaw(get(data, "start_rotation", where))
    except ValueError as error:
        reader.fail(where, f"key 'start_rotation': {error}")
    goals = get(data, "goals", where, list)
    if not goals:
        reader.fail(where, "key 'goals' is empty")
    goal = reader.points(get(goals[0], "position", f"{where} goals[0]"), "position", f"{where} goals[0]", True)
    radius = float(goals[0].get("radius", DEFAULT_SUCCESS_RADIUS) or DEFAULT_SUCCESS_RADIUS)
    info = get(data, "info", where, dict)
    geodesic = float(get(info, "geodesic_distance", f"{where} info"))
    instruction = get(data, "instruction", where, dict)
    text = get(instruction, "instruction_text", f"{where} instruction", str)
    tokens = [int(t) for t in instruction.get("instruction_tokens", [])]
    reference = reader.points(get(data, "reference_path", where), "reference_path", where, single=False)
    max_steps = data.get("max_steps")
    return Episode(
        episode_id=str(episode_id), trajectory_id=str(data.get("trajectory_id", episode_id)),
        scene_id=Path(scene_file).stem, start_position=start, start_yaw=yaw, goal_position=goal,
        success_radius=radius, geodesic_distance=geodesic, instruction=text, instruction_tokens=tokens,
        reference_path=reference, scene_category=str(data.get("scene_category", "")),
        scene_file=scene_file, max_steps=None if max_steps is None else int(max_steps),
        extra={k: v for k, v in data.items() if k not in _KNOWN_KEYS})


# ---------------------------------------------------------------- datasets

@dataclass
class GroundTruth:
    """The `{split}_gt.json.gz` entry of an episode, positions in our frame."""

    locations: np.ndarray
    actions: list[int]

    def __eq__(self, other) -> bool:
        return (isinstance(other, GroundTruth) and np.array_equal(self.locations, other.locations)
                and self.actions == other.actions)


@dataclass
class R2RDataset:
    """The episodes of one split, their vocabulary and ground truth."""

    episodes: list[Episode]
    vocab: Vocabulary | None = None
    gt: dict[str, GroundTruth] = field(default_factory=dict)
    scenes_dir: Path | None = None
    path: Path | None = None

    def __post_init__(self):
        self._by_id = {}
        for episode in self.episodes:
            if episode.episode_id in self._by_id:
                raise ValueError(f"duplicate episode_id {episode.episode_id!r}")
            self._by_id[episode.episode_id] = episode

    def __len__(self) -> int:
        return len(self.episodes)

    def __iter__(self) -> Iterator[Episode]:
        return iter(self.episodes)

    def __contains__(self, episode_id) -> bool:
        return str(episode_id) in self._by_id

    def get(self, episode_id) -> Episode:
        """The episode with this id; KeyError naming the id when there is none."""
        try:
            return self._by_id[str(episode_id)]
        except KeyError:
            raise KeyError(f"no episode with episode_id {episode_id!r} in {self.path or 'this dataset'}") from None

    @property
    def episode_ids(self) -> list[str]:
        return [e.episode_id for e in self.episodes]

    def scene_path(self, episode: Episode) -> Path:
        """The scene file of an episode: scene_file under scenes_dir (or as written when absolute)."""
        path = Path(episode.scene_file)
        if path.is_absolute() or self.scenes_dir is None:
            return path
        return Path(self.scenes_dir) / path


def gt_path_for(path: Path) -> Path:
    """`{split}.json.gz` -> `{split}_gt.json.gz` beside it."""
    name = path.name
    for suffix in (".json.gz", ".json"):
        if name.endswith(suffix):
            return path.with_name(name[: -len(suffix)] + "_gt" + suffix)
    raise ValueError(f"{path}: an R2R-CE file name ends with .json.gz or .json")


def _read_json(path: Path):
    try:
        if path.name.endswith(".gz"):
            with gzip.open(path, "rt", encoding="utf-8") as f:
                return json.load(f)
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise R2RFormatError(f"{path}: no such file") from None
    except (OSError, json.JSONDecodeError, UnicodeDecodeError) as error:
        raise R2RFormatError(f"{path}: not a readable JSON(.gz) file: {error}") from None


def _write_json(path: Path, data) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(data, separators=(",", ":")).encode("utf-8")
    if path.name.endswith(".gz"):
        # mtime 0 keeps regenerated files byte-identical
        with open(path, "wb") as raw, gzip.GzipFile(fileobj=raw, mode="wb", mtime=0) as f:
            f.write(text)
    else:
        path.write_bytes(text)


def default_scenes_dir(path: Path) -> Path | None:
    """Our layout <root>/episodes/<split>/<split>.json.gz keeps scenes in <root>/scenes."""
    candidate = path.resolve().parent.parent.parent / "scenes"
    return candidate if candidate.is_dir() else None


def split_path(dataset_dir, split: str) -> Path:
    """<dataset_dir>/episodes/<split>/<split>.json.gz: a split's file in a dataset directory."""
    return Path(dataset_dir) / "episodes" / split / f"{split}.json.gz"


def load_r2r(path, scenes_dir=None, gt_path=None) -> R2RDataset:
    """Read an R2R-CE `{split}.json.gz` (and `{split}_gt.json.gz` beside it when present)."""
    path = Path(path)
    reader = _Reader(path)
    data = _read_json(path)
    episodes_raw = reader.get(data, "episodes", "top level", list)
    episodes = [episode_from_habitat(e, reader, i) for i, e in enumerate(episodes_raw)]
    vocab = None
    if "instruction_vocab" in data:
        words = reader.get(data["instruction_vocab"], "word_list", "instruction_vocab", list)
        vocab = Vocabulary(words)
    gt_file = Path(gt_path) if gt_path is not None else gt_path_for(path)
    gt: dict[str, GroundTruth] = {}
    if gt_path is not None or gt_file.exists():
        gt_reader = _Reader(gt_file)
        gt_data = _read_json(gt_file)
        if not isinstance(gt_data, dict):
            gt_reader.fail("top level", "expected an object mapping episode_id -> {locations, actions}")
        for key, entry in gt_data.items():
            where = f"episode_id {key!r}"
            locations = gt_reader.points(gt_reader.get(entry, "locations", where), "locations", where, False)
            actions = [int(a) for a in entry.get("actions", [])]
            gt[str(key)] = GroundTruth(locations, actions)
    for episode in episodes:
        if episode.episode_id in gt:
            episode.gt_locations = gt[episode.episode_id].locations
            episode.gt_actions = gt[episode.episode_id].actions
    if scenes_dir is None:
        scenes_dir = default_scenes_dir(path)
    return R2RDataset(episodes, vocab, gt, None if scenes_dir is None else Path(scenes_dir), path)


def save_r2r(dataset: R2RDataset, path) -> Path:
    """Write `{split}.json.gz` and, when there is ground truth, `{split}_gt.json.gz` (Habitat frame)."""
    path = Path(path)
    vocab = dataset.vocab or Vocabulary.from_texts(e.instruction for e in dataset.episodes)
    episodes = [episode_to_habitat(e, vocab) for e in dataset.episodes]
    _write_json(path, {"episodes": episodes, "instruction_vocab": {"word_list": vocab.word_list}})
    gt = dict(dataset.gt)
    for episode in dataset.episodes:
        if episode.episode_id not in gt and episode.gt_locations is not None:
            gt[episode.episode_id] = GroundTruth(episode.gt_locations, list(episode.gt_actions or []))
    if gt:
        _write_json(gt_path_for(path), {
            key: {"locations": _floats(position_to_habitat(g.locations)), "actions": list(g.actions)}
            for key, g in gt.items()})
    return path


# ---------------------------------------------------------------- discrete ground-truth actions

STOP, MOVE_FORWARD, TURN_LEFT, TURN_RIGHT = 0, 1, 2, 3


def discrete_actions(path, start_yaw: float, forward_step: float = 0.25,
                     turn_angle: float = math.radians(15.0)) -> list[int]:
    """VLN-CE action ids (0 stop, 1 forward 0.25 m, 2 left 15 deg, 3 right 15 deg) that follow a path:
    turn to face each next point, then walk its length in forward steps, then stop."""
    points = np.asarray(path, dtype=np.float64).reshape(-1, 3)
    actions: list[int] = []
    heading = float(start_yaw)
    carried = 0.0
    for a, b in zip(points[:-1], points[1:]):
        delta = b[:2] - a[:2]
        length = float(np.hypot(*delta))
        if length < 1e-6:
            continue
        change = math.remainder(math.atan2(delta[1], delta[0]) - heading, 2.0 * math.pi)
        turns = int(round(change / turn_angle))
        actions.extend([TURN_LEFT if turns > 0 else TURN_RIGHT] * abs(turns))
        heading += turns * turn_angle
        carried += length
        steps = int((carried + 1e-9) // forward_step)
        actions.extend([MOVE_FORWARD] * steps)
        carried -= steps * forward_step
    actions.append(STOP)
    return actions
