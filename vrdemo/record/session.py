"""A recording session without the network: scenes, episode control, logs written.

States: `idle` (a scene is shown; the operator gets ready), `recording` (frames
drive the robot), `done` (the outcome is shown; the log is on disk). One control,
`toggle` (the free hand's pinch, or the controller's B button), moves on by the
state: idle -> start, recording -> discard (kept aside, never as a valid log),
done -> next scene. `start`, `discard`, `next` and `retry` name them directly.
With `calibrate`, the episodes are the calibration poses in turn (each episode's
name says which) and the operator's calibration is written once all are in.
With `session_log`, the kept episodes go into one session log (`SessionLog`)
instead of a log each. An episode outlives its operator's connection: `resume()`
lets the next operator go on with it; a reloaded page's clock starts again, so its
frames are shifted to follow the episode's last one (the log's time never runs back).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any, cast

import mujoco

from vrdemo import jsonsafe
from vrdemo.config import ConfigError
from vrdemo.envs import stages
from vrdemo.envs.batch import SceneRecord
from vrdemo.envs.scene_geoms import describe_geoms, geom_poses, visible_geoms
from vrdemo.ingest.calibration import POSES as CALIBRATION_POSES
from vrdemo.ingest.calibration import calibrate, write_calibration
from vrdemo.ingest.controller import robot_from_tracking
from vrdemo.ingest.pipeline import IngestConfig
from vrdemo.readers import LogError, read_log
from vrdemo.readers.jsonl import write_jsonl
from vrdemo.readers.raw_log import SAFE_NAME
from vrdemo.record.config import RecordConfig
from vrdemo.record.live import LiveEpisode, new_batch
from vrdemo.record.policy_control import LivePolicy, PolicyDriver, Takeover
from vrdemo.record.scenes import SceneSource, load_scene_list
from vrdemo.record.stages import live_stage

CONTROLS = ("toggle", "start", "discard", "next", "retry")
RESUME_GAP = (
    1 / 72
)  # s: where a resumed connection's first frame goes after the episode's last (a Quest frame)
EPISODE_FIELDS = (
    "episode",
    "scene",
    "recorded_at",
    "live_outcome",
    "stale_frames_dropped",
    "discarded",
    "policy_control",
)  # a session log's markers carry these


class SessionLog:
    """The kept episodes of a session in one raw log: the header, then each episode's frames between
    an episode_start marker (its name and scene) and an episode_end marker (its live outcome).

    The whole log is written aside and renamed into place after each episode, so a reader (ingest
    running meanwhile, a crash) only ever sees whole episodes. A scene recorded again (retry) replaces
    its episode, as its per-episode log would be replaced. An episode that cannot follow in the same
    log starts the next one (`session2`, ...): the device clock went back (the page was reloaded, and
    a log's time may not run backwards), or the header would differ (another device).
    """

    def __init__(self, folder: Path, stage: str, stamp: str, operator: str):
        self.folder, self.stage, self.stamp, self.operator = Path(folder), stage, stamp, operator
        self.part = 0
        self.path: Path | None = None
        self.header: dict | None = None
        self.kept: dict[
            str, list[dict | bytes]
        ] = {}  # episode name -> its marker and frame lines, in time order

    def add(self, episode: LiveEpisode) -> Path:
        """Append a finished episode; returns the log it is in (on disk when this returns)."""
        header = episode.log_header()
        shared = {k: v for k, v in header.items() if k not in EPISODE_FIELDS}
        first, last = episode.first_t, episode.last_t
        assert first is not None  # a finished episode has its frames
        if self.header is None or shared != self._shared() or first <= self._last_t():
            self._start_part(header, shared)
        self.kept.pop(episode.name, None)
        self.kept[episode.name] = [
            {"marker": "episode_start", "t": first, "episode": episode.name, "scene": header["scene"]},
            *episode.records,
            {
                "marker": "episode_end",
                "t": last,
                "live_outcome": header["live_outcome"],
                "stale_frames_dropped": header["stale_frames_dropped"],
                **({"policy_control": header["policy_control"]} if "policy_control" in header else {}),
            },
        ]
        assert self.path is not None and self.header is not None  # the part is started
        write_jsonl(self.path, self.header, [line for lines in self.kept.values() for line in lines])
        return self.path

    def _shared(self) -> dict:
        assert self.header is not None
        return {k: v for k, v in self.header.items() if k not in EPISODE_FIELDS}

    def _last_t(self) -> float:
        # an episode's lines end with its end marker
        return max(cast(dict, lines[-1])["t"] for lines in self.kept.values())

    def _start_part(self, header: dict, shared: dict) -> None:
        self.part += 1
        word = "session" if self.part == 1 else f"session{self.part}"
        name = f"{self.stage}-{self.stamp}-{word}-{self.operator}"[:64]
        assert SAFE_NAME.match(name)
        # the header's scene is the first episode's (a header needs one); each marker names its own
        self.header = dict(shared, episode=name, scene=header["scene"], recorded_at=header["recorded_at"])
        self.path = self.folder / f"{name}.jsonl"
        self.kept = {}


class RecordSession:
    def __init__(self, config: RecordConfig, ingest_config: IngestConfig | None = None):
        config.validate()
        self.config = config
        self.stage = config.stage
        self.ingest_config = ingest_config or IngestConfig()
        self.policy, skill = self._policy(config)
        self.batch = new_batch(self.stage, self.ingest_config, skill)
        scenes = load_scene_list(config.scenes, self.stage) if config.scenes else None
        self.scenes = SceneSource(self.stage, self.batch, config.seed, scenes)
        self.stamp = time.strftime("%Y%m%d-%H%M%S")
        self.scene_index = 0
        self.state = "idle"
        self.device = "Meta Quest (WebXR)"
        self.episode: LiveEpisode | None = None
        self.saved: list[Path] = []
        self.discarded: list[Path] = []
        self.last_outcome: dict | None = None
        self.session_log = (
            SessionLog(config.out_path, self.stage, self.stamp, config.operator)
            if config.session_log
            else None
        )
        self._data = mujoco.MjData(self.batch.models[0])
        self._clock_offset = 0.0  # added to the frames' t since a resume (a reloaded page's clock restarted)
        self._rebase = False  # the next frame sets _clock_offset
        self._show_scene()

    # ---------------------------------------------------------------- policy
    def _policy(self, config: RecordConfig):
        """The policy that drives (record --policy) and, for the lift, the hand skill its env runs."""
        if config.policy is None:
            return None, None
        spec = stages.get(self.stage)
        if (
            not live_stage(self.stage).retargets
            and config.takeover_button == self.ingest_config.controller.grasp_button
        ):
            raise ConfigError(
                f"takeover_button {config.takeover_button!r} is the grasp button too (controller.grasp_button); pick another"
            )
        policy = LivePolicy(config.policy, self.stage, spec.obs_size)
        if not spec.uses_skill:
            return policy, None
        from vrdemo.policies.skill import PolicySkill

        skill = config.skill or policy.meta.get("skill")
        if not isinstance(skill, str) or not Path(skill).is_file():
            raise ConfigError(
                f"{policy.path}: a {self.stage}-stage policy runs a {spec.skill_stage} skill, and the one it names "
                f"({skill!r}) is not there; pass --skill policies/{spec.skill_stage}/vN/{spec.skill_stage}.pt"
            )
        return policy, PolicySkill(Path(skill), 1, seed=config.seed)

    def _driver(self) -> PolicyDriver | None:
        if self.policy is None:
            return None
        closure = self.config.takeover_closure if live_stage(self.stage).retargets else None
        takeover = Takeover(closure, self.config.release_closure)
        rule = {
            "closure": closure,
            "release_closure": self.config.release_closure if closure is not None else None,
            "button": "takeover" if live_stage(self.stage).retargets else self.config.takeover_button,
        }
        return PolicyDriver(self.policy, takeover, rule, seed=self.config.seed + self.scene_index)

    @property
    def in_control(self) -> str | None:
        """Who drives the running episode: "operator", "policy", or None without a policy."""
        if self.policy is None:
            return None
        ep = self.episode
        return ep.driver.in_control if ep is not None and ep.driver is not None else "policy"

    # ---------------------------------------------------------------- scenes
    def _show_scene(self) -> None:
        self.scene = self.scenes.scene(self.scene_index)
        scene_type: type[SceneRecord] = stages.get(self.stage).scene
        self.batch.reset(0, scene_type.from_dict(self.scene))
        self.geoms = visible_geoms(self.batch.models[0])
        self.episode = None
        self.state = "idle"

    @property
    def calibration_pose(self) -> str | None:
        """In a calibration walk, the pose this episode records (one per scene, the last one repeats)."""
        return (
            CALIBRATION_POSES[min(self.scene_index, len(CALIBRATION_POSES) - 1)]
            if self.config.calibrate
            else None
        )

    @property
    def episode_name(self) -> str:
        if self.config.calibrate:
            return f"calibrate-{self.calibration_pose}-{self.config.operator}"[:64]
        name = f"{self.stage}-{self.stamp}-{self.scene_index:03d}-{self.config.operator}"[:64]
        assert SAFE_NAME.match(name)
        return name

    def anchor(self) -> list[float]:
        """The robot point the page puts at the operator's hand/controller: palm centre, or the arm's start target."""
        return live_stage(self.stage).anchor(self)

    def xr_from_robot(self) -> list[list[float]]:
        rotation = robot_from_tracking(self.ingest_config.controller) / self.ingest_config.controller.scale
        return rotation.T.tolist()

    # --------------------------------------------------------------- control
    def control(self, action: str) -> str:
        """Apply an episode control; returns what happened, in words."""
        if action not in CONTROLS:
            raise ValueError(f"unknown control {action!r}; controls: {', '.join(CONTROLS)}")
        if action == "toggle":
            action = {"idle": "start", "recording": "discard", "done": "next"}[self.state]
        if action == "start":
            if self.state != "idle":
                return f"cannot start: the session is {self.state}"
            self.episode = LiveEpisode(
                self.stage,
                self.batch,
                self.scene,
                self._header(),
                self.ingest_config,
                min_interval=1.0 / self.config.max_frame_rate,
                driver=self._driver(),
                takeover_button=self.config.takeover_button if self.policy is not None else None,
            )
            self._clock_offset, self._rebase = 0.0, False
            self.state = "recording"
            return f"recording {self.episode.name}"
        if action == "discard":
            if self.state != "recording":
                return "nothing to discard"
            return self.abandon("discarded by the operator")
        if action == "retry":
            if self.state == "recording":
                self.abandon("discarded by the operator (retry)")
            self._show_scene()
            return "same scene again"
        # next
        if self.state == "recording":
            self.abandon("discarded by the operator (next scene)")
        self.scene_index += 1
        self._show_scene()
        return f"scene {self.scene_index}"

    def resume(self) -> str | None:
        """A new operator connection goes on with the running episode; what to tell it, or None."""
        if self.state != "recording" or self.episode is None:
            return None
        self._rebase = True
        return (
            f"resuming {self.episode.name} ({self.episode.frame_count} frames, {self.episode.decided} decisions "
            "recorded); Discard to start the scene again"
        )

    def abandon(self, reason: str) -> str:
        """End a running episode without a valid log (kept under discarded/ for a look)."""
        episode = self.episode
        if self.state != "recording" or episode is None:
            return "no episode running"
        path = episode.write_discarded(self.config.out_path, reason)
        if path is not None:
            self.discarded.append(path)
        self._show_scene()
        return f"{reason}: kept aside as {path}" if path else f"{reason} (no frames yet)"

    def _header(self) -> dict:
        header = {
            "input": stages.get(self.stage).operator_input,
            "device": self.device,
            "operator": self.config.operator,
            "hand": self.config.hand,
            "coordinates": "openxr",
            "episode": self.episode_name,
            "recorded_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        }
        header.update(live_stage(self.stage).header(self))
        return header

    # ----------------------------------------------------------------- input
    def frame(self, record: dict) -> int:
        """A frame from the operator; only a recording episode uses it. Returns decisions stepped."""
        if self.state != "recording" or self.episode is None:
            return 0
        t: Any = record.get("t")  # any JSON value: only a number is rebased
        last = self.episode.last_t
        if self._rebase and jsonsafe.number(t) and last is not None:
            self._rebase = False
            self._clock_offset = last + RESUME_GAP - t if t <= last else 0.0
        if self._clock_offset and jsonsafe.number(t):
            record = dict(record, t=round(t + self._clock_offset, 6))
        stepped = self.episode.add_frame(record)
        if self.episode.outcome is not None:
            self.state = "done"
            self.last_outcome = dict(self.episode.outcome.to_dict(), episode=self.episode.name, path=None)
            self.saved.append(self._keep(self.episode))  # an OSError reaches the caller; the episode is over
            self.last_outcome["path"] = str(self.saved[-1])
            if self.config.calibrate:
                self.last_outcome["calibration"] = self._calibrate()
        return stepped

    def _keep(self, episode: LiveEpisode) -> Path:
        """Write a finished episode where it belongs; returns the log it is in."""
        if self.session_log is not None:
            return self.session_log.add(episode)
        folder = (
            Path(self.config.calibration_dir) / self.config.operator
            if self.config.calibrate
            else self.config.out_path
        )
        return episode.write(folder)

    def _calibrate(self) -> dict:
        """Once every pose has a log: the operator's calibration file, or what is wrong with the poses."""
        latest = {}
        for path in self.saved:
            # calibrate-<pose>-<operator>: a pose recorded again replaces the last
            latest[path.stem.split("-")[1]] = path
        missing = [p for p in CALIBRATION_POSES if p not in latest]
        if missing:
            return {"missing": missing}
        try:
            calibration = calibrate([read_log(latest[p]) for p in CALIBRATION_POSES], self.config.operator)
        except (ConfigError, LogError) as exc:
            return {"error": str(exc)}
        return {
            "path": str(write_calibration(self.config.calibration_dir, calibration)),
            "ranges": calibration["ranges"],
        }

    # --------------------------------------------------------------- outputs
    def scene_message(self) -> dict:
        return {
            "type": "scene",
            "stage": self.stage,
            "index": self.scene_index,
            "episode": self.episode_name,
            "scene": self.scene,
            "geoms": describe_geoms(self.batch.models[0], self.geoms),
            "anchor": self.anchor(),
            "xr_from_robot": self.xr_from_robot(),
            "hand": self.config.hand,
        }

    def state_message(self) -> dict:
        self.batch.load_into(0, self._data)
        ep = self.episode
        status = {
            "idle": "ready",
            "done": (self.last_outcome or {}).get("success") and "success" or "fail",
        }.get(self.state)
        if self.state == "recording" and ep is not None:
            status = ep.status
        return {
            "type": "state",
            "state": self.state,
            "status": status,
            "episode": self.episode_name,
            "decision": ep.decided if ep else 0,
            "progress": round(ep.progress(), 3) if ep else 0.0,
            "poses": geom_poses(self._data, self.geoms),
            "saved": len(self.saved),
            "discarded": len(self.discarded),
            "control": self.in_control,
            "outcome": self.last_outcome if self.state == "done" else None,
        }

    def close(self) -> None:
        if self.state == "recording":
            self.abandon("the server stopped")
        self.batch.close()


__all__ = ["RecordSession", "SessionLog", "CONTROLS"]
