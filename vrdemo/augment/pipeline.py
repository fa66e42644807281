"""`vrdemo augment`: many physically checked demonstrations from the few a person gave.

Reads a dataset version (ingested or edited), draws new scenes from the env's
own scene distribution for every source episode (lift: same task; hand: same
object kind, or any), re-anchors the person's demonstration to each (lift.py,
hand.py), replays every candidate in the batched env and keeps the successes.
The result is a new, immutable dataset version in the stage's store: the
source episodes first, then the generated ones, each generated episode's
metadata naming its source episode, its scene and the transform; the manifest
names the source version and holds the acceptance report. The same source,
parameters and seed find the version made before.

Nothing here runs a scripted expert: the reach comes from the person's
episode, the grasp from the env's grasp skill, as in ingest's replay.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from dataclasses import field as dc_field
from pathlib import Path
from typing import Any, Callable

import vrdemo
from vrdemo.augment import stages as augment_stages
from vrdemo.augment.config import AugmentConfig
from vrdemo.augment.sources import SourceReport, Sources
from vrdemo.config import ConfigError, from_dict, to_dict
from vrdemo.dataset.loading import Dataset, DatasetError, open_dataset
from vrdemo.envs import stages
from vrdemo.envs.render import CameraConfig
from vrdemo.paths import dataset_store
from vrdemo.store.lerobot_io import LAYOUT, dataset_cameras, write_dataset
from vrdemo.store.manifest import Manifest, derive, fingerprint_of

SCHEMA = 2  # bump when what augment generates changes (2: the re-planned approach)


@dataclass
class AugmentReport:
    stage: str
    version: Path
    reused: bool
    sources: list[SourceReport]
    episodes: int  # in the new version, sources included
    generated: int
    seconds: float = 0.0
    replayed: int = 0  # candidates stepped in physics
    timings: dict = dc_field(default_factory=dict)  # seconds: generate (draw + replay), write

    @property
    def attempts(self) -> int:
        return sum(s.attempts for s in self.sources)


def source_envs(ds: Dataset) -> dict[str, Any]:
    """Every augmentable stage's env config as the source dataset recorded it (its ingest's or
    augment's parameters; the defaults where it records none), by its field ("hand_env"), so
    candidates meet the source's physics and the new version records them all as the source did."""
    params = ds.env_parameters
    out = {}
    for name in augment_stages.names():
        key, config_class = augment_stages.get(name).env_field, stages.get(name).sim_config
        try:
            out[key] = from_dict(config_class, params[key], key) if key in params else config_class()
        except ConfigError as exc:
            raise DatasetError(
                f"{ds.root}: the env parameters in its manifest cannot be read ({exc})"
            ) from None
    return out


def output_cameras(ds: Dataset, config: AugmentConfig) -> CameraConfig:
    """The cameras named in `config`, else the source's (its video features), rendered the way
    its own were (its manifest's camera settings: ingest's parameters, or augment's own)."""
    if config.cameras.names:
        return config.cameras
    cameras = dataset_cameras(ds.features)
    recorded = ds.manifest.get("cameras") or ds.manifest.get("parameters", {}).get("cameras") or {}
    cameras.shadows = bool(recorded.get("shadows", cameras.shadows))
    return cameras


def wanted_per_source(n: int, config: AugmentConfig) -> list[int]:
    if not config.total:
        return [config.per_demo] * n
    base, extra = divmod(config.total, n)
    return [base + (1 if i < extra else 0) for i in range(n)]


def fingerprint(ds: Dataset, config: AugmentConfig) -> str:
    parent = ds.manifest.get("fingerprint") or str(ds.root.resolve())
    parameters = config.fingerprinted()
    if not config.cameras.names:
        del parameters["cameras"]  # the source's cameras: its fingerprint holds them
    payload = {
        "operation": "augment",
        "schema": SCHEMA,
        "layout": LAYOUT,
        "parent": parent,
        "config": parameters,
    }
    return fingerprint_of(payload)


def augment(
    dataset: str | Path, config: AugmentConfig | None = None, out: Path | None = None, progress=None
) -> AugmentReport:
    """A new dataset version: the source episodes and the accepted augmentations of each."""
    start = time.perf_counter()
    config = config or AugmentConfig()
    config.validate()
    ds = open_dataset(dataset)
    if ds.stage not in augment_stages.names():
        raise DatasetError(
            f"{ds.root}: not a vrdemo dataset of the {' or '.join(augment_stages.names())} stage; augment needs vrdemo's scene metadata"
        )
    sources = Sources(ds, config.skip_failed)
    root = Path(out) if out is not None else dataset_store(sources.stage)
    digest = fingerprint(ds, config)
    part = augment_stages.get(sources.stage)
    envs = source_envs(ds)
    env = envs[part.env_field] = part.env_for(envs[part.env_field], config)  # with every kind it draws
    config.cameras.check_names(stages.get(sources.stage), env)
    prepared: dict = {}

    def prepare() -> tuple[Manifest, Callable[[Path], None]]:
        usable = [i for i, e in enumerate(sources.indices) if e not in sources.failed]
        if not usable:
            raise DatasetError(f"{ds.root}: no source episode replayed successfully; nothing to augment")
        wanted = wanted_per_source(len(usable), config)
        mark = time.perf_counter()
        reports, generated, replayed = part.augment(sources, usable, wanted, env, config, progress)
        timings["generate"] = time.perf_counter() - mark
        kept = [sources.episode(i) for i in usable] if config.keep_sources else []
        meta = (
            [dict(sources.meta(i), augmented=False, source_episode=sources.indices[i]) for i in usable]
            if config.keep_sources
            else []
        )
        for ep, m in generated:
            kept.append(ep)
            meta.append(m)
        for i, m in enumerate(meta):
            m["episode_index"] = i
        if not kept:
            raise DatasetError(
                f"{ds.root}: no augmentation was accepted and keep_sources is off; nothing to write"
            )
        cameras = output_cameras(ds, config)
        details = {
            "generated": len(generated),
            "acceptance": [r.to_dict() for r in reports],
            "env_parameters": {name: to_dict(value) for name, value in envs.items()},
        }
        if cameras.names:
            details["cameras"] = to_dict(cameras)
        manifest = Manifest(
            operation="augment",
            fingerprint=digest,
            stage=sources.stage,
            layout=LAYOUT,
            parameters=to_dict(config),
            parents=[str(ds.root)],
            parent_fingerprints=[ds.manifest.get("fingerprint")],
            code_version=vrdemo.code_revision(),
            episodes=len(kept),
            replay_successes=int(sum(bool(m.get("replay_success")) for m in meta)),
            inputs=ds.manifest.get("inputs", []),
            details=details,
        )
        prepared.update(reports=reports, kept=len(kept), generated=len(generated), replayed=replayed)

        def write_files(folder: Path) -> None:
            mark = time.perf_counter()
            write_dataset(folder, sources.stage, kept, meta, cameras=cameras, env_config=env)
            timings["write"] = time.perf_counter() - mark

        return manifest, write_files

    timings: dict[str, float] = {}
    # a second identical augment waits for the store's lock, then finds this one's version
    version, reused = derive(root, digest, prepare)
    if reused:
        return AugmentReport(sources.stage, version, True, [], 0, 0, time.perf_counter() - start)
    reports, replayed = prepared["reports"], prepared["replayed"]
    return AugmentReport(
        sources.stage,
        version,
        False,
        reports,
        prepared["kept"],
        prepared["generated"],
        time.perf_counter() - start,
        replayed,
        timings,
    )
