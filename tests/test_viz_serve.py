"""`vrdemo viz serve`: the web app over all episodes, in headless Chromium, and its refusals."""

import asyncio
import json
import socket
import threading
import urllib.error
import urllib.request

import numpy as np
import pytest
from typer.testing import CliRunner

from vrdemo.cli import app
from vrdemo.dataset.loading import open_dataset
from vrdemo.dataset.serve import BUNDLE, VizServer, start_server
from vrdemo.ingest.pipeline import ingest
from vrdemo.paths import samples_dir
from vrdemo.store.versions import file_hashes

runner = CliRunner()


@pytest.fixture(scope="module")
def hand(tmp_path_factory):
    return ingest([samples_dir("hand-scripted")], out=tmp_path_factory.mktemp("viz") / "hand").version


class VizThread:
    """A viz server on a free localhost port in a background thread."""

    def __init__(self, path):
        self.path = path
        self.loop = asyncio.new_event_loop()
        self.ready = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self):
        asyncio.set_event_loop(self.loop)
        self.server = VizServer(self.path)
        self.runner, self.port = self.loop.run_until_complete(start_server(self.server, "127.0.0.1", 0))
        self.ready.set()
        self.loop.run_forever()
        self.loop.run_until_complete(self.runner.cleanup())

    def __enter__(self):
        self.thread.start()
        assert self.ready.wait(120)
        return self

    def __exit__(self, *exc):
        self.loop.call_soon_threadsafe(self.loop.stop)
        self.thread.join(30)


def _status(url, headers=None):
    try:
        with urllib.request.urlopen(
            urllib.request.Request(url, headers=headers or {}), timeout=60
        ) as response:
            return response.status
    except urllib.error.HTTPError as exc:
        return exc.code


def _post(url, body):
    request = urllib.request.Request(
        url, data=json.dumps(body).encode(), headers={"Content-Type": "application/json"}, method="POST"
    )
    try:
        with urllib.request.urlopen(request, timeout=60) as response:
            return response.status, response.read().decode().strip()
    except urllib.error.HTTPError as exc:
        return exc.code, exc.read().decode().strip()


def _canvas(path):
    from PIL import Image

    return np.asarray(Image.open(path).convert("RGB")).astype(int)


@pytest.mark.slow
def test_the_page_lists_scrubs_flags_and_writes_the_filtered_version(hand, tmp_path, temporary_store):
    from vrdemo.record.browser import Browser, find_chromium

    assert BUNDLE.is_file(), "the web app is not built: make web"
    if find_chromium() is None:
        pytest.skip("no chromium on this machine and the set-up could not install one (make system-deps)")
    before = file_hashes(hand)
    with VizThread(hand) as running, Browser() as browser:
        browser.open(running.server.url(running.port))
        browser.wait_for("window.vizdemo && window.vizdemo.loaded", 60)
        assert (
            browser.evaluate("document.querySelectorAll('#rows tr').length") == 15
        )  # every episode, not the first 12
        # sort by flicker, worst first: click its header twice (ascending, then descending)
        browser.evaluate(
            "[...document.querySelectorAll('th')].find(th => th.dataset.key === 'flicker_per_s').click(), true"
        )
        browser.evaluate(
            "[...document.querySelectorAll('th')].find(th => th.dataset.key === 'flicker_per_s').click(), true"
        )
        flicker = {r["episode"]: r["flicker_per_s"] for r in running.server.quality["ranking"]}
        first = int(browser.evaluate("document.querySelector('#rows tr').dataset.episode"))
        assert flicker[first] == max(flicker.values())
        browser.evaluate("document.querySelector('#rows tr[data-episode=\"4\"]').click(), true")
        browser.wait_for(
            "window.vizdemo.replay && window.vizdemo.replay.episode === 4 && document.querySelectorAll('#plots img').length >= 2",
            120,
        )
        assert browser.evaluate("window.vizdemo.replay.poses.length") == 81  # 80 decisions and the end
        assert browser.evaluate(
            "[...document.querySelectorAll('#plots img')].every(i => i.complete && i.naturalWidth > 0)"
        )
        start = _canvas(browser.screenshot(tmp_path / "frame0.png"))
        browser.evaluate(
            "(() => { const s = document.getElementById('frame'); s.value = 80; s.dispatchEvent(new Event('input')); return true; })()"
        )
        assert browser.evaluate("window.vizdemo.frame") == 80
        browser.evaluate(
            "document.dispatchEvent(new KeyboardEvent('keydown', {key: 'ArrowLeft', shiftKey: true})), true"
        )
        assert browser.evaluate("window.vizdemo.frame") == 70  # Shift+← steps back ten frames
        browser.evaluate(
            "(() => { const s = document.getElementById('frame'); s.value = 80; s.dispatchEvent(new Event('input')); return true; })()"
        )
        assert "frame 80 / 80" in browser.evaluate("document.getElementById('frame-label').textContent")
        end = _canvas(browser.screenshot(tmp_path / "frame80.png"))
        assert np.abs(start - end).sum(axis=2).__gt__(30).mean() > 0.001  # the fingers closed in the 3D view
        for episode, reason in ((4, "the operator hesitated"), (7, "tracking lost mid-grasp")):
            browser.evaluate(f"document.querySelector('#rows tr[data-episode=\"{episode}\"]').click(), true")
            browser.wait_for(
                f"window.vizdemo.selected === {episode} && !document.getElementById('flag').disabled", 30
            )
            browser.evaluate(
                f"document.getElementById('reason').value = {json.dumps(reason)}; document.getElementById('flag').click(); true"
            )
            browser.wait_for(
                f"document.querySelector('#rows tr[data-episode=\"{episode}\"]').classList.contains('flagged')",
                30,
            )
        browser.evaluate("document.getElementById('make-version').click(), true")
        made = browser.wait_for(
            "window.vizdemo.lastVersion && JSON.stringify(window.vizdemo.lastVersion)", 120
        )
    made = json.loads(made)
    flags = json.loads((hand.parent / f"{hand.name}.flags.json").read_text())
    assert {k: v["reason"] for k, v in flags["flags"].items()} == {
        "4": "the operator hesitated",
        "7": "tracking lost mid-grasp",
    }
    source = open_dataset(hand)
    kept = open_dataset(made["path"])
    expected = [m["source_file"] for i, m in enumerate(source.vrdemo_episodes) if i not in (4, 7)]
    assert kept.num_episodes == 13 and [m["source_file"] for m in kept.vrdemo_episodes] == expected
    assert (
        file_hashes(hand) == before
    )  # the version the flags are about is untouched; the flags lie beside it
    again = runner.invoke(
        app, ["edit", "filter", str(hand), "--flags", str(hand.parent / f"{hand.name}.flags.json")]
    )
    assert (
        again.exit_code == 0 and "found existing" in again.stdout
    )  # the command line makes the same version


def test_foreign_pages_and_missing_tokens_are_refused(tmp_path):
    hand = ingest(
        [
            samples_dir("hand-scripted") / "hand_cube_00.jsonl",
            samples_dir("hand-scripted") / "hand_cube_01.jsonl",
        ],
        out=tmp_path / "two",
    ).version
    with VizThread(hand) as running:
        base = f"http://127.0.0.1:{running.port}"
        token = running.server.guard.token
        assert _status(f"{base}/api/dataset") == 401
        assert _status(f"{base}/api/dataset?token=wrong-token-0123456789") == 401
        assert _status(f"{base}/api/dataset?token={token}", {"Origin": "http://evil.example"}) == 403
        assert (
            _status(f"{base}/api/dataset?token={token}", {"Origin": f"http://localhost:{running.port}"})
            == 200
        )
        assert _status(f"{base}/api/episodes/99/plots?token={token}") == 404
        assert _post(f"{base}/api/filter?token={token}", {}) == (400, "flag at least one episode first")
        assert _post(f"{base}/api/flags?token={token}", {"episode": 99, "reason": "x"})[0] == 400
        assert _post(f"{base}/api/flags", {"episode": 1, "reason": "x"})[0] == 401
        assert not (hand.parent / f"{hand.name}.flags.json").exists()  # nothing refused was written


def test_bad_input_gets_a_clear_message(hand, tmp_path):
    missing = runner.invoke(app, ["viz", "serve", str(tmp_path / "nope")])
    assert missing.exit_code == 2 and "no such folder" in missing.stdout
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        result = runner.invoke(app, ["viz", "serve", str(hand), "--port", str(port)])
    assert result.exit_code == 2 and f"cannot listen on 127.0.0.1:{port}" in result.stdout
    other = ingest([samples_dir("hand-scripted") / "hand_cube_00.jsonl"], out=tmp_path / "other").version
    stray = tmp_path / "stray.flags.json"
    stray.write_text(
        json.dumps(
            {
                "dataset": str(other),
                "identity": open_dataset(other).manifest["fingerprint"],
                "flags": {"0": {"reason": "x"}},
            }
        )
    )
    before = file_hashes(hand)
    result = runner.invoke(app, ["edit", "filter", str(hand), "--flags", str(stray)])
    assert result.exit_code == 2 and "for another version" in result.stdout and str(other) in result.stdout
    assert file_hashes(hand) == before and not (hand.parent / "v2").exists()


def _post_raw(url: str, body: bytes) -> tuple[int, str]:
    request = urllib.request.Request(
        url, data=body, headers={"Content-Type": "application/json"}, method="POST"
    )
    try:
        with urllib.request.urlopen(request, timeout=60) as response:
            return response.status, response.read().decode().strip()
    except urllib.error.HTTPError as exc:
        return exc.code, exc.read().decode().strip()


def test_flag_bodies_are_decoded_strictly_and_a_rebound_host_is_refused(tmp_path):
    """Issue 35: a deeply nested POST /api/flags body gave 500; malformed, non-finite and over-size
    bodies get a 4xx with a message, random and mutated ones never a 500 (hypothesis); a page
    rebound to this server (Host: evil.example:PORT) gets 421."""
    from hypothesis import given, settings
    from hypothesis import strategies as st

    from hostile import get_with_host, json_values
    from vrdemo import jsonsafe

    hand = ingest(
        [
            samples_dir("hand-scripted") / "hand_cube_00.jsonl",
            samples_dir("hand-scripted") / "hand_cube_01.jsonl",
        ],
        out=tmp_path / "two",
    ).version
    flags_file = hand.parent / f"{hand.name}.flags.json"
    with VizThread(hand) as running:
        port, token = running.port, running.server.guard.token
        url = f"http://127.0.0.1:{port}/api/flags?token={token}"
        assert get_with_host(port, f"/api/dataset?token={token}", f"evil.example:{port}") == 421
        assert get_with_host(port, "/viz.js", f"evil.example:{port}") == 421
        assert get_with_host(port, f"/api/dataset?token={token}", f"localhost:{port}") == 200
        cases = {
            b"[" * 60_000: "nested more than 4 levels deep",
            b'{"episode": 0, "reason": {"a": {"b": {"c": {}}}}}': "nested more than 4 levels deep",
            b'{"episode": NaN, "reason": "x"}': "the body is not JSON",
            b'{"episode": 1e999, "reason": "x"}': "the body is not JSON",
            b'{"episode": 0, "reason": "x"': "the body is not JSON",
            b'{"episode": true, "reason": "x"}': "episode must be one of",
            b'{"episode": 0.0, "reason": "x"}': "episode must be one of",
            b"[0]": "must be a JSON object",
            b"\xff\xfe": "the body is not JSON",
        }
        for body, message in cases.items():
            status, text = _post_raw(url, body)
            assert status == 400 and message in text, (body[:40], status, text)
        status, text = _post_raw(url, b'{"episode": 0, "reason": "' + b"x" * 70_000 + b'"}')
        assert status == 413 and "exceeded" in text
        assert not flags_file.exists()  # nothing refused was written

        values = json_values(max_leaves=8)

        @st.composite
        def bodies(draw) -> bytes:
            how = draw(st.sampled_from(["value", "bytes", "any", "raw"]))
            body = {"episode": draw(st.sampled_from([0, 1])), "reason": "hesitated"}
            if how == "value":
                body[draw(st.sampled_from(["episode", "reason", "extra"]))] = draw(values)
            elif how == "any":
                return json.dumps(draw(values)).encode()
            elif how == "raw":
                return draw(st.binary(max_size=200))
            text = list(json.dumps(body))
            if how == "bytes":
                for _ in range(draw(st.integers(1, 4))):
                    text[draw(st.integers(0, len(text) - 1))] = draw(
                        st.sampled_from(list('[]{}",:0e.-\\ NI'))
                    )
            return "".join(text).encode()

        @settings(max_examples=120, deadline=None)
        @given(body=bodies())
        def check(body):
            status, text = _post_raw(url, body)
            assert status in (200, 400), (body[:60], status, text)
            assert text and "\n" not in text and "Traceback" not in text
            if flags_file.exists():  # what was written reads back strictly: whole numbers, strings
                written = jsonsafe.loads(flags_file.read_bytes())
                for key, value in written["flags"].items():
                    assert int(key) in (0, 1) and isinstance(value["reason"], str)

        check()
