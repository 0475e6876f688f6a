"""Scenes: a z-up triangle mesh with per-face colours plus optional semantic annotations.

Annotations (rooms, objects, doors, staircases, floor levels) live in ``<scene_id>.json``
beside the mesh file, so any third-party mesh loads the same way without them.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import trimesh

GREY = np.array([128, 128, 128, 255], dtype=np.uint8)

# glTF / Habitat / Matterport meshes are y-up: (x, y, z)_y-up -> (x, -z, y)_z-up is a +90 deg
# rotation about x. Episode coordinates use the same mapping (tasks/episode.py).
Y_UP_TO_Z_UP = np.array(
    [[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, -1.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
)

UP_AXES = ("auto", "z", "y")


class SceneLoadError(ValueError):
    """A scene file is missing, unreadable or holds no triangles."""

    def __init__(self, path, reason: str):
        self.path = Path(path)
        self.reason = reason
        super().__init__(f"cannot load scene {self.path}: {reason}")


def _point_in_polygon(x: float, y: float, polygon) -> bool:
    inside = False
    n = len(polygon)
    for i in range(n):
        x0, y0 = polygon[i]
        x1, y1 = polygon[(i + 1) % n]
        if (y0 > y) != (y1 > y):
            x_cross = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
            if x < x_cross:
                inside = not inside
    return inside


@dataclass
class Room:
    id: str
    type: str
    level: int
    polygon: list  # [[x, y], ...] counter-clockwise, metres
    floor_z: float
    height: float = 2.6  # floor to ceiling

    def contains(self, point, tolerance: float = 0.3) -> bool:
        """True when the point lies over the polygon between floor and ceiling."""
        x, y, z = float(point[0]), float(point[1]), float(point[2])
        if not (self.floor_z - tolerance <= z <= self.floor_z + self.height):
            return False
        return _point_in_polygon(x, y, self.polygon)

    @property
    def centroid(self) -> np.ndarray:
        p = np.asarray(self.polygon, dtype=float)
        return np.array([p[:, 0].mean(), p[:, 1].mean(), self.floor_z])

    @property
    def area(self) -> float:
        p = np.asarray(self.polygon, dtype=float)
        x, y = p[:, 0], p[:, 1]
        return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


@dataclass
class SceneObject:
    id: str
    type: str
    colour: list  # [r, g, b] 0-255
    room: str
    position: list  # centre of the bounding box [x, y, z]
    size: list  # full extents [sx, sy, sz] in the object's own frame
    yaw: float = 0.0  # rotation of the object frame about z

    def distance_to(self, point) -> float:
        """Euclidean distance from a point to the object's (rotated) bounding box."""
        d = np.asarray(point, dtype=float)[:3] - np.asarray(self.position, dtype=float)
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        local = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]])
        outside = np.maximum(np.abs(local) - 0.5 * np.asarray(self.size, dtype=float), 0.0)
        return float(np.linalg.norm(outside))


@dataclass
class Door:
    id: str
    rooms: list  # [room_id, room_id]
    position: list  # centre of the opening at floor height [x, y, z]
    width: float


@dataclass
class Staircase:
    id: str
    from_level: int
    to_level: int
    bottom: list  # centre of the bottom edge of the first step, on the lower floor [x, y, z]
    top: list  # centre of the top edge, on the upper floor [x, y, z]
    width: float
    riser: float = 0.0
    tread: float = 0.0
    num_steps: int = 0


@dataclass
class SceneAnnotations:
    scene_id: str
    category: str
    rooms: list = field(default_factory=list)
    objects: list = field(default_factory=list)
    doors: list = field(default_factory=list)
    stairs: list = field(default_factory=list)
    levels: list = field(default_factory=list)  # floor height of each level, metres

    def room(self, room_id: str) -> Room:
        for r in self.rooms:
            if r.id == room_id:
                return r
        raise KeyError(f"no room {room_id!r} in scene {self.scene_id}")

    def room_at(self, point) -> Room | None:
        """The room whose floor is under the point (highest floor wins where levels stack)."""
        hits = [r for r in self.rooms if r.contains(point)]
        if not hits:
            return None
        return max(hits, key=lambda r: r.floor_z)

    def objects_near(self, point, radius: float) -> list:
        """Objects whose bounding box is within radius of the point, nearest first."""
        if radius < 0:
            raise ValueError(f"radius must be >= 0, got {radius}")
        scored = [(o.distance_to(point), i, o) for i, o in enumerate(self.objects)]
        return [o for d, _, o in sorted(scored, key=lambda t: (t[0], t[1])) if d <= radius]

    def level_of(self, z: float) -> int:
        """Index of the level whose floor is nearest below z (0.5 m tolerance)."""
        if not self.levels:
            return 0
        below = [i for i, h in enumerate(self.levels) if h <= z + 0.5]
        return max(below, key=lambda i: self.levels[i]) if below else 0

    def to_dict(self) -> dict:
        return {
            "scene_id": self.scene_id,
            "category": self.category,
            "up": "z",
            "levels": [float(h) for h in self.levels],
            "rooms": [asdict(r) for r in self.rooms],
            "objects": [asdict(o) for o in self.objects],
            "doors": [asdict(d) for d in self.doors],
            "stairs": [asdict(s) for s in self.stairs],
        }

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=1)

    @classmethod
    def from_dict(cls, data: dict) -> "SceneAnnotations":
        try:
            return cls(
                scene_id=str(data["scene_id"]),
                category=str(data.get("category", "")),
                rooms=[Room(**r) for r in data.get("rooms", [])],
                objects=[SceneObject(**o) for o in data.get("objects", [])],
                doors=[Door(**d) for d in data.get("doors", [])],
                stairs=[Staircase(**s) for s in data.get("stairs", [])],
                levels=[float(h) for h in data.get("levels", [])],
            )
        except (KeyError, TypeError) as exc:
            raise ValueError(f"malformed scene annotations: {exc}") from exc

    @classmethod
    def from_json(cls, text) -> "SceneAnnotations":
        """From a JSON string or an already parsed dict."""
        return cls.from_dict(json.loads(text) if isinstance(text, (str, bytes)) else text)


@dataclass
class Scene:
    scene_id: str
    mesh: trimesh.Trimesh  # z-up, metres, visual.face_colors set
    annotations: SceneAnnotations | None = None
    path: Path | None = None

    @property
    def face_colours(self) -> np.ndarray:
        return np.asarray(self.mesh.visual.face_colors, dtype=np.uint8)


def _texture_image(material):
    for name in ("baseColorTexture", "image"):
        image = getattr(material, name, None)
        if image is not None:
            return image
    return None


def _material_colour(material) -> np.ndarray | None:
    for name in ("baseColorFactor", "diffuse", "main_color"):
        value = getattr(material, name, None)
        if value is not None:
            c = np.asarray(value, dtype=float).ravel()
            if c.size >= 3:
                if c.max() <= 1.0 and name == "baseColorFactor":
                    c = c * 255.0
                rgba = np.full(4, 255.0)
                rgba[: min(4, c.size)] = c[:4]
                return np.clip(rgba, 0, 255).astype(np.uint8)
    return None


def face_colours_of(mesh: trimesh.Trimesh) -> np.ndarray:
    """RGBA uint8 per face from face colours, vertex colours or the texture at each face's UV centroid."""
    n = len(mesh.faces)
    visual = mesh.visual
    kind = getattr(visual, "kind", None)
    if kind == "face":
        return np.asarray(visual.face_colors, dtype=np.uint8)[:, :4]
    if kind == "vertex":
        vc = np.asarray(visual.vertex_colors, dtype=float)
        return np.round(vc[mesh.faces].mean(axis=1)).astype(np.uint8)[:, :4]
    if kind == "texture":
        material = getattr(visual, "material", None)
        image = _texture_image(material) if material is not None else None
        uv = getattr(visual, "uv", None)
        if image is not None and uv is not None and len(uv) == len(mesh.vertices):
            centroid_uv = np.asarray(uv, dtype=float)[mesh.faces].mean(axis=1)
            colours = trimesh.visual.uv_to_color(centroid_uv, image).astype(float)
            factor = getattr(material, "baseColorFactor", None)
            if factor is not None:
                f = np.asarray(factor, dtype=float).ravel()[:4]
                f = f / 255.0 if f.max() > 1.0 else f
                colours[:, : f.size] *= f
            return np.clip(np.round(colours), 0, 255).astype(np.uint8)[:, :4]
        if material is not None:
            colour = _material_colour(material)
            if colour is not None:
                return np.tile(colour, (n, 1))
    return np.tile(GREY, (n, 1))


def _detect_up(mesh: trimesh.Trimesh) -> str:
    """The axis (y or z) along which most surface area faces: floors and ceilings dominate indoors."""
    normals = np.asarray(mesh.face_normals)
    area = np.asarray(mesh.area_faces)
    per_axis = (np.abs(normals) * area[:, None]).sum(axis=0)
    return "y" if per_axis[1] > per_axis[2] else "z"


def _flatten(loaded) -> trimesh.Trimesh:
    """One Trimesh with face colours from a Trimesh or a scene graph (node transforms applied)."""
    if isinstance(loaded, trimesh.Trimesh):
        parts = [(np.eye(4), loaded)]
    elif isinstance(loaded, trimesh.Scene):
        parts = []
        for node in loaded.graph.nodes_geometry:
            transform, geometry_name = loaded.graph[node]
            geometry = loaded.geometry.get(geometry_name)
            if isinstance(geometry, trimesh.Trimesh):
                parts.append((transform, geometry))
    else:
        parts = []
    meshes = []
    for transform, geometry in parts:
        if len(geometry.faces) == 0:
            continue
        colours = face_colours_of(geometry)
        vertices = trimesh.transform_points(np.asarray(geometry.vertices, dtype=float), transform)
        meshes.append(
            trimesh.Trimesh(vertices=vertices, faces=np.asarray(geometry.faces), face_colors=colours, process=False)
        )
    if not meshes:
        return trimesh.Trimesh()
    if len(meshes) == 1:
        return meshes[0]
    vertices, faces, colours, offset = [], [], [], 0
    for m in meshes:
        vertices.append(m.vertices)
        faces.append(m.faces + offset)
        colours.append(m.visual.face_colors)
        offset += len(m.vertices)
    return trimesh.Trimesh(
        vertices=np.vstack(vertices), faces=np.vstack(faces), face_colors=np.vstack(colours), process=False
    )


def load_scene(path, up: str = "auto") -> Scene:
    """Load any trimesh-readable mesh as a z-up Scene with per-face colours.

    up: "z" (as stored), "y" (rotated y-up -> z-up, e.g. Habitat/MP3D .glb) or "auto" (the
    annotations' "up" field when a <stem>.json is beside the mesh, else the axis most surface
    area faces along).
    """
    if up not in UP_AXES:
        raise ValueError(f"up must be one of {UP_AXES}, got {up!r}")
    path = Path(path)
    if not path.is_file():
        raise SceneLoadError(path, "no such file")
    annotations = None
    annotation_up = None
    json_path = path.with_suffix(".json")
    if json_path.is_file():
        try:
            data = json.loads(json_path.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise SceneLoadError(json_path, f"unreadable annotations: {exc}") from exc
        try:
            annotations = SceneAnnotations.from_dict(data)
        except ValueError as exc:
            raise SceneLoadError(json_path, str(exc)) from exc
        annotation_up = data.get("up")
    try:
        loaded = trimesh.load(str(path), process=False)
    except Exception as exc:  # trimesh raises many unrelated types on bad files
        raise SceneLoadError(path, f"not a readable mesh ({type(exc).__name__}: {exc})") from exc
    mesh = _flatten(loaded)
    if len(mesh.faces) == 0:
        raise SceneLoadError(path, "the file holds no triangles")
    if not np.all(np.isfinite(mesh.vertices)):
        raise SceneLoadError(path, "vertex coordinates are not finite")
    axis = up
    if axis == "auto":
        axis = annotation_up if annotation_up in ("y", "z") else _detect_up(mesh)
    if axis == "y":
        mesh.apply_transform(Y_UP_TO_Z_UP)
    scene_id = annotations.scene_id if annotations is not None else path.stem
    return Scene(scene_id=scene_id, mesh=mesh, annotations=annotations, path=path)


def save_scene(scene: Scene, directory) -> Path:
    """Write <scene_id>.glb (z-up, exact per-face colours) and <scene_id>.json; returns the .glb path."""
    if not scene.scene_id or any(c in scene.scene_id for c in "/\\"):
        raise ValueError(f"scene_id must be a plain file name, got {scene.scene_id!r}")
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    glb = directory / f"{scene.scene_id}.glb"
    # one vertex set per face: glTF stores vertex colours, so shared vertices would blend colours
    mesh = trimesh.Trimesh(
        vertices=scene.mesh.vertices[scene.mesh.faces].reshape(-1, 3),
        faces=np.arange(3 * len(scene.mesh.faces)).reshape(-1, 3),
        process=False,
    )
    mesh.visual.vertex_colors = np.repeat(scene.face_colours, 3, axis=0)
    mesh.export(str(glb))
    annotations = scene.annotations
    if annotations is not None:
        (directory / f"{scene.scene_id}.json").write_text(annotations.to_json())
    scene.path = glb
    return glb
