"""The MuJoCo scene as vrdemo's web pages draw it (record, viz serve): geoms once per scene, their poses every state.

Only visible geoms are sent (alpha > 0: the hand stage hides the object kinds a
scene does not use). Sizes follow MuJoCo's conventions (half sizes; cylinders and
capsules along their local z); poses are world positions and (w, x, y, z)
quaternions in MuJoCo's z-up world. The page turns z-up into WebXR's y-up with
`robot_to_xr`, the same rotation the controller mapping uses (ingest.controller).
"""

from __future__ import annotations

import mujoco
import numpy as np

GEOM_TYPES = {
    int(mujoco.mjtGeom.mjGEOM_PLANE): "plane",
    int(mujoco.mjtGeom.mjGEOM_SPHERE): "sphere",
    int(mujoco.mjtGeom.mjGEOM_CAPSULE): "capsule",
    int(mujoco.mjtGeom.mjGEOM_ELLIPSOID): "ellipsoid",
    int(mujoco.mjtGeom.mjGEOM_CYLINDER): "cylinder",
    int(mujoco.mjtGeom.mjGEOM_BOX): "box",
}


def visible_geoms(model: mujoco.MjModel) -> np.ndarray:
    return np.array(
        [
            g
            for g in range(model.ngeom)
            if model.geom_rgba[g, 3] > 0 and int(model.geom_type[g]) in GEOM_TYPES
        ],
        int,
    )


def describe_geoms(model: mujoco.MjModel, geoms: np.ndarray) -> list[dict]:
    out = []
    for g in geoms:
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, int(g)) or ""
        body = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, int(model.geom_bodyid[g])) or ""
        out.append(
            {
                "type": GEOM_TYPES[int(model.geom_type[g])],
                "size": np.round(model.geom_size[g], 5).tolist(),
                "rgba": np.round(model.geom_rgba[g], 3).tolist(),
                "name": name,
                "body": body,
            }
        )
    return out


def geom_poses(data: mujoco.MjData, geoms: np.ndarray) -> list[list[float]]:
    """(G, 7): x, y, z, qw, qx, qy, qz of each geom, rounded to 0.1 mm / 1e-4."""
    quats = np.empty((len(geoms), 4))
    for i, g in enumerate(geoms):
        mujoco.mju_mat2Quat(quats[i], data.geom_xmat[g])
    return np.concatenate([np.round(data.geom_xpos[geoms], 4), np.round(quats, 4)], axis=1).tolist()
