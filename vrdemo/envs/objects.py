"""Object kinds of the grasp scenes: the three primitives and custom object files.

A custom object is an MJCF file with one body named "object" holding its geoms
(primitives or meshes) in the object's frame, +z up when it rests on a surface,
and a `<custom><text name="vrdemo_type" data="cube|cylinder|sphere"/></custom>`
element naming the primitive type it is reported as in the observation's
one-hot (the paper's observation has only those three). docs/envs.md has an
example. Custom objects keep their size; their mass is drawn from the spawn
range like the primitives', the inertia scaled accordingly.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from vrdemo.config import ConfigError

PRIMITIVE_TYPES = ("cube", "cylinder", "sphere")


@dataclass
class ObjectKind:
    """One kind of object that a scene can activate."""

    name: str  # "cube", "cylinder", "sphere", or the custom file's stem
    type_index: int  # index into PRIMITIVE_TYPES for the one-hot
    source: (
        str  # "primitive", "shape" (a procedural family, vrdemo.envs.shapes) or the path of the custom file
    )
    # For custom objects: fixed geometry measured at load time.
    half_extents: np.ndarray | None = None  # (3,) bounding-box half sizes in the object frame
    center: np.ndarray | None = None  # (3,) bounding-box centre in the object frame
    unit_inertia: np.ndarray | None = None  # (3,) principal inertia per kg
    inertia_pos: np.ndarray | None = None  # (3,) centre of mass in the object frame
    inertia_quat: np.ndarray | None = None  # (4,) principal axes in the object frame
    # The direction (object frame, unit) of the part that, pointing at the palm, makes the paper's "awkward"
    # pose (section IV-A: a bottle's neck, a hammer's handle); None where the object has no such part.
    awkward_axis: np.ndarray | None = None

    @property
    def is_primitive(self) -> bool:
        return self.source == "primitive"

    @property
    def is_shape(self) -> bool:
        return self.source == "shape"


def size_cylinder(
    model: mujoco.MjModel, geom: int, body: int, radius: float, half_length: float, mass: float
) -> None:
    """Resize a compiled model's cylinder geom in place: size, bounds and its body's inertia (solid, `mass`)."""
    model.geom_size[geom] = [radius, half_length, 0]
    model.geom_rbound[geom] = np.hypot(radius, half_length)
    model.geom_aabb[geom] = [0, 0, 0, radius, radius, half_length]
    side = mass * (3 * radius * radius + (2 * half_length) ** 2) / 12
    model.body_inertia[body] = [side, side, 0.5 * mass * radius * radius]


_BOX_SIGNS = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)


def object_box(
    model: mujoco.MjModel, data: mujoco.MjData, body: int, geoms: list[int]
) -> tuple[np.ndarray, np.ndarray]:
    """The body-frame bounding box (low, high corners) of `geoms`. A mesh geom is measured from its vertices:
    MuJoCo frames a mesh in its principal axes, so its own box, rotated back, would overstate the object."""
    body_rot, body_pos = data.xmat[body].reshape(3, 3), data.xpos[body]
    points = []
    for g in geoms:
        mesh = model.geom_dataid[g]
        if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH and mesh >= 0:
            start = model.mesh_vertadr[mesh]
            local = model.mesh_vert[start : start + model.mesh_vertnum[mesh]].astype(float)
        else:
            aabb = model.geom_aabb[g]
            local = aabb[:3] + _BOX_SIGNS * aabb[3:]
        world = data.geom_xpos[g] + local @ data.geom_xmat[g].reshape(3, 3).T
        points.append((world - body_pos) @ body_rot)
    points = np.concatenate(points)
    return points.min(0), points.max(0)


def load_custom_object(path: str | Path) -> tuple[mujoco.MjSpec, ObjectKind]:
    """Read a custom object file; raise ConfigError naming the file on any problem."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: object file not found")
    try:
        spec = mujoco.MjSpec.from_file(str(path))
    except Exception as exc:  # mujoco raises ValueError with the parser's message
        raise ConfigError(f"{path}: not a valid MJCF object file: {exc}") from None
    body = spec.body("object")
    if body is None:
        raise ConfigError(f"{path}: needs a body named 'object' holding the object's geoms")
    text = spec.text("vrdemo_type")
    if text is None or text.data not in PRIMITIVE_TYPES:
        raise ConfigError(
            f'{path}: needs <custom><text name="vrdemo_type" data="cube|cylinder|sphere"/></custom> '
            "naming the type reported in the observation"
        )
    try:
        model = spec.compile()
    except Exception as exc:
        raise ConfigError(f"{path}: does not compile: {exc}") from None
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    bid = model.body("object").id
    geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] == bid]
    if not geoms:
        raise ConfigError(f"{path}: body 'object' has no geoms")
    lo, hi = object_box(model, data, bid, geoms)
    awkward_axis = _awkward_axis(spec, path)
    mass = float(model.body_mass[bid])
    if mass <= 0:
        raise ConfigError(f"{path}: the object's geoms give it no mass")
    kind = ObjectKind(
        name=path.stem,
        type_index=PRIMITIVE_TYPES.index(text.data),
        source=str(path),
        half_extents=(hi - lo) / 2,
        center=(hi + lo) / 2,
        unit_inertia=model.body_inertia[bid] / mass,
        inertia_pos=model.body_ipos[bid].copy(),
        inertia_quat=model.body_iquat[bid].copy(),
        awkward_axis=awkward_axis,
    )
    return spec, kind


def _awkward_axis(spec: mujoco.MjSpec, path: Path) -> np.ndarray | None:
    """`<custom><numeric name="vrdemo_awkward_axis" data="x y z"/></custom>`, made unit; None if absent."""
    numeric = spec.numeric("vrdemo_awkward_axis")
    if numeric is None:
        return None
    axis = np.asarray(numeric.data, float)
    if axis.shape != (3,) or not np.all(np.isfinite(axis)) or np.linalg.norm(axis) < 1e-9:
        raise ConfigError(
            f"{path}: vrdemo_awkward_axis needs 3 finite values, not all zero, got {list(axis)}"
        )
    return axis / np.linalg.norm(axis)
