"""vrdemo.webguard: the origin check, the token, and that neither leaks the token into logs."""

from __future__ import annotations

import asyncio
import logging

import pytest
from aiohttp import WSServerHandshakeError, web
from aiohttp.test_utils import TestClient, TestServer

from vrdemo import webguard


def _app(guard: webguard.Guard) -> web.Application:
    app = web.Application()
    guard.install(app)

    async def hello(request):
        return web.Response(text="hello")

    async def ws(request):
        socket = web.WebSocketResponse()
        await socket.prepare(request)
        await socket.send_str("welcome")
        await socket.close()
        return socket

    app.router.add_get("/", hello)
    app.router.add_get("/app.js", hello)
    app.router.add_get("/ws", ws)
    return app


def _serve(guard: webguard.Guard, scenario):
    """Run `scenario(client, origin)` against the app on a free port; `origin` is its own page's."""

    async def main():
        client = TestClient(TestServer(_app(guard), host="127.0.0.1"))
        await client.start_server()
        guard.serve_at("http", client.port, webguard.local_hosts("127.0.0.1"))
        try:
            return await scenario(client, f"http://localhost:{client.port}")
        finally:
            await client.close()

    return asyncio.run(main())


def test_own_origin_with_the_token_passes_and_others_are_refused(caplog):
    token = webguard.new_token()
    guard = webguard.Guard(token=token, public={"/app.js"})

    async def scenario(client, own):
        results = {}
        results["own page"] = (await client.get("/", params={"token": token}, headers={"Origin": own})).status
        results["127.0.0.1 variant"] = (
            await client.get(
                "/", params={"token": token}, headers={"Origin": f"http://127.0.0.1:{client.port}"}
            )
        ).status
        results["no origin (a script)"] = (await client.get("/", headers={"X-Vrdemo-Token": token})).status
        results["bearer"] = (await client.get("/", headers={"Authorization": f"Bearer {token}"})).status
        results["evil page"] = (
            await client.get("/", params={"token": token}, headers={"Origin": "http://evil.example"})
        ).status
        results["other port"] = (
            await client.get("/", params={"token": token}, headers={"Origin": "http://localhost:1"})
        ).status
        results["https variant"] = (
            await client.get(
                "/", params={"token": token}, headers={"Origin": f"https://localhost:{client.port}"}
            )
        ).status
        results["null origin"] = (
            await client.get("/", params={"token": token}, headers={"Origin": "null"})
        ).status
        results["no token"] = (await client.get("/")).status
        wrong = ("A" if token[0] != "A" else "B") + token[1:]
        results["wrong token"] = (await client.get("/", params={"token": wrong})).status
        results["public without token"] = (await client.get("/app.js")).status
        results["public, evil page"] = (
            await client.get("/app.js", headers={"Origin": "http://evil.example"})
        ).status
        ws = await client.ws_connect("/ws", params={"token": token}, headers={"Origin": own})
        results["own websocket"] = (await ws.receive()).data
        await ws.close()
        with pytest.raises(WSServerHandshakeError) as refused:
            await client.ws_connect("/ws", params={"token": token}, headers={"Origin": "http://evil.example"})
        results["evil websocket"] = refused.value.status
        with pytest.raises(WSServerHandshakeError) as refused:
            await client.ws_connect("/ws", headers={"Origin": own})
        results["websocket without token"] = refused.value.status
        return results

    with caplog.at_level(logging.DEBUG):
        results = _serve(guard, scenario)
    assert results == {
        "own page": 200,
        "127.0.0.1 variant": 200,
        "no origin (a script)": 200,
        "bearer": 200,
        "evil page": 403,
        "other port": 403,
        "https variant": 403,
        "null origin": 403,
        "no token": 401,
        "wrong token": 401,
        "public without token": 200,
        "public, evil page": 403,
        "own websocket": "welcome",
        "evil websocket": 403,
        "websocket without token": 401,
    }
    assert guard.refused == {"origin": 6, "token": 3, "host": 0}
    assert "'http://evil.example'" in caplog.text and "a wrong token" in caplog.text
    assert token not in caplog.text and token[1:] not in caplog.text  # neither the token nor the wrong one


def test_the_token_is_blanked_out_of_aiohttps_access_log(caplog):
    token = webguard.new_token()
    guard = webguard.Guard(token=token)

    async def scenario(client, own):
        # TestServer runs with aiohttp's access log on, which prints the request line with its query
        assert (await client.get("/", params={"token": token})).status == 200

    with caplog.at_level(logging.DEBUG):
        _serve(guard, scenario)
    access = [r.getMessage() for r in caplog.records if r.name == "aiohttp.access"]
    assert access and "token=<token>" in access[0]
    assert token not in caplog.text
    assert not any(
        isinstance(f, webguard._RedactToken) for f in logging.getLogger("aiohttp.access").filters
    )  # removed at cleanup


def test_without_a_token_only_the_origin_is_checked():
    guard = webguard.Guard(token=None)

    async def scenario(client, own):
        return (await client.get("/")).status, (
            await client.get("/", headers={"Origin": "http://evil.example"})
        ).status

    assert _serve(guard, scenario) == (200, 403)


def test_before_serve_at_no_browser_page_is_allowed():
    guard = webguard.Guard(token="a" * 20)

    class Request:
        headers = {"Origin": "http://localhost:8765", "Host": "localhost:8765"}
        method, path, remote = "GET", "/ws", "127.0.0.1"

    assert isinstance(guard.check(Request()), web.HTTPMisdirectedRequest)  # not even its own name yet


def test_origins_hosts_and_tokens():
    assert webguard.allowed_origins("https", 443, ["LOCALHOST"]) == {"https://localhost"}
    origins = webguard.allowed_origins(
        "http", 8765, webguard.local_hosts("0.0.0.0", lan="192.168.1.20"), extra=["https://Quest.local:9000/"]
    )
    assert origins == {
        "http://localhost:8765",
        "http://127.0.0.1:8765",
        "http://[::1]:8765",
        "http://192.168.1.20:8765",
        "https://quest.local:9000",
    }
    assert webguard.local_hosts("10.0.0.5")[-1] == "10.0.0.5" and webguard.local_hosts("::1") == list(
        webguard.LOOPBACK_HOSTS
    )
    for bad in ["evil.example", "ftp://x", "http://x/path", "http://u@x"]:
        with pytest.raises(ValueError, match="not an origin"):
            webguard.normalize_origin(bad)
    assert webguard.token_required("0.0.0.0") and webguard.token_required("192.168.1.20")
    assert not webguard.token_required("127.0.0.1") and not webguard.token_required("localhost")
    token = webguard.new_token()
    assert len(token) == 32 and webguard.token_problem(token) is None and token != webguard.new_token()
    assert "at least 16" in webguard.token_problem("short")
    assert "letters, digits" in webguard.token_problem("has spaces in it, sixteen+")
    assert (
        webguard.tokens_match(token, token)
        and not webguard.tokens_match(None, token)
        and not webguard.tokens_match(token[:-1], token)
    )
    assert (
        webguard.url_with_token("http://localhost:1/", token, emulate="quest3")
        == f"http://localhost:1/?token={token}&emulate=quest3"
    )
    assert webguard.url_with_token("http://localhost:1/", None) == "http://localhost:1/"


def test_the_token_is_compared_in_constant_time(monkeypatch):
    import hmac

    compared, original = [], hmac.compare_digest

    def spy(a, b):
        compared.append((a, b))
        return original(a, b)

    monkeypatch.setattr(webguard.hmac, "compare_digest", spy)
    token = webguard.new_token()
    guard = webguard.Guard(token=token)

    async def scenario(client, own):
        return (await client.get("/", params={"token": "guess" * 4})).status, (
            await client.get("/", params={"token": token})
        ).status

    assert _serve(guard, scenario) == (401, 200)
    assert compared == [(b"guess" * 4, token.encode()), (token.encode(), token.encode())]
