"""`vrdemo viz`: a self-contained HTML report of a dataset (one file, opens offline).

Plots are matplotlib PNGs embedded as data URIs; a dataset's camera videos are shown
per episode (its part of the video file, as an MP4 of its own); `--video` replays episodes in
the MuJoCo env offscreen and embeds H.264 MP4s (PyAV) with a step/action overlay.
For vrdemo datasets each episode shows the operator's target theta against the
robot's target tau per joint (hand) or the controller against the IK target
(lift), the action raster, fingertip contacts and the object's height, and the
force test's outcome; for other LeRobot datasets, the action and state over time.
"""

from __future__ import annotations

import base64
import html
import io
import json
from pathlib import Path

import numpy as np

from vrdemo.dataset.loading import Dataset, open_dataset, stage_frames
from vrdemo.dataset.stages import get as dataset_stage
from vrdemo.dataset.summary import summarize
from vrdemo.envs.batch import SceneRecord
from vrdemo.envs.render import SlotRenderer, encode_mp4, label_frame, replay_recorded
from vrdemo.store.lerobot_io import IMAGE_PREFIX

MAX_DEFAULT_EPISODES = 12
ACTION_COLOURS = ["#e8e8e8", "#2b8cbe", "#e34a33"]  # keep, increase, decrease


def pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def png_uri(fig) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, bbox_inches="tight")
    pyplot().close(fig)
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode()


def action_raster(ax, actions: np.ndarray, names: list[str], dt: float, bottom: bool = False) -> None:
    from matplotlib.colors import ListedColormap

    ax.imshow(
        actions.T,
        aspect="auto",
        interpolation="nearest",
        cmap=ListedColormap(ACTION_COLOURS),
        vmin=0,
        vmax=2,
        extent=(0, len(actions) * dt, len(names) - 0.5, -0.5),
    )
    ax.set_yticks(range(len(names)))
    ax.set_yticklabels(names, fontsize=7)
    if bottom:
        ax.set_xlabel("time (s)")
    ax.set_title("actions (grey keep, blue increase, red decrease)", fontsize=9)


def shade_interventions(axes, frames: dict, dt: float) -> None:
    """Shade the stretches the operator held control in an episode a policy drove (its `intervention`)."""
    if "intervention" not in frames:
        return
    flags = frames["intervention"].astype(bool).reshape(-1)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], flags.astype(int), [0]])))
    for ax in np.ravel(axes):
        for start, stop in zip(edges[::2], edges[1::2]):
            ax.axvspan(start * dt, stop * dt, color="#fdd0a2", alpha=0.5, lw=0, zorder=0)


def generic_episode_plots(ds: Dataset, episode: int) -> list[tuple[str, str]]:
    plt = pyplot()
    f = ds.episode_frames(episode)
    t = f["timestamp"].astype(float)
    plots: list[tuple[str, str]] = []
    for key in ("action", "observation.state"):
        if key not in f or f[key].dtype == object:
            continue
        data = f[key].reshape(len(t), -1)[:, :12]
        fig, ax = plt.subplots(figsize=(11, 3))
        for j in range(data.shape[1]):
            ax.plot(t, data[:, j], lw=1)
        ax.set_title(f"{key} (first {data.shape[1]} dimensions)", fontsize=9)
        ax.set_xlabel("time (s)")
        plots.append((key, png_uri(fig)))
    return plots


def episode_plots(ds: Dataset, episode: int) -> list[tuple[str, str]]:
    """The episode's figures: its stage's own (dataset/stages.py), else the generic ones."""
    own = dataset_stage(ds.stage).episode_plots
    return (own or generic_episode_plots)(ds, episode)


def overview_plots(ds: Dataset, summary: dict) -> list[tuple[str, str]]:
    plt = pyplot()
    plots = []
    success = summary.get("success") or {}
    groups = success.get("by_object") or success.get("by_task") or {}
    actions = summary.get("actions") or {}
    fig, axes = plt.subplots(1, 3, figsize=(12, 3))
    lengths = ds.episodes.get("length", np.array([]))
    axes[0].hist(lengths, bins=min(20, max(len(lengths), 1)), color="#9ecae1")
    axes[0].set_title("episode lengths (frames)", fontsize=9)
    if groups:
        keys = list(groups)
        rates = [groups[k]["successes"] / max(groups[k]["episodes"], 1) for k in keys]
        axes[1].bar(range(len(keys)), rates, color="#31a354")
        axes[1].set_xticks(range(len(keys)))
        axes[1].set_xticklabels(keys, fontsize=7, rotation=20)
        axes[1].set_ylim(0, 1.05)
        axes[1].set_title("replay success", fontsize=9)
    else:
        axes[1].axis("off")
    if actions.get("kind") == "discrete":
        names = list(actions["branches"])
        bottom = np.zeros(len(names))
        for label, colour in zip(("keep", "increase", "decrease"), ACTION_COLOURS):
            share = np.array([actions["branches"][n].get(label, 0) for n in names])
            axes[2].barh(
                range(len(names)), share, left=bottom, color=colour, label=label, edgecolor="#999", lw=0.3
            )
            bottom += share
        axes[2].set_yticks(range(len(names)))
        axes[2].set_yticklabels(names, fontsize=7)
        axes[2].invert_yaxis()
        axes[2].legend(fontsize=7, loc="lower right")
        axes[2].set_title("action shares per branch", fontsize=9)
    else:
        axes[2].axis("off")
    plots.append(("overview", png_uri(fig)))
    return plots


def episode_video(ds: Dataset, episode: int, width: int = 400, height: int = 300) -> str | None:
    """Replay `episode` in its env from the recorded scene and actions; an MP4 data URI."""
    meta = ds.vrdemo_episodes[episode] if episode < len(ds.vrdemo_episodes) else None
    spec = ds.stage_spec
    if meta is None or spec is None:
        return None
    actions = stage_frames(ds, ds.episode_frames(episode)).discrete
    assert actions is not None  # a dataset with a stage records its discrete actions
    scene_type: type[SceneRecord] = spec.scene
    sim = spec.make_sim(1, nthread=1)
    renderer = SlotRenderer(sim, width, height, camera="side")
    end = f"end: {'success' if meta.get('replay_success') else 'failure'}"
    frames = []
    try:
        for k, _ in enumerate(replay_recorded(sim, scene_type.from_dict(meta["scene"]), actions, final=True)):
            label = f"step {k}  action {' '.join(map(str, actions[k]))}" if k < len(actions) else end
            frames.append(label_frame(renderer.render(0), label))
    finally:
        renderer.close()
        sim.close()
    return "data:video/mp4;base64," + base64.b64encode(encode_mp4(frames, ds.fps)).decode()


def camera_names(ds: Dataset) -> list[str]:
    """The dataset's camera videos (`observation.images.<name>` video features), by name."""
    return [
        key[len(IMAGE_PREFIX) :]
        for key, spec in ds.features.items()
        if key.startswith(IMAGE_PREFIX) and spec.get("dtype") == "video"
    ]


def camera_clip(ds: Dataset, episode: int, camera: str) -> bytes:
    """An MP4 of one episode's frames of a camera: its part of the dataset's video file (LeRobot
    v3 keeps many episodes in one file), decoded with PyAV and encoded on its own."""
    import av

    key = IMAGE_PREFIX + camera
    row = int(np.flatnonzero(ds.episodes["episode_index"] == episode)[0])
    column = {
        name: ds.episodes[f"videos/{key}/{name}"][row]
        for name in ("chunk_index", "file_index", "from_timestamp", "to_timestamp")
    }
    path = ds.root / ds.info["video_path"].format(
        video_key=key, chunk_index=int(column["chunk_index"]), file_index=int(column["file_index"])
    )
    start, end = float(column["from_timestamp"]), float(column["to_timestamp"])
    half = 0.5 / ds.fps
    frames = []
    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        assert stream.time_base is not None  # a decodable video stream has its time base
        container.seek(int(start / float(stream.time_base)), stream=stream, backward=True)
        for frame in container.decode(stream):
            if frame.time is None or frame.time < start - half:
                continue
            if frame.time >= end - half:
                break
            frames.append(frame.to_ndarray(format="rgb24"))
    return encode_mp4(frames, ds.fps)


PAGE = """<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>{title}</title>
<style>
body {{ font-family: system-ui, sans-serif; margin: 24px; color: #222; max-width: 1200px; }}
table {{ border-collapse: collapse; margin: 8px 0 16px; font-size: 14px; }}
td, th {{ border: 1px solid #ccc; padding: 3px 8px; text-align: left; }}
img {{ max-width: 100%; }} h2 {{ border-bottom: 1px solid #ddd; padding-bottom: 4px; }}
.ok {{ color: #2ca25f; }} .fail {{ color: #de2d26; }} .small {{ color: #666; font-size: 13px; }}
</style></head><body>
<h1>{title}</h1>
<p class="small">vrdemo viz, {path}</p>
{body}
<script>
// Marks the page once every plot has decoded, so a headless browser can check it.
window.addEventListener("load", () => {{
  const images = Array.from(document.images);
  const ok = images.filter(i => i.complete && i.naturalWidth > 0).length;
  document.body.setAttribute("data-images", String(images.length));
  document.body.setAttribute("data-images-ok", String(ok));
}});
</script>
</body></html>
"""


def _table(rows: list[tuple[str, str]]) -> str:
    return (
        "<table>"
        + "".join(f"<tr><th>{html.escape(k)}</th><td>{html.escape(str(v))}</td></tr>" for k, v in rows)
        + "</table>"
    )


def write_report(
    path, out: Path | None = None, episodes: list[int] | None = None, video: bool = False, progress=None
) -> Path:
    ds = open_dataset(path)
    summary = summarize(ds)
    out = Path(out or ".")
    out.mkdir(parents=True, exist_ok=True)
    name = f"{ds.stage or 'dataset'}_{ds.root.name}_report.html"
    available = [int(e) for e in ds.episodes["episode_index"]]
    if episodes:
        missing = [e for e in episodes if e not in available]
        if missing:
            from vrdemo.dataset.loading import DatasetError

            raise DatasetError(f"{ds.root}: no episode {missing[0]} (it has {available[0]}..{available[-1]})")
        chosen = episodes
    else:
        chosen = available[:MAX_DEFAULT_EPISODES]
    success = summary.get("success", {}).get("overall")
    rows = [
        ("stage / version", f"{summary.get('stage') or 'unknown'} / {summary['version']}"),
        (
            "episodes / frames",
            f"{summary['episodes']} / {summary['frames']} ({summary['duration_s']:.1f} s at {summary['fps']} fps)",
        ),
        ("tasks", ", ".join(f"{t} ×{n}" for t, n in summary["tasks"].items())),
    ]
    if success:
        rows.append(("replay success", f"{success['successes']}/{success['episodes']}"))
    if summary.get("tracking"):
        rows.append(
            ("tracking loss", ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in summary["tracking"].items()))
        )
    if summary.get("actions", {}).get("kind") == "discrete":
        rows.append(("idle decisions (all branches keep)", f"{summary['actions']['idle_ratio']:.0%}"))
    body = ["<h2>Overview</h2>", _table(rows)]
    body += [f'<img alt="{html.escape(t)}" src="{src}">' for t, src in overview_plots(ds, summary)]
    lineage = summary.get("lineage")
    if lineage:
        body.append(
            "<details><summary>lineage</summary><pre>"
            + html.escape(json.dumps(lineage, indent=1))
            + "</pre></details>"
        )
    if len(chosen) < len(available):
        body.append(
            f"<p class='small'>Episodes {chosen[0]}–{chosen[-1]} of {len(available)} shown; `vrdemo viz --episode N` shows others.</p>"
        )
    plotter = episode_plots
    for e in chosen:
        meta = ds.vrdemo_episodes[e] if e < len(ds.vrdemo_episodes) else {}
        outcome = meta.get("replay_success")
        badge = (
            ""
            if outcome is None
            else (' <span class="ok">success</span>' if outcome else ' <span class="fail">failure</span>')
        )
        body.append(f"<h2 id='episode-{e}'>Episode {e}{badge}</h2>")
        if meta:
            info = [
                ("source", f"{meta.get('source_file')} (sha256 {str(meta.get('source_sha256'))[:12]}…)"),
                ("object / task", f"{meta.get('object')} / {meta.get('task') or '-'}"),
                ("operator / device", f"{meta.get('operator')} / {meta.get('device')}"),
                (
                    "frames, held decisions, untracked frames",
                    f"{meta.get('frames')}, {meta.get('held_decisions')}, {meta.get('untracked_frames')}",
                ),
            ]
            force = (meta.get("outcome") or {}).get("force_test")
            if force is not None:
                info.append(
                    ("force test (+x −x +y −y +z −z)", " ".join("held" if f else "lost" for f in force))
                )
            body.append(_table(info))
        body += [f'<img alt="{html.escape(t)}" src="{src}">' for t, src in plotter(ds, e)]
        for camera in camera_names(ds):
            clip = "data:video/mp4;base64," + base64.b64encode(camera_clip(ds, e, camera)).decode()
            body.append(
                f'<figure style="display:inline-block"><video controls width="256" src="{clip}"></video>'
                f"<figcaption class='small'>camera {html.escape(camera)} (the dataset's video)</figcaption></figure>"
            )
        if video:
            replay = episode_video(ds, e)
            if replay:
                body.append(f'<video controls width="400" src="{replay}"></video>')
        if progress is not None:
            progress(1)
    page = PAGE.format(
        title=html.escape(f"{ds.stage or 'dataset'} {ds.root.name}"),
        path=html.escape(str(ds.root)),
        body="\n".join(body),
    )
    target = out / name
    tmp = target.with_name("." + target.name + ".part")
    tmp.write_text(page)
    tmp.replace(target)
    return target
