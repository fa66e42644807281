"""Who may use a web app vrdemo serves locally: its own page, holding the session's token.

The threat (docs/record.md): browsers let any web page open a WebSocket to `localhost`
(WebSockets are outside CORS) and send simple requests there, so any page open in the
operator's browser could drive a local server; with a LAN address, anyone on the network
could; and a page of a name the attacker controls can be rebound to 127.0.0.1 (DNS
rebinding) and then read the server as its own origin. Three checks stop that, in one
aiohttp middleware:

- **Host**: every request, in every mode (`--no-token` too, and the public paths), must
  name this server in its `Host` header: one of the names its own origins have (the
  loopback names, the bound or LAN address, each with the port) or an `--allow-origin`
  one. A rebound page sends `Host: evil.example:PORT` and gets HTTP 421, logged.

- **Origin**: a request that carries an `Origin` header (every browser WebSocket handshake
  does, and every cross-origin fetch) must come from a page this server serves itself:
  the same scheme and port on `localhost`, `127.0.0.1`, `[::1]`, the address it binds to
  or, on all interfaces, this machine's LAN address; plus deliberate `--allow-origin`
  exceptions. Anything else gets HTTP 403 before the handler runs, logged with the
  offending origin. A request without an `Origin` is not from a browser page (a script
  on this machine, a test client) and still needs the token.
- **Token**: a random secret made at start (`new_token()`), part of the URL the command
  prints (`url_with_token`); every path not declared public needs it, as the query
  parameter `token` or the header `X-Vrdemo-Token` (or `Authorization: Bearer ...`).
  Compared in constant time; a request without it or with a wrong one gets 401. The token
  is never logged: refusals name the path and the peer, not the query; `Guard.install`
  also blanks it (and any `token=` value, a wrong guess too) out of aiohttp's own log
  records and the server's logger (the access log prints the request line).

Use, in a server (see vrdemo/record/server.py):

    from vrdemo import webguard

    guard = webguard.Guard(token=webguard.new_token(), public={"/app.js"}, logger="vrdemo.viz")
    app = web.Application()
    guard.install(app)                       # the middleware, and the log redaction
    ...start the site, learn the port it bound...
    guard.serve_at("http", port, webguard.local_hosts(host), extra=allow_origins)
    print(webguard.url_with_token(f"http://localhost:{port}/", guard.token))

Until `serve_at` is called no origin and no Host is allowed, so nothing can reach it. A page
served this way reads `token` from its own `location.search` and adds it to the URLs of
its API calls and its WebSocket. `Guard(token=None)` checks the origin alone (only ever
for a server bound to loopback; `token_required` says when a token is mandatory).
"""

from __future__ import annotations

import hmac
import ipaddress
import logging
import re
import secrets
import socket
from dataclasses import dataclass, field
from typing import AsyncIterator, Iterable
from urllib.parse import urlencode, urlsplit

from aiohttp import web

TOKEN_PARAM = "token"
TOKEN_HEADER = "X-Vrdemo-Token"
TOKEN_MIN_LENGTH = 16
TOKEN_CHARS = re.compile(r"^[A-Za-z0-9_\-.~]+$")  # URL-safe: it goes into the printed URL unescaped
LOOPBACK_HOSTS = ("localhost", "127.0.0.1", "[::1]")
WILDCARD_HOSTS = ("0.0.0.0", "::", "")
DEFAULT_PORTS = {"http": 80, "https": 443}
AIOHTTP_LOGGERS = ("aiohttp.access", "aiohttp.server", "aiohttp.web", "aiohttp.websocket")


def new_token() -> str:
    """A fresh session token: 32 URL-safe characters (192 random bits)."""
    return secrets.token_urlsafe(24)


def token_problem(token: str) -> str | None:
    """Why `token` (given with --token) is not usable, or None."""
    if len(token) < TOKEN_MIN_LENGTH:
        return f"a token must have at least {TOKEN_MIN_LENGTH} characters, got {len(token)}"
    if not TOKEN_CHARS.match(token):
        return "a token may hold only letters, digits and - _ . ~ (it goes into a URL)"
    return None


def tokens_match(given: str | None, expected: str) -> bool:
    """Constant-time comparison, so the time of a refusal says nothing about the token."""
    if given is None:
        return False
    return hmac.compare_digest(given.encode(), expected.encode())


def request_token(request: web.BaseRequest) -> str | None:
    """The token a request presents: the `token` query parameter, X-Vrdemo-Token, or a bearer token."""
    given = request.query.get(TOKEN_PARAM) or request.headers.get(TOKEN_HEADER)
    if given:
        return given
    scheme, _, value = request.headers.get("Authorization", "").partition(" ")
    return (value.strip() or None) if scheme.lower() == "bearer" else None


def url_with_token(base: str, token: str | None, **params: str) -> str:
    """`base` with the token (first) and `params` as its query: the URL a command prints."""
    query = ({TOKEN_PARAM: token} if token else {}) | params
    return base + ("?" + urlencode(query) if query else "")


def lan_address() -> str:
    """This machine's address on the local network (no packet is sent)."""
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        probe.connect(("10.255.255.255", 1))
        return probe.getsockname()[0]
    except OSError:
        return "127.0.0.1"
    finally:
        probe.close()


def is_loopback(host: str) -> bool:
    """Whether binding to `host` keeps a server on this machine (localhost, 127.x, ::1)."""
    if host.strip("[]") == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def token_required(host: str) -> bool:
    """A server reachable from other machines must have a token: the origin check alone trusts the network."""
    return not is_loopback(host)


def local_hosts(bind_host: str, lan: str | None = None) -> list[str]:
    """The host names a page served on `bind_host` is reached by: the loopback names, and the
    bound address itself or, bound to all interfaces, this machine's LAN address."""
    hosts = list(LOOPBACK_HOSTS)
    if bind_host in WILDCARD_HOSTS:
        hosts.append(lan or lan_address())
    elif not is_loopback(bind_host):
        hosts.append(f"[{bind_host}]" if ":" in bind_host and not bind_host.startswith("[") else bind_host)
    return list(dict.fromkeys(hosts))


def normalize_origin(origin: str) -> str:
    """`scheme://host[:port]`, lower case, the scheme's default port dropped (as browsers send
    it); ValueError naming the problem for anything that is not an origin."""
    parts = urlsplit(origin.strip())
    if parts.scheme not in DEFAULT_PORTS or not parts.hostname:
        raise ValueError(f"{origin!r} is not an origin: expected http(s)://host[:port]")
    if parts.path not in ("", "/") or parts.query or parts.fragment or parts.username:
        raise ValueError(f"{origin!r} is not an origin: no path, query or user; just http(s)://host[:port]")
    host = parts.hostname.lower()
    host = f"[{host}]" if ":" in host else host
    port = parts.port
    return f"{parts.scheme}://{host}" + (f":{port}" if port and port != DEFAULT_PORTS[parts.scheme] else "")


def allowed_origins(
    scheme: str, port: int, hosts: Iterable[str], extra: Iterable[str] = ()
) -> frozenset[str]:
    """The origins of the pages a server on `scheme`/`port` serves under `hosts`, plus `extra`."""
    found = {normalize_origin(f"{scheme}://{host}:{port}") for host in hosts}
    return frozenset(found | {normalize_origin(o) for o in extra})


TOKEN_IN_QUERY = re.compile(rf"(?<=[?&]{TOKEN_PARAM}=)[^&\s\"']*")


class _RedactToken(logging.Filter):
    """Blanks the token, and any `token=` query value (a wrong guess too), out of a log record:
    aiohttp's access log prints the request line."""

    def __init__(self, token: str | None):
        super().__init__()
        self.token = token

    def filter(self, record: logging.LogRecord) -> bool:
        text = record.getMessage()
        redacted = TOKEN_IN_QUERY.sub("<token>", text)
        if self.token:
            redacted = redacted.replace(self.token, "<token>")
        if redacted != text:
            record.msg, record.args = redacted, None
        return True


@dataclass
class Guard:
    """The origin and token checks of one server (see the module's docstring)."""

    token: str | None
    public: frozenset[str] | set[str] = frozenset()  # paths served without the token (origin still checked)
    logger: str = "vrdemo.webguard"
    origins: frozenset[str] = frozenset()  # set by serve_at(); empty: every browser page is refused
    hosts: frozenset[str] = frozenset()  # the Host header values allowed (host[:port]), set by serve_at()
    scheme: str = "http"
    refused: dict = field(default_factory=lambda: {"origin": 0, "token": 0, "host": 0})

    def serve_at(self, scheme: str, port: int, hosts: Iterable[str], extra: Iterable[str] = ()) -> None:
        self.origins = allowed_origins(scheme, port, hosts, extra)
        self.scheme = scheme
        self.hosts = frozenset(urlsplit(origin).netloc for origin in self.origins)

    @property
    def log(self) -> logging.Logger:
        return logging.getLogger(self.logger)

    def origin_allowed(self, request: web.BaseRequest) -> bool:
        origin = request.headers.get("Origin")
        if origin is None:
            return True
        try:
            return normalize_origin(origin) in self.origins
        except ValueError:  # "null" (a sandboxed frame, a file://), or garbage
            return False

    def host_allowed(self, request: web.BaseRequest) -> bool:
        host = request.headers.get("Host")
        if host is None:
            return False
        try:
            return urlsplit(normalize_origin(f"{self.scheme}://{host}")).netloc in self.hosts
        except ValueError:
            return False

    def _refuse_header(self, request: web.BaseRequest, header: str, why: str, allowed: frozenset[str]) -> str:
        """Count and log a refusal for what `header` says (cut short); returns that value."""
        self.refused[header.lower()] += 1
        value = request.headers.get(header, "")[:200]
        self.log.warning(
            "refused %s %s for %s %r: %s (allowed: %s; --allow-origin adds one)",
            request.method,
            request.path,
            header.lower(),
            value,
            why,
            ", ".join(sorted(allowed)) or "none yet",
        )
        return value

    def refuse_host(self, request: web.BaseRequest) -> web.HTTPMisdirectedRequest:
        """The 421 for a request naming another host (a DNS-rebound page), logged with the name."""
        host = self._refuse_header(request, "Host", "not a name of this server", self.hosts)
        return web.HTTPMisdirectedRequest(text=f"host {host!r} is not this server's name\n")

    def refuse_origin(self, request: web.BaseRequest) -> web.HTTPForbidden:
        """The 403 for a page that is not this server's, logged with its origin."""
        origin = self._refuse_header(request, "Origin", "not a page this server serves", self.origins)
        return web.HTTPForbidden(text=f"origin {origin!r} may not use this server: only its own page may\n")

    def refuse_token(self, request: web.BaseRequest, given: str | None) -> web.HTTPUnauthorized:
        """The 401 for a request without the right token; what it gave is not logged."""
        self.refused["token"] += 1
        what = "no token" if given is None else "a wrong token"
        self.log.warning("refused %s %s from %s: %s", request.method, request.path, request.remote, what)
        return web.HTTPUnauthorized(
            text=f"{what}: open the URL the command printed (it ends in ?token=...)\n",
            headers={"WWW-Authenticate": 'Bearer realm="vrdemo"'},
        )

    def check(self, request: web.BaseRequest) -> web.HTTPException | None:
        """The refusal `request` earns, or None when it may go on."""
        if not self.host_allowed(request):
            return self.refuse_host(request)
        if not self.origin_allowed(request):
            return self.refuse_origin(request)
        if self.token is None or request.path in self.public:
            return None
        given = request_token(request)
        if not tokens_match(given, self.token):
            return self.refuse_token(request, given)
        return None

    @web.middleware
    async def middleware(self, request: web.Request, handler):
        refusal = self.check(request)
        if refusal is not None:
            raise refusal
        return await handler(request)

    async def _redacting_logs(self, app: web.Application) -> AsyncIterator[None]:
        loggers = [logging.getLogger(name) for name in (*AIOHTTP_LOGGERS, self.logger)]
        redact = _RedactToken(self.token)
        for log in loggers:
            log.addFilter(redact)
        try:
            yield
        finally:
            for log in loggers:
                log.removeFilter(redact)

    def install(self, app: web.Application) -> None:
        """Check every request of `app`; keep the token out of aiohttp's log records while it runs."""
        app.middlewares.append(self.middleware)
        app.cleanup_ctx.append(self._redacting_logs)


def app_runner(app: web.Application, request_timeout_s: float) -> web.AppRunner:
    """The runner of a local web app: no access log (the token is in request lines), and a
    connection that has not sent a whole request head `request_timeout_s` after connecting, or
    after its last answer, is closed (aiohttp's keep-alive timer covers both), so slow or idle
    connections (slow-loris) hold nothing. An upgraded WebSocket is its handler's to time out."""
    return web.AppRunner(app, access_log=None, keepalive_timeout=request_timeout_s)
