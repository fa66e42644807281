"""A synthetic corrector for `vrdemo record --policy`: the operator of tests and measurements.

It connects to a record server as the headset page does (the same WebSocket
protocol, the same session code) and sends hand-tracking frames. Once per
episode, at decision `check_at`, it looks ahead: it copies the live env and the
policy's memory and sampling state, and plays the policy on to the episode's
end. If that grasp fails, it takes control (the frames' takeover flag) and
grasps itself from the state the policy left, to the end of the episode. So it
stands for an operator who has learned where this policy fails; it reads the
env's state in the server's process, which no headset can.

Its hands are the human-like operator's (synth/human.py: an anatomical hand
with human timing, relaxed while it watches, a grasp of its own from the moment
it takes over; read with the anatomical retargeting like any person's), the
operator the shipped samples come from; or the scripted expert's (synth/hand.py:
hands that retarget to the joint angles the closed-loop expert wants, through
the joint-angle mapping; while the policy drives they shadow the robot). Its
frames for a decision are sent before it sees that decision's result (the robot
lags the hand by one decision, as live).
"""

from __future__ import annotations

import asyncio
import json
from dataclasses import asdict, dataclass
from pathlib import Path

import aiohttp
import numpy as np
import torch

from vrdemo.envs.hand.config import HandEnvConfig
from vrdemo.envs.hand.expert import HandExpert
from vrdemo.envs.hand.sim import HandBatch
from vrdemo.ingest.human_hand import joints_in_hand_frame
from vrdemo.ingest.pipeline import IngestConfig
from vrdemo.ingest.retarget import HandRetargeter, RetargetConfig
from vrdemo.policies.networks import sample_actions
from vrdemo.record.config import RecordConfig
from vrdemo.record.feed import ServerThread
from vrdemo.record.session import RecordSession
from vrdemo.synth.hand import CALIBRATION, HandOperator
from vrdemo.synth.human import GraspPlan, HandAnatomy, hand_joints

SKELETON = "webxr25"  # what the Quest Browser sends


@dataclass
class CorrectedEpisode:
    episode: str
    scene: dict
    success: bool
    takeover: int | None  # the decision control passed to the operator; None: the policy drove throughout
    operator_decisions: int  # decisions the operator held
    decisions: int
    foreseen_failure: bool  # the look-ahead saw the policy's grasp fail

    def to_dict(self) -> dict:
        return asdict(self)


def corrector_config(
    out: Path,
    policy: str | Path,
    scenes: Path | None,
    operator: str = "corrector",
    seed: int = 0,
    hands: str = "human",
):
    """The record settings a corrector session runs with: the takeover by button only (its closure
    says nothing about intent), and for the scripted hands that operator's calibration."""
    return RecordConfig(
        stage="hand",
        out=str(out),
        operator=operator,
        policy=str(policy),
        scenes=str(scenes) if scenes is not None else None,
        seed=seed,
        calibration={k: (low, high) for k, (low, high) in CALIBRATION.items()} if hands == "scripted" else {},
        takeover_closure=None,
        token="corrector-session-token-0123456789",
    )


def corrector_ingest_config(hands: str, hand_env: HandEnvConfig | None = None) -> IngestConfig:
    """What the corrector's live robot follows, in `hand_env` (e.g. the novel objects; ingest its
    logs with the same): the scripted hands are made for the joint-angle mapping (mapping 1), the
    human-like ones for none, and are read as any person's (anatomical)."""
    method = "joint_angles" if hands == "scripted" else "anatomical"
    return IngestConfig(retarget=RetargetConfig(method=method), hand_env=hand_env or HandEnvConfig())


class Lookahead:
    """Plays the live episode's policy on, in a copy of the env, to see whether its grasp holds."""

    def __init__(self, session: RecordSession):
        self.session = session
        self.scratch = HandBatch(session.batch.config, num_envs=1, nthread=1)

    def policy_fails(self) -> bool:
        episode = self.session.episode
        assert episode is not None and episode.driver is not None
        policy = episode.driver.policy
        self.scratch.set_state(self.session.batch.get_state())
        state = None if policy.state is None else tuple(s.clone() for s in policy.state)
        generator = torch.Generator()
        generator.set_state(policy.generator.get_state())
        limit = self.session.batch.config.n_grasp - episode.decided
        obs = self.scratch.observe()
        with torch.no_grad():
            for _ in range(max(limit, 0)):
                logits, _, state = policy.net(torch.from_numpy(obs.astype(np.float32))[:, None], state)
                actions = sample_actions(policy.net, logits[:, 0], generator).numpy()
                result = self.scratch.step(actions)
                obs = result.obs
                if result.terminated[0]:
                    return not bool(result.success[0])
        return True

    def close(self) -> None:
        self.scratch.close()


async def correct_episodes(
    config: RecordConfig,
    episodes: int,
    check_at: int = 5,
    seed: int = 0,
    progress=None,
    hand_env: HandEnvConfig | None = None,
    hands: str = "human",
) -> list[CorrectedEpisode]:
    """Record `episodes` episodes of `config.policy` with the corrector taking over where it foresees
    a failure; `hands`: the human-like operator's (human) or the scripted expert's (scripted)."""
    if hands not in HANDS:
        raise ValueError(f"hands must be one of {', '.join(HANDS)}, got {hands!r}")
    out: list[CorrectedEpisode] = []
    with ServerThread(config, corrector_ingest_config(hands, hand_env)) as running:
        server = running.server
        assert server is not None
        session = server.session
        lookahead = Lookahead(session)
        try:
            async with aiohttp.ClientSession() as http, http.ws_connect(running.ws_url, max_msg_size=0) as ws:
                link = _Link(ws)
                await link.hello()
                for index in range(episodes):
                    out.append(await _one_episode(link, session, lookahead, check_at, seed, index, hands))
                    if progress is not None:
                        progress(1)
        finally:
            lookahead.close()
    return out


class _Link:
    """The client side of the protocol: send, and wait for the state that answers."""

    def __init__(self, ws):
        self.ws = ws
        self.state: dict = {}

    async def hello(self) -> None:
        await self.ws.send_json(
            {"type": "hello", "stage": "hand", "role": "operator", "device": "vrdemo corrector"}
        )
        await self.until(lambda m: m["type"] == "state")

    async def until(self, predicate, timeout: float = 30.0) -> dict:
        while True:
            msg = await self.ws.receive(timeout=timeout)
            if msg.type != aiohttp.WSMsgType.TEXT:
                raise ConnectionError(f"the record server closed the connection ({msg.type.name})")
            data = json.loads(msg.data)
            if data["type"] == "state":
                self.state = data
            if predicate(data):
                return data

    async def control(self, action: str, then_state: str) -> None:
        await self.ws.send_json({"type": "control", "action": action})
        await self.until(lambda m: m["type"] == "state" and m["state"] == then_state)

    async def frame(self, record: dict) -> dict:
        await self.ws.send_str(json.dumps(dict(record, type="frame"), separators=(",", ":")))
        return await self.until(lambda m: m["type"] == "state" and m.get("input_t") == record["t"])


class ScriptedHands:
    """The scripted operator's hands: the expert's joint angles, through the inverted mapping."""

    def __init__(self, session: RecordSession, rng: np.random.Generator):
        config = session.batch.config
        episode = session.episode
        assert episode is not None
        retargeter = HandRetargeter(
            session.ingest_config.retarget,
            calibration=CALIBRATION,
            method=str(episode.header["retarget_method"]),
        )
        self.operator = HandOperator(rng, SKELETON, retargeter, config.n_grasp, config.dt_fixed)
        self.expert = HandExpert.for_batch(session.batch)
        self.session = session

    def take_over(self, k: int) -> None:
        self.expert.reset(1)

    def pose(self, k: int, idx: np.ndarray, driving: bool) -> None:
        """Log frames `idx` (those for decision k): the expert's grasp, or shadowing the robot."""
        batch = self.session.batch
        wanted = self.expert.desired(batch.observe())[0] if driving else batch.targets[0].copy()
        assert self.operator.retargeter is not None  # made with one above
        features = np.repeat(self.operator.retargeter.features(wanted[None]), len(idx), axis=0)
        self.operator.log_hand(idx, joints_in_hand_frame(features, "right"))


class HumanHands:
    """The human-like operator's hands (synth/human.py): relaxed while watching; on taking over,
    a grasp of their own, with human timing from that moment (reaction, preshape, closing)."""

    def __init__(self, session: RecordSession, rng: np.random.Generator):
        config = session.batch.config
        self.operator = HandOperator(rng, SKELETON, None, config.n_grasp, config.dt_fixed)
        self.anatomy = HandAnatomy.draw(rng)
        spread, _ = HandExpert.preshape(session.batch.observe())
        self.plan = GraspPlan.draw(rng, float(spread[0]), session.batch.scenes[0].kind)
        self.start: float | None = None
        self.dt = config.dt_fixed

    def take_over(self, k: int) -> None:
        self.start = self.operator.clock.times[0] + k * self.dt

    def pose(self, k: int, idx: np.ndarray, driving: bool) -> None:
        t = self.operator.clock.times[idx]
        a, plan = self.anatomy, self.plan
        if driving and self.start is not None:
            joints = plan.joints(a, t - self.start)
        else:
            zero = np.zeros(len(idx))
            joints = hand_joints(a, zero, zero, np.full(len(idx), a.thumb_open), relaxed=np.ones(len(idx)))
        self.operator.log_hand(idx, joints)


HANDS: dict[str, type[ScriptedHands] | type[HumanHands]] = {"scripted": ScriptedHands, "human": HumanHands}


async def _one_episode(
    link: _Link,
    session: RecordSession,
    lookahead: Lookahead,
    check_at: int,
    seed: int,
    index: int,
    hands: str,
) -> CorrectedEpisode:
    await link.control("start", "recording")
    episode = session.episode
    assert episode is not None
    config = session.batch.config
    operator_hands = HANDS[hands](session, np.random.default_rng([seed, index]))
    operator = operator_hands.operator
    takeover: int | None = None
    foreseen = False
    name = episode.name
    state = link.state
    for k in range(config.n_grasp + 1):
        if state.get("state") != "recording":
            break
        if takeover is None and k == check_at:
            foreseen = lookahead.policy_fails()
            if foreseen:
                takeover = k
                operator_hands.take_over(k)
        idx = np.flatnonzero(
            operator.clock.decision >= k if k == config.n_grasp else operator.clock.decision == k
        )
        if len(idx) == 0:
            continue
        operator_hands.pose(k, idx, takeover is not None)
        for record in operator.records(idx):
            if takeover is not None:
                record["takeover"] = True
            state = await link.frame(record)
            if state.get("state") != "recording":
                break
    t = operator.clock.times[-1]
    while link.state.get("state") == "recording":  # the force test runs on while the headset keeps sending
        t += 1 / 72
        last = operator.records(np.array([len(operator.clock.times) - 1]))[0]
        last["t"] = round(float(t), 6)
        if takeover is not None:
            last["takeover"] = True
        await link.frame(last)
    outcome = link.state.get("outcome") or {}
    flags = _flags(session)
    result = CorrectedEpisode(
        name,
        dict(session.scene),
        bool(outcome.get("success")),
        takeover,
        int(sum(flags)),
        len(flags),
        foreseen,
    )
    await link.control("next", "idle")
    return result


def _flags(session: RecordSession) -> list[bool]:
    """The intervention flags the kept episode's log holds."""
    path = Path(session.saved[-1])
    header = json.loads(path.read_text().split("\n", 1)[0])
    return list(header.get("policy_control", {}).get("intervention", []))


def run_corrector(config: RecordConfig, episodes: int, **options) -> list[CorrectedEpisode]:
    """correct_episodes, from code that runs no event loop of its own (the CLI, tests)."""
    return asyncio.run(correct_episodes(config, episodes, **options))


__all__ = ["CorrectedEpisode", "corrector_config", "correct_episodes", "run_corrector"]
