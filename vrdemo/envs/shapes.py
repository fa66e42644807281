"""Procedural object shapes for the hand stage: families of solids whose sizes are drawn per episode.

Beside the paper's three primitives, a hand-stage env can draw objects from six
families (`HandEnvConfig.objects` names them like any kind):

| family | geoms | parameters | reported as |
|---|---|---|---|
| `box` | 1 box | 3 half sides, each from `shapes.box_half` (aspect ratios up to hi/lo) | cube |
| `rod` | 1 cylinder | radius, half length | cylinder |
| `capsule` | 1 capsule | radius, half length of the straight part | cylinder |
| `ellipsoid` | 1 ellipsoid | 3 semi-axes | sphere |
| `handled` | a box body + a cylinder handle out of its +x face | 3 body half sides, handle radius, half length | cube |
| `ring` | 12 capsules round a circle in the xy plane | circle radius, tube radius | cylinder |

Every family also draws a centre-of-mass shift (3 values, appended to its
parameters): the solid's centre of mass moves by up to `shapes.com_shift` of its
half extent on each axis, as a hidden weight would move it; the inertia about it
is the solid's own. The observation keeps the paper's 38 values: a shape is
reported as the primitive type in the table, with its bounding box.

A family's geoms are fixed at build time (their number and types), so that every
slot's model keeps one size signature; a scene's parameters set their sizes and
placements in the slot's model (`ShapeGeometry`), measured by compiling the
shape alone (about 0.4 ms), which also gives MuJoCo's own mass properties.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import mujoco
import numpy as np

from vrdemo.config import ConfigError, field

RING_SEGMENTS = 12
SHAPE_TYPES = {  # family -> the primitive type it is reported as (the observation's one-hot)
    "box": "cube",
    "rod": "cylinder",
    "capsule": "cylinder",
    "ellipsoid": "sphere",
    "handled": "cube",
    "ring": "cylinder",
}
FAMILIES = tuple(SHAPE_TYPES)
FAMILY_KEYS = {  # family -> its range keys under `shapes`
    "box": ("box_half",),
    "rod": ("rod_radius", "rod_half_length"),
    "capsule": ("capsule_radius", "capsule_half_length"),
    "ellipsoid": ("ellipsoid_semi_axis",),
    "handled": ("handled_body_half", "handle_radius", "handle_half_length"),
    "ring": ("ring_radius", "ring_tube"),
}
COM_VALUES = 3  # the centre-of-mass shift closing every family's parameters
# What the BarrettHand can close around: its fingertips open about 20 cm apart, so a shape's girth (its
# second-largest half extent) must stay below 6 cm; along its length it may pass the hand, up to 15 cm each
# way. A shape smaller than 5 mm slips between the fingers. Ranges beyond these are refused at load.
MAX_GIRTH_HALF = 0.06
MAX_LENGTH_HALF = 0.15
MIN_HALF_EXTENT = 0.005
MIN_SIZE = 0.002  # no radius or half side below 2 mm: thinner parts pass between the pads' contacts


@dataclass
class ShapesConfig:
    """The procedural families' parameter ranges (metres), each drawn uniformly per episode."""

    box_half: tuple[float, float] = field((0.012, 0.045), doc="box: each half side, drawn independently.")
    rod_radius: tuple[float, float] = field((0.012, 0.04), doc="rod (cylinder): radius.")
    rod_half_length: tuple[float, float] = field((0.03, 0.09), doc="rod: half length.")
    capsule_radius: tuple[float, float] = field((0.012, 0.035), doc="capsule: radius.")
    capsule_half_length: tuple[float, float] = field(
        (0.015, 0.07), doc="capsule: half length of the straight part."
    )
    ellipsoid_semi_axis: tuple[float, float] = field(
        (0.018, 0.05), doc="ellipsoid: each semi-axis, drawn independently."
    )
    handled_body_half: tuple[float, float] = field(
        (0.015, 0.04), doc="handled: each half side of the body (a box), drawn independently."
    )
    handle_radius: tuple[float, float] = field((0.008, 0.016), doc="handled: the handle's radius.")
    handle_half_length: tuple[float, float] = field(
        (0.025, 0.07), doc="handled: the handle's half length (it leaves the body's +x face along +x)."
    )
    ring_radius: tuple[float, float] = field((0.02, 0.04), doc="ring: radius of the tube's centre circle.")
    ring_tube: tuple[float, float] = field((0.006, 0.018), doc="ring: the tube's radius.")
    com_shift: float = field(
        0.3,
        doc="Largest centre-of-mass shift, as a fraction of the shape's half extent on each axis (uniform in +-); 0 keeps it at the solid's centre.",
    )
    side_prob: float = field(
        0.5,
        doc="Probability a shape rests on a side: its x or y axis (equally) turned up, toward the palm; else its z axis is up.",
    )
    grasp_offset: float = field(
        0.0,
        doc="Where the palm meets a shape. 0: over the shape's own origin (a handled shape's body); above 0: over a point drawn uniformly within this fraction of the footprint's half extents (world x and y) of the footprint's centre, so the hand also learns to hold a shape away from its centre of mass, as a hammer is held by its handle.",
    )

    def ranges(self) -> dict[str, tuple[float, float]]:
        return {name: getattr(self, name) for keys in FAMILY_KEYS.values() for name in keys}

    def validate(self) -> None:
        for name, (lo, hi) in self.ranges().items():
            if lo > hi:
                raise ConfigError(f"shapes.{name}: lower bound {lo} above upper bound {hi}")
            if lo <= 0:
                raise ConfigError(f"shapes.{name}: sizes must be positive, got {lo}")
            if lo < MIN_SIZE:
                raise ConfigError(
                    f"shapes.{name}: {lo} m is thinner than the hand can hold (at least {MIN_SIZE} m)"
                )
        for family in FAMILIES:  # the extremes of every family within the hand's reach
            for upper in (0, 1):
                half = np.sort(shape_half_extent(family, self._corner(family, upper)))
                ends = f"{'upper' if upper else 'lower'} ends of {', '.join('shapes.' + k for k in FAMILY_KEYS[family])}"
                if half[1] > MAX_GIRTH_HALF:
                    raise ConfigError(
                        f"shapes: {_article(family)} {family} at the {ends} is {2 * half[1]:.3f} m across, "
                        f"more than the hand closes around ({2 * MAX_GIRTH_HALF} m); narrow its ranges"
                    )
                if half[2] > MAX_LENGTH_HALF:
                    raise ConfigError(
                        f"shapes: {_article(family)} {family} at the {ends} is {2 * half[2]:.3f} m long, "
                        f"beyond the hand's reach ({2 * MAX_LENGTH_HALF} m)"
                    )
                if half[2] < MIN_HALF_EXTENT:
                    raise ConfigError(
                        f"shapes: {_article(family)} {family} at the {ends} is too small for the hand to hold"
                    )
        if not 0 <= self.com_shift <= 1:
            raise ConfigError(f"shapes.com_shift: must lie in [0, 1], got {self.com_shift}")
        if not 0 <= self.side_prob <= 1:
            raise ConfigError(f"shapes.side_prob: must lie in [0, 1], got {self.side_prob}")
        if not 0 <= self.grasp_offset <= 1:
            raise ConfigError(
                f"shapes.grasp_offset: must lie in [0, 1] (the palm over the shape's footprint), got {self.grasp_offset}"
            )

    def _corner(self, family: str, upper: int) -> list[float]:
        """The family's parameters all at the lower (0) or upper (1) ends of their ranges, no shift."""
        pick = lambda name: getattr(self, name)[upper]  # noqa: E731
        params = {
            "box": [pick("box_half")] * 3,
            "rod": [pick("rod_radius"), pick("rod_half_length")],
            "capsule": [pick("capsule_radius"), pick("capsule_half_length")],
            "ellipsoid": [pick("ellipsoid_semi_axis")] * 3,
            "handled": [pick("handled_body_half")] * 3 + [pick("handle_radius"), pick("handle_half_length")],
            "ring": [pick("ring_radius"), pick("ring_tube")],
        }[family]
        return params + [0.0] * COM_VALUES


def _article(word: str) -> str:
    return "an" if word[0] in "aeiou" else "a"


def parameter_count(family: str) -> int:
    return {"box": 3, "rod": 2, "capsule": 2, "ellipsoid": 3, "handled": 5, "ring": 2}[family] + COM_VALUES


def sample_shape(family: str, config: ShapesConfig, rng: np.random.Generator) -> list[float]:
    """One draw of the family's parameters, the centre-of-mass shift last."""

    def draw(name: str, n: int = 1) -> list[float]:
        lo, hi = getattr(config, name)
        return list(rng.uniform(lo, hi, size=n))

    params = {
        "box": lambda: draw("box_half", 3),
        "rod": lambda: draw("rod_radius") + draw("rod_half_length"),
        "capsule": lambda: draw("capsule_radius") + draw("capsule_half_length"),
        "ellipsoid": lambda: draw("ellipsoid_semi_axis", 3),
        "handled": lambda: draw("handled_body_half", 3) + draw("handle_radius") + draw("handle_half_length"),
        "ring": lambda: draw("ring_radius") + draw("ring_tube"),
    }[family]()
    half = shape_half_extent(family, params + [0.0] * COM_VALUES)
    shift = rng.uniform(-1, 1, size=COM_VALUES) * config.com_shift * half
    return [float(v) for v in params] + [float(v) for v in shift]


def shape_half_extent(family: str, params: list[float]) -> np.ndarray:
    """Half the bounding box of a shape (without compiling it)."""
    lo, hi = _analytic_box(family, params)
    return (hi - lo) / 2


def _analytic_box(family: str, p: list[float]) -> tuple[np.ndarray, np.ndarray]:
    if family in ("box", "ellipsoid"):
        half = np.array(p[:3])
        return -half, half
    if family == "rod":
        half = np.array([p[0], p[0], p[1]])
        return -half, half
    if family == "capsule":
        half = np.array([p[0], p[0], p[1] + p[0]])
        return -half, half
    if family == "handled":
        body, r, hl = np.array(p[:3]), p[3], p[4]
        lo = -body
        hi = np.array([body[0] + 2 * hl, max(body[1], r), max(body[2], r)])
        return lo, hi
    ring, tube = p[0], p[1]
    half = np.array([ring + tube, ring + tube, tube])
    return -half, half


def add_family_geoms(body: mujoco.MjsBody, family: str, name: str, rgba, ranges: ShapesConfig) -> None:
    """The family's geoms on `body`, at the upper ends of its ranges (a scene resizes them):
    MuJoCo's collision keeps a geom's compiled extent, and a geom grown past it after compiling
    loses contacts there (a standing capsule sank through its support)."""
    params = ranges._corner(family, 1)
    _add_geoms(body, family, params, name, rgba)


def _add_geoms(body: mujoco.MjsBody, family: str, p: list[float], name: str, rgba=None) -> None:
    geom = mujoco.mjtGeom
    extra = {} if rgba is None else {"rgba": rgba}
    if family == "box":
        body.add_geom(name=name, type=geom.mjGEOM_BOX, size=p[:3], **extra)
    elif family == "rod":
        body.add_geom(name=name, type=geom.mjGEOM_CYLINDER, size=[p[0], p[1], 0], **extra)
    elif family == "capsule":
        body.add_geom(name=name, type=geom.mjGEOM_CAPSULE, size=[p[0], p[1], 0], **extra)
    elif family == "ellipsoid":
        body.add_geom(name=name, type=geom.mjGEOM_ELLIPSOID, size=p[:3], **extra)
    elif family == "handled":
        bx, r, hl = p[0], p[3], p[4]
        body.add_geom(name=f"{name}_body", type=geom.mjGEOM_BOX, size=p[:3], **extra)
        body.add_geom(
            name=f"{name}_handle",
            type=geom.mjGEOM_CYLINDER,
            size=[r, hl, 0],
            pos=[bx + hl, 0, 0],
            quat=[np.cos(np.pi / 4), 0, np.sin(np.pi / 4), 0],  # the cylinder's z along +x
            **extra,
        )
    else:
        ring, tube = p[0], p[1]
        angles = np.linspace(0, 2 * np.pi, RING_SEGMENTS + 1)
        points = np.stack([ring * np.cos(angles), ring * np.sin(angles), np.zeros_like(angles)], 1)
        for i in range(RING_SEGMENTS):
            g = body.add_geom(name=f"{name}_{i}", type=geom.mjGEOM_CAPSULE, size=[tube, 0, 0], **extra)
            g.fromto = [*points[i], *points[i + 1]]


@dataclass(frozen=True)
class ShapeGeometry:
    """A shape as MuJoCo compiles it: what a slot's model takes from it, per geom and for the body."""

    geom_size: np.ndarray  # (G, 3)
    geom_pos: np.ndarray  # (G, 3) body frame
    geom_quat: np.ndarray  # (G, 4)
    geom_aabb: np.ndarray  # (G, 6)
    geom_rbound: np.ndarray  # (G,)
    unit_inertia: np.ndarray  # (3,) principal inertia per kg
    inertia_pos: np.ndarray  # (3,) centre of mass, body frame, the shift included
    inertia_quat: np.ndarray  # (4,) principal axes
    center: np.ndarray  # (3,) bounding-box centre, body frame
    half_extents: np.ndarray  # (3,)


@functools.lru_cache(maxsize=4096)
def _geometry(family: str, params: tuple[float, ...]) -> ShapeGeometry:
    spec = mujoco.MjSpec()
    body = spec.worldbody.add_body(name="object")
    _add_geoms(body, family, list(params), "g")
    model = spec.compile()
    bid = model.body("object").id
    mass = float(model.body_mass[bid])
    lo, hi = _analytic_box(family, list(params))
    shift = np.array(params[-COM_VALUES:])
    return ShapeGeometry(
        geom_size=model.geom_size.copy(),
        geom_pos=model.geom_pos.copy(),
        geom_quat=model.geom_quat.copy(),
        geom_aabb=model.geom_aabb.copy(),
        geom_rbound=model.geom_rbound.copy(),
        unit_inertia=model.body_inertia[bid] / mass,
        inertia_pos=model.body_ipos[bid] + shift,
        inertia_quat=model.body_iquat[bid].copy(),
        center=(hi + lo) / 2,
        half_extents=(hi - lo) / 2,
    )


def shape_geometry(family: str, params: list[float]) -> ShapeGeometry:
    """The compiled geometry of one draw; ConfigError if the parameters do not fit the family."""
    if family not in SHAPE_TYPES:
        raise ConfigError(f"scene: unknown shape family {family!r}; the families: {', '.join(FAMILIES)}")
    if len(params) != parameter_count(family):
        raise ConfigError(
            f"scene: {_article(family)} {family} needs {parameter_count(family)} shape values (its sizes, then the centre-of-mass shift), got {len(params)}"
        )
    sizes = params[: len(params) - COM_VALUES]
    if not all(np.isfinite(params)) or min(sizes) <= 0:
        raise ConfigError(
            f"scene: {_article(family)} {family}'s sizes must be positive and finite, got {list(params)}"
        )
    return _geometry(family, tuple(float(v) for v in params))
