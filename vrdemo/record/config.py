"""`vrdemo record`'s settings (docs/record.md): one typed dataclass, every default documented here."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from vrdemo.config import ConfigError, field
from vrdemo.envs import stages
from vrdemo.ingest.retarget import ALL_FEATURES
from vrdemo.readers.raw_log import HANDS, SAFE_NAME
from vrdemo.record.stages import live_stage
from vrdemo.webguard import normalize_origin, token_problem, token_required


@dataclass
class RecordConfig:
    stage: str = field(
        stages.HAND.name,
        doc="hand (hand tracking drives the BarrettHand) or lift (a controller drives the WAM's end effector).",
    )
    host: str = field(
        "127.0.0.1",
        doc="Address the server binds to. Localhost by default: over USB `adb reverse` reaches it; --lan binds 0.0.0.0.",
    )
    port: int = field(8765, doc="TCP port of the page and its WebSocket.")
    https: bool = field(
        False,
        doc="Serve HTTPS with a self-signed certificate (WebXR needs a secure context; http://localhost is one, a LAN address is not).",
    )
    cert_dir: str | None = field(
        None, doc="Where the self-signed certificate is kept; ~/.cache/vrdemo/record when null."
    )
    out: str = field(
        "raw_logs",
        doc="Folder the raw logs are written to, one file per episode, or one per session with session_log (partial episodes go to its discarded/ folder).",
    )
    session_log: bool = field(
        False,
        doc="Write the session's kept episodes into one raw log, <out>/<stage>-<time>-session-<operator>.jsonl, each between episode_start and episode_end markers (docs/raw-log-format.md), instead of one log per episode; it is rewritten aside and renamed into place after each episode. Discarded episodes stay out of it (in discarded/); a scene recorded again (retry) replaces its episode. An episode that cannot follow in the same log (the device clock restarted: the page was reloaded; another device) starts the next one, session2, ...",
    )
    operator: str = field(
        "operator", doc="Operator name written into every log header (letters, digits, . _ -)."
    )
    hand: str = field(
        "right",
        doc="Hand stage: the tracked hand that drives the robot (the other hand's pinch starts/ends episodes). Lift: the controller that drives the arm.",
    )
    calibration: dict[str, tuple[float, float]] = field(
        factory=dict,
        doc="This operator's feature ranges {feature: [low, high]} (docs/ingest.md), written into every log header so ingest applies them too; empty: the mapping table's typical ranges.",
    )
    calibrate: bool = field(
        False,
        doc="Hand stage: walk the operator through the calibration poses (flat, fist, spread, pinch, thumb_across; the episode's name says which) instead of recording demonstrations, the robot following live; each pose's log goes to <calibration_dir>/<operator>/, and once all five are in, <calibration_dir>/<operator>.yaml (what vrdemo calibrate makes of them).",
    )
    calibration_dir: str = field(
        "calibrations",
        doc="Where --calibrate writes the operator's calibration (ingest's retarget.calibration_dir).",
    )
    seed: int = field(
        0, doc="Seed of the scene draws from the env's spawn distribution (episode i uses seed + i)."
    )
    scenes: str | None = field(
        None,
        doc="Optional list of scenes to record instead of random draws: a JSON/YAML list of scene objects, or a folder of raw logs whose headers' scenes are replayed in order.",
    )
    policy: str | None = field(
        None,
        doc="A trained policy (policies/<stage>/vN or its .pt) that drives each episode while the operator watches and takes over where it goes wrong (HG-DAgger; docs/record.md, 'Corrections'). The log records who acted at each decision and the policy's proposals; null: the operator drives throughout.",
    )
    skill: str | None = field(
        None,
        doc="Lift stage with a policy: the hand skill its episodes run (policies/hand/vN/hand.pt); null: the one the policy was trained with (its manifest names it).",
    )
    takeover_closure: float | None = field(
        1.2,
        doc="Hand stage with a policy: the operator takes control by closing the hand until the mean proximal closure it commands (F1-F3, rad) reaches this; null: only a takeover button (the page's T key, a frame's takeover flag).",
    )
    release_closure: float = field(
        0.7,
        doc="Hand stage with a policy: control returns to the policy once the operator's hand opens below this closure (rad); below takeover_closure, so a hand near the threshold does not flicker between the two.",
    )
    takeover_button: str = field(
        "grip",
        doc="Lift stage with a policy: the controller button the operator holds to take control (released: the policy drives again); the page sends it as buttons.<name>.",
    )
    token: str | None = field(
        None,
        doc="Session token the page, its API and the WebSocket require (it is in the printed URLs; never logged). Null: a fresh random one at every start; '' (--no-token): none, the origin check alone, only on a loopback host.",
    )
    allow_origins: list[str] = field(
        factory=list,
        doc="Page origins allowed besides the server's own (--allow-origin), e.g. https://quest.local:8765; each still needs the token.",
    )
    max_message_bytes: int = field(
        65536,
        doc="Messages larger than this are refused with a notice; the connection and the episode being recorded stay.",
    )
    max_transport_bytes: int = field(
        16 * 1024 * 1024,
        doc="The most a message may hold at all: one announcing more cannot be skipped without reading it, so the connection is closed (code 1009) before it is read; the episode being recorded waits for the operator to reconnect (as after any disconnect).",
    )
    input_backlog: int = field(
        8,
        doc="Frames waiting to be processed beyond this are dropped oldest first and counted, so a slow moment never queues input without bound.",
    )
    max_frame_rate: float = field(
        250.0,
        doc="Frames closer than 1/max_frame_rate s (device time) to the last one kept are dropped and counted: no headset renders faster (Quest 3: 120 Hz), and it bounds an episode's frames under a flood.",
    )
    idle_timeout_s: float = field(
        120.0,
        doc="A connection that has not said hello, or the operator's, that sends no message for this long is closed with a notice (the episode being recorded waits for a reconnect); spectators only watch and are never idle.",
    )
    request_timeout_s: float = field(
        5.0,
        doc="A connection that has not sent a whole request head this long after connecting (or after its last answer) is closed: slow or idle connections (slow-loris) hold nothing.",
    )

    def validate(self) -> None:
        if self.stage not in stages.names():
            raise ConfigError(f"stage must be one of {', '.join(stages.names())}, got {self.stage!r}")
        if not SAFE_NAME.match(self.operator):
            raise ConfigError(
                f"operator {self.operator!r} is not a safe name (letters, digits, . _ -; at most 64)"
            )
        if self.calibrate and not live_stage(self.stage).retargets:
            raise ConfigError("calibrate: only the hand stage is calibrated (hand tracking)")
        if self.calibrate and self.session_log:
            raise ConfigError(
                "session_log: --calibrate writes one log per calibration pose (under calibration_dir); drop --session-log"
            )
        if self.policy is not None and self.calibrate:
            raise ConfigError("policy: --calibrate records the operator's own poses; drop --policy")
        if self.takeover_closure is not None and not self.release_closure < self.takeover_closure:
            raise ConfigError(
                f"release_closure ({self.release_closure}) must lie below takeover_closure ({self.takeover_closure})"
            )
        if self.takeover_button not in ("primary", "secondary", "trigger", "grip", "stick"):
            raise ConfigError(
                f"takeover_button: unknown button {self.takeover_button!r} (primary, secondary, trigger, grip, stick)"
            )
        if self.hand not in HANDS:
            raise ConfigError(f"hand must be left or right, got {self.hand!r}")
        for name, (low, high) in self.calibration.items():
            if name not in ALL_FEATURES:
                raise ConfigError(
                    f"calibration: unknown feature {name!r}; features: {', '.join(ALL_FEATURES)}"
                )
            if not high > low:
                raise ConfigError(f"calibration: {name}: range must rise, got {[low, high]}")
        if not 0 < self.port < 65536:
            raise ConfigError(f"port must lie in 1..65535, got {self.port}")
        if self.token == "" and token_required(self.host):
            raise ConfigError(
                f"a server on {self.host} (--lan, or a --host other machines reach) needs a session token: drop --no-token "
                "(a random token is made and printed) or give one with --token"
            )
        if self.token:
            problem = token_problem(self.token)
            if problem is not None:
                raise ConfigError(f"token: {problem}")
        for origin in self.allow_origins:
            try:
                normalize_origin(origin)
            except ValueError as exc:
                raise ConfigError(f"allow_origins: {exc}") from None
        if self.max_message_bytes < 4096:
            raise ConfigError("max_message_bytes must be at least 4096 (a 25-joint frame is about 2 KB)")
        if self.max_transport_bytes < self.max_message_bytes:
            raise ConfigError(
                f"max_transport_bytes ({self.max_transport_bytes}) must be at least max_message_bytes ({self.max_message_bytes})"
            )
        if self.input_backlog < 1:
            raise ConfigError("input_backlog must be at least 1")
        if not 10 <= self.max_frame_rate <= 100_000:
            raise ConfigError(f"max_frame_rate must lie in 10..100000 Hz, got {self.max_frame_rate}")
        for name in ("idle_timeout_s", "request_timeout_s"):
            if not 0 < getattr(self, name) <= 86400:
                raise ConfigError(f"{name} must lie in (0, 86400] s, got {getattr(self, name)}")

    @property
    def out_path(self) -> Path:
        return Path(self.out)
