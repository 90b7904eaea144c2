"""Object catalogs: the YAML format of DESIGN.md, validated, and bodies built from it."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pybullet as p
import pybullet_data

from graspcycle.config import from_dict, load_yaml
from graspcycle.errors import GraspcycleError

SHAPES = ("box", "cylinder", "compound", "urdf")


@dataclasses.dataclass
class PartSpec:
    shape: str
    size: list[float]
    offset: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0, 0.0])


@dataclasses.dataclass
class ObjectSpec:
    name: str
    shape: str
    size: list[float] | None = None  # box: full extents; cylinder: [radius, length]
    mass: float = 0.1
    friction: float = 1.0
    color: list[float] = dataclasses.field(default_factory=lambda: [0.8, 0.1, 0.1, 1.0])
    lying: bool = True  # cylinders: axis parallel to the table
    parts: list[PartSpec] | None = None  # compound
    path: str | None = None  # urdf: relative to pybullet_data, or absolute
    scale: float = 1.0

    @property
    def length(self) -> float:
        """Longest horizontal extent in metres (what must not meet the fingers end-on)."""
        if self.shape == "box":
            return max(self.size[0], self.size[1])
        if self.shape == "cylinder":
            return self.size[1] if self.lying else 2 * self.size[0]
        if self.shape == "compound":
            return max(
                max(abs(q.offset[0]) + q.size[0] / 2, abs(q.offset[1]) + q.size[1] / 2) * 2
                for q in self.parts
            )
        return math.nan

    @property
    def long_axis_is_y(self) -> bool:
        """A box given as [short, long, h] has its long axis along local y."""
        return self.shape == "box" and self.size[1] > self.size[0]

    @property
    def height(self) -> float:
        """Height of the resting object's top above the table, in metres (nan for URDF)."""
        if self.shape == "box":
            return self.size[2]
        if self.shape == "cylinder":
            return 2 * self.size[0] if self.lying else self.size[1]
        if self.shape == "compound":
            return max(q.size[2] / 2 + q.offset[2] for q in self.parts) - min(
                q.offset[2] - q.size[2] / 2 for q in self.parts)
        return math.nan


@dataclasses.dataclass
class CatalogFile:
    objects: list[ObjectSpec]


@dataclasses.dataclass
class Catalog:
    objects: list[ObjectSpec]
    source: str = ""

    def __len__(self) -> int:
        return len(self.objects)

    def to_dict(self) -> dict:
        return {"source": self.source, "objects": [dataclasses.asdict(o) for o in self.objects]}


def load_catalog(path: str | Path) -> Catalog:
    """Read and validate an object catalog YAML file."""
    data = load_yaml(path)
    raw = data.get("objects")
    if not isinstance(raw, list) or not raw:
        raise GraspcycleError(f"{path}: 'objects' must be a non-empty list")
    objects = []
    for i, entry in enumerate(raw):
        where = f"{path}: objects[{i}]"
        if isinstance(entry, dict) and isinstance(entry.get("parts"), list):
            entry = dict(entry, parts=[from_dict(PartSpec, q, f"{where}.parts[{j}]")
                                       for j, q in enumerate(entry["parts"])])
        spec = from_dict(ObjectSpec, entry, where)
        validate_object(spec, where)
        objects.append(spec)
    names = [o.name for o in objects]
    if len(set(names)) != len(names):
        raise GraspcycleError(f"{path}: object names must be unique")
    return Catalog(objects=objects, source=str(path))


def validate_object(spec: ObjectSpec, where: str) -> None:
    if spec.shape not in SHAPES:
        raise GraspcycleError(
            f"{where}: unknown shape {spec.shape!r}; use one of {', '.join(SHAPES)}")
    if spec.mass <= 0 or spec.friction <= 0 or spec.scale <= 0:
        raise GraspcycleError(f"{where}: mass, friction and scale must be positive")
    if len(spec.color) != 4:
        raise GraspcycleError(f"{where}: color must be [r, g, b, a]")
    if spec.shape in ("box", "cylinder"):
        _check_size(spec.shape, spec.size, where)
    elif spec.shape == "compound":
        if not spec.parts:
            raise GraspcycleError(f"{where}: a compound object needs 'parts'")
        for part in spec.parts:
            if part.shape not in ("box", "cylinder"):
                raise GraspcycleError(f"{where}: compound parts must be box or cylinder")
            _check_size(part.shape, part.size, where)
    elif spec.shape == "urdf":
        if not spec.path:
            raise GraspcycleError(f"{where}: a urdf object needs 'path'")
        if resolve_urdf(spec.path) is None:
            raise GraspcycleError(f"{where}: URDF file not found: {spec.path}")


def _check_size(shape: str, size: list[float] | None, where: str) -> None:
    expected = 3 if shape == "box" else 2
    if size is None or len(size) != expected:
        raise GraspcycleError(f"{where}: a {shape} needs 'size' with {expected} numbers")
    if any(not isinstance(s, int | float) or s <= 0 for s in size):
        raise GraspcycleError(f"{where}: sizes must be positive numbers, got {size}")


def resolve_urdf(path: str) -> Path | None:
    for candidate in (Path(path), Path(pybullet_data.getDataPath()) / path):
        if candidate.is_file():
            return candidate
    return None


def _shape_args(shape: str, size: list[float], lying: bool) -> tuple[dict, dict, list[float]]:
    """Collision and visual kwargs, and the local orientation of the shape."""
    if shape == "box":
        half = [s / 2 for s in size]
        return ({"shapeType": p.GEOM_BOX, "halfExtents": half},
                {"shapeType": p.GEOM_BOX, "halfExtents": half}, [0, 0, 0, 1])
    radius, length = size
    quat = list(p.getQuaternionFromEuler([0, math.pi / 2, 0])) if lying else [0, 0, 0, 1]
    return ({"shapeType": p.GEOM_CYLINDER, "radius": radius, "height": length},
            {"shapeType": p.GEOM_CYLINDER, "radius": radius, "length": length}, quat)


def create_body(spec: ObjectSpec, client: int) -> int:
    """Build the PyBullet body of an object at the origin; the caller places it."""
    if spec.shape == "urdf":
        body = p.loadURDF(str(resolve_urdf(spec.path)), globalScaling=spec.scale,
                          physicsClientId=client)
    elif spec.shape == "compound":
        body = _create_compound(spec, client)
    else:
        col, vis, quat = _shape_args(spec.shape, spec.size, spec.lying)
        col_id = p.createCollisionShape(**col, collisionFrameOrientation=quat,
                                        physicsClientId=client)
        vis_id = p.createVisualShape(**vis, rgbaColor=spec.color, visualFrameOrientation=quat,
                                     physicsClientId=client)
        body = p.createMultiBody(spec.mass, col_id, vis_id, physicsClientId=client)
    p.changeDynamics(body, -1, lateralFriction=spec.friction, spinningFriction=0.001,
                     rollingFriction=0.0005, physicsClientId=client)
    if spec.shape != "urdf":
        p.changeVisualShape(body, -1, rgbaColor=spec.color, physicsClientId=client)
    return body


def _create_compound(spec: ObjectSpec, client: int) -> int:
    cols, viss, quats, offsets = [], [], [], []
    for part in spec.parts:
        col, vis, quat = _shape_args(part.shape, part.size, spec.lying)
        cols.append(p.createCollisionShape(**col, physicsClientId=client))
        viss.append(p.createVisualShape(**vis, rgbaColor=spec.color, physicsClientId=client))
        quats.append(quat)
        offsets.append(part.offset)
    # PyBullet needs a base; the first part is the base, the others are fixed links.
    n = len(cols) - 1
    return p.createMultiBody(
        spec.mass / len(cols), cols[0], viss[0], basePosition=[0, 0, 0],
        baseOrientation=[0, 0, 0, 1],
        linkMasses=[spec.mass / len(cols)] * n, linkCollisionShapeIndices=cols[1:],
        linkVisualShapeIndices=viss[1:], linkPositions=offsets[1:], linkOrientations=quats[1:],
        linkInertialFramePositions=[[0, 0, 0]] * n,
        linkInertialFrameOrientations=[[0, 0, 0, 1]] * n, linkParentIndices=[0] * n,
        linkJointTypes=[p.JOINT_FIXED] * n, linkJointAxis=[[0, 0, 1]] * n,
        physicsClientId=client,
    )
