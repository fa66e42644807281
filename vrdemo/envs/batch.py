"""The MuJoCo side of a batched simulator: N scenes of one model, stepped together.

`BatchSim` is what every stage's simulator (hand_sim.HandBatch, lift_sim.LiftBatch)
is built on, as gymnasium's `ant_v5.AntEnv` is built on `MujocoEnv`: it owns

- one copy of the compiled model per slot (a slot's scene lives in its model:
  object size, mass, friction), all of one size signature, so that a single
  `mujoco.rollout` call steps every slot on a persistent thread pool;
- the slots' physics state, sensor readings and control rows, (N, ...) arrays
  whose layouts `mj_stateSize` gives (`STATE_SPEC`; the stage's `control_spec`);
- starting a slot from a posed `MjData`, one decision's physics, a rollout of
  some slots under a control sequence (the hand stage's force test);
- saving and restoring the whole batch for `--resume`: the arrays named in
  `state_fields` and each slot's scene, nothing else, so that a field is either
  declared there or declared not state (`derived_fields`), and a test checks
  that every per-slot attribute is one of the two;
- rendering a slot (`load_into`) and closing the thread pool.

A stage adds its scenes, actions, phases, observation and outcomes. Its scene
record subclasses `SceneRecord`, which reads and writes it as a plain dict.
"""

from __future__ import annotations

import copy
import os
from dataclasses import MISSING, asdict, dataclass, field, fields
from typing import Any, Callable, ClassVar, Self

import mujoco
import numpy as np
from mujoco import rollout

from vrdemo.config import ConfigError

STATE_SPEC = mujoco.mjtState.mjSTATE_FULLPHYSICS  # time, qpos, qvel, act, ...


def _real(value: Any) -> float:
    """A number as a float; a boolean or a numeral in a string is not one (`true` would be 1.0)."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise TypeError(f"expected a number, got {value!r}")
    return float(value)


def _whole(value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise TypeError(f"expected an integer, got {value!r}")
    return int(value)


# Readers of a scene field from its (string) annotation.
_FIELD_READERS: dict[str, Callable[[Any], Any]] = {
    "str": str,
    "float": _real,
    "list[float]": lambda value: [_real(v) for v in value],
    "int | None": lambda value: None if value is None else _whole(value),
}


@dataclass
class StepResult:
    """What a batched sim's `step` returns, for every stage: N slots, after one decision."""

    obs: np.ndarray  # (N, obs_size) float32, the next decision's observation
    reward: np.ndarray  # (N,) float32
    terminated: np.ndarray  # (N,) bool: the task ended (the hand: its decisions done and the force test run)
    truncated: (
        np.ndarray
    )  # (N,) bool: a time limit ended it first (the lift: n_pos decisions without an activation)
    success: np.ndarray  # (N,) bool, meaningful where terminated or truncated
    force_test: (
        np.ndarray
    )  # (N, 6) bool: held after each direction of the force test, meaningful where it ran
    extra: dict = field(default_factory=dict)  # what only a stage reports (the lift: the object fell)


@dataclass
class SceneRecord:
    """Base of a stage's scene dataclass: to and from a plain dict (JSON, checkpoints, datasets).

    Fields are read by their annotation (`_FIELD_READERS`); a field missing from
    the dict takes `missing_values[name]`, else its default, else is an error.
    """

    missing_values: ClassVar[dict[str, Any]] = {}

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> Self:
        readers = [
            (f.name, _FIELD_READERS[str(f.type)], cls.missing_values.get(f.name, f.default))
            for f in fields(cls)
        ]
        try:
            scene = cls(
                **{
                    name: read(data[name] if name in data or fallback is MISSING else fallback)
                    for name, read, fallback in readers
                }
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise ConfigError(f"scene: missing or invalid field ({exc})") from None
        scene.check()
        return scene

    def check(self) -> None:
        raise NotImplementedError


SIM_THREADS_ENV = "VRDEMO_SIM_THREADS"


def refresh_mass_constants(model: mujoco.MjModel, scratch: mujoco.MjData) -> None:
    """Derive again the constants MuJoCo derives from a model's masses when it compiles it, after they changed.

    The bodies' and dofs' inverse weights set how soft their contacts are, and the mean inertia scales the
    solver's tolerance. Left at their compiled values they would reflect the masses the env was built with
    (every object kind's, as its file gives them), so the same scene would grasp differently with other
    kinds beside it in the env. `mj_setConst` (which uses `scratch` as its workspace) derives the inverse
    weights and each dof's inertia at qpos0, not the mean inertia, their mean, which is set here.
    """
    mujoco.mj_setConst(model, scratch)
    model.stat.meaninertia = float(model.dof_M0.mean())


def default_sim_threads() -> int:
    """Threads a batch steps on when none are asked for: $VRDEMO_SIM_THREADS, else one per core. MuJoCo's rollout
    pool busy-waits between steps, so processes that share the cores (test workers, Ray trials) each take fewer."""
    value = os.environ.get(SIM_THREADS_ENV)
    if value is None:
        return os.cpu_count() or 1
    if not value.isdigit() or int(value) < 1:
        raise ConfigError(f"${SIM_THREADS_ENV}: a whole number of threads, at least 1, not {value!r}")
    return int(value)


class BatchSim:
    """N slots of one MuJoCo model, stepped together by `mujoco.rollout`."""

    control_spec: ClassVar[int]  # the mjtState parts of a control row (ctrl first)
    scene_type: ClassVar[type[SceneRecord]]
    # The per-slot arrays that, with the scenes, are the batch's whole state between
    # decisions; a stage extends them: `state_fields = BatchSim.state_fields + (...)`.
    state_fields: ClassVar[tuple[str, ...]] = ("state", "sensor", "control", "step_count")
    # Per-slot attributes that are not state: rebuilt from the scene by reset, or scratch.
    derived_fields: ClassVar[tuple[str, ...]] = ("models", "scenes", "_step_state", "_step_sensor")

    def __init__(self, model: mujoco.MjModel, num_envs: int, nthread: int | None, substeps: int):
        self.num_envs = num_envs
        self.models = [copy.copy(model) for _ in range(num_envs)]
        self.nthread = max(1, min(nthread or default_sim_threads(), num_envs))
        self._datas = [mujoco.MjData(model) for _ in range(self.nthread)]
        self._scratch = mujoco.MjData(model)
        self._rollout = rollout.Rollout(nthread=self.nthread) if self.nthread > 1 else None
        self.nstate = mujoco.mj_stateSize(model, STATE_SPEC)
        self.ncontrol = mujoco.mj_stateSize(model, self.control_spec)
        self._qpos0, self._qvel0 = 1, 1 + model.nq  # offsets of qpos and qvel in a state row
        self.state = np.zeros((num_envs, self.nstate))
        self.sensor = np.zeros((num_envs, model.nsensordata))
        self.control = np.zeros((num_envs, self.ncontrol))
        self.step_count = np.zeros(num_envs, np.int64)
        self.scenes: list = [None] * num_envs
        self._step_state = np.zeros((num_envs, substeps, self.nstate))
        self._step_sensor = np.zeros((num_envs, substeps, model.nsensordata))

    # ------------------------------------------------------------------ slots
    def _slot_data(self, index: int) -> mujoco.MjData:
        """The scratch MjData reset to slot `index`'s model, for the stage to pose its scene in. The stage has
        given the model its scene's masses by now, so what MuJoCo derives from them is derived again here."""
        model = self.models[index]
        refresh_mass_constants(model, self._scratch)
        mujoco.mj_resetData(model, self._scratch)
        return self._scratch

    def _start_slot(self, index: int, data: mujoco.MjData, scene) -> None:
        """Slot `index` starts its episode from `data` (posed, controls set): state, sensors, control row."""
        model = self.models[index]
        mujoco.mj_forward(model, data)
        mujoco.mj_getState(model, data, self.state[index], STATE_SPEC)
        self.sensor[index] = data.sensordata
        mujoco.mj_getState(model, data, self.control[index], self.control_spec)
        self.step_count[index] = 0
        self.scenes[index] = scene

    @staticmethod
    def _place_free_body(data: mujoco.MjData, qpos: int, position, quat) -> None:
        """Pose a free joint (its qpos address) at `position`, `quat` (normalised)."""
        data.qpos[qpos : qpos + 3] = position
        data.qpos[qpos + 3 : qpos + 7] = np.asarray(quat) / np.linalg.norm(quat)

    def free_body_pose(self, qpos: int) -> tuple[np.ndarray, np.ndarray]:
        """(N, 3) positions and (N, 4) quaternions of a free joint in every slot (views of the state)."""
        at = self._qpos0 + qpos
        return self.state[:, at : at + 3], self.state[:, at + 3 : at + 7]

    def free_body_velocity(self, qvel: int) -> tuple[np.ndarray, np.ndarray]:
        """World linear velocity, and angular velocity in the body frame (free-joint qvel), per slot."""
        at = self._qvel0 + qvel
        return self.state[:, at : at + 3], self.state[:, at + 3 : at + 6]

    # ------------------------------------------------------------------ physics
    def _simulate_decision(self) -> None:
        """One decision: every slot for `substeps` physics steps under its control row."""
        self._run(np.arange(self.num_envs), self.control[:, None, :], self._step_state, self._step_sensor)
        self.state[:] = self._step_state[:, -1]
        self.sensor[:] = self._step_sensor[:, -1]
        self.step_count += 1

    def _run(
        self, idx: np.ndarray, control: np.ndarray, state_out: np.ndarray, sensor_out: np.ndarray
    ) -> None:
        """Step the slots `idx` for state_out.shape[1] physics steps under `control` (one row, or one per step)."""
        everyone = len(idx) == self.num_envs
        models = self.models if everyone else [self.models[i] for i in idx]
        state0 = self.state if everyone else self.state[idx]
        nstep = state_out.shape[1]
        if control.shape[1] != nstep:
            control = np.broadcast_to(control, (len(idx), nstep, self.ncontrol))
        control = np.ascontiguousarray(control)
        # Shapes are right by construction, so skip the wrapper's checks and tiling.
        run = self._rollout.rollout if self._rollout is not None else rollout.rollout
        run(
            models,
            self._datas,
            state0,
            control,
            control_spec=int(self.control_spec),
            skip_checks=True,
            nstep=nstep,
            state=state_out,
            sensordata=sensor_out,
        )

    # ------------------------------------------------------------------- resume
    def get_state(self) -> dict:
        """What a resumed run needs to go on exactly: the state fields' arrays and every slot's scene."""
        return {
            "arrays": {k: np.array(getattr(self, k)).copy() for k in self.state_fields},
            "scenes": [s.to_dict() if s is not None else None for s in self.scenes],
        }

    def set_state(self, saved: dict) -> None:
        missing = [k for k in self.state_fields if k not in saved["arrays"]]
        if missing:
            raise ConfigError(
                f"the saved {type(self).__name__} state lacks {', '.join(missing)}: it was saved by another version"
            )
        for i, scene in enumerate(saved["scenes"]):
            self.reset(i, self.scene_type.from_dict(scene))  # rebuilds the slot's model
        for k in self.state_fields:
            setattr(self, k, copy.deepcopy(np.asarray(saved["arrays"][k])))

    def undeclared_fields(self) -> list[str]:
        """Attributes holding one entry per slot that are neither in state_fields nor in derived_fields.

        Empty for a correct stage; a new per-slot array that get_state would leave
        out shows up here (tests/test_resume_lift.py asserts it, for every stage).
        """
        declared = set(self.state_fields) | set(self.derived_fields)
        return sorted(k for k, v in vars(self).items() if k not in declared and self._per_slot(v))

    def _per_slot(self, value: object) -> bool:
        sized = isinstance(value, list) or isinstance(value, np.ndarray) and value.ndim > 0
        return sized and len(value) == self.num_envs  # type: ignore[arg-type]

    def reset(self, index: int, scene) -> None:
        raise NotImplementedError

    # ---------------------------------------------------------------- rendering
    def load_into(self, index: int, data: mujoco.MjData) -> mujoco.MjModel:
        """Write slot `index`'s state into `data` (for rendering); returns its model."""
        model = self.models[index]
        mujoco.mj_setState(model, data, self.state[index], STATE_SPEC)
        data.ctrl[:] = self.control[index, : model.nu]
        self._pose_for_rendering(index, data)
        mujoco.mj_forward(model, data)
        return model

    def _pose_for_rendering(self, index: int, data: mujoco.MjData) -> None:
        """What a rendered slot shows that its state row does not hold (the hand stage's support)."""

    def close(self) -> None:
        if self._rollout is not None:
            self._rollout.close()
            self._rollout = None
