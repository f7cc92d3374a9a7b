"""The clinician's page, served from the run's own asyncio loop with aiohttp (HTTP, WebSocket and files in one
well-kept asyncio library, started and stopped inside our loop with ``AppRunner``; no second server process,
no thread touching the learner).

Security: bound to loopback by default; any other address needs a token. Every control is a POST carrying the
token in ``X-Gripdrive-Token`` (a header a page of another origin cannot set without a CORS preflight, which
this server never grants) and, from a browser, an ``Origin`` of this very server; the WebSocket and the report
need the token too. On loopback the page itself carries the token (anything local can read it anyway) and the
``Host`` header must name loopback (a DNS-rebinding page cannot reach the server under another name); on any
other address the page is served only with ``?token=``. The page loads nothing from the internet: its script
and style ship in ``assets/``.
"""

from __future__ import annotations

import asyncio
import contextlib
import hmac
import html
import ipaddress
import json
import logging
from importlib import resources
from typing import Any

from aiohttp import WSMsgType, web

from .controls import ControlError, RunControls
from .model import ViewModel
from .report import visit_report

log = logging.getLogger(__name__)

UPDATE_PERIOD_S = 0.1  # ≤ 10 updates a second to each page
ASSETS = ("view.js", "view.css")
CONTENT_TYPES = {".js": "text/javascript", ".css": "text/css"}
MAX_CONTROL_BYTES = 4096
LOOPBACK_NAMES = ("localhost",)


def is_loopback(host: str) -> bool:
    if host in LOOPBACK_NAMES:
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def parse_address(text: str, default_host: str = "127.0.0.1") -> tuple[str, int]:
    """``[HOST:]PORT`` → (host, port); ValueError with the reason."""
    host, _, port = text.rpartition(":")
    host = host.strip("[]") or default_host
    if not port.isdigit() or not 0 <= int(port) <= 65535:
        raise ValueError(f"{text!r}: expected [HOST:]PORT with a port 0-65535")
    return host, int(port)


class ViewServer:
    def __init__(self, model: ViewModel, controls: RunControls | None, host: str, port: int,
                 token: str) -> None:
        if not token:
            raise ValueError("a token is needed")
        self.model, self.controls, self.host, self.port, self.token = model, controls, host, port, token
        self.loopback = is_loopback(host)
        self.clients = 0
        self._runner: web.AppRunner | None = None
        self._sockets: set[web.WebSocketResponse] = set()
        app = web.Application(client_max_size=MAX_CONTROL_BYTES)
        app.router.add_get("/", self._page)
        app.router.add_get("/assets/{name}", self._asset)
        app.router.add_get("/ws", self._ws)
        app.router.add_post("/api/control", self._control)
        app.router.add_get("/report", self._report)
        self.app = app

    # ----- lifecycle ------------------------------------------------------------------------------------
    async def start(self) -> str:
        """Serve; returns the page's address (with the token where the page needs it)."""
        self._runner = web.AppRunner(self.app, access_log=None, handle_signals=False)
        await self._runner.setup()
        await web.TCPSite(self._runner, self.host, self.port).start()
        self.port = self._runner.addresses[0][1]  # the one bound (port 0: the kernel chose)
        return self.url

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/" + ("" if self.loopback else f"?token={self.token}")

    async def stop(self) -> None:
        for ws in list(self._sockets):
            with contextlib.suppress(Exception):
                await ws.close()
        if self._runner is not None:
            await self._runner.cleanup()
            self._runner = None

    # ----- checks ---------------------------------------------------------------------------------------
    def _token_ok(self, request: web.Request) -> bool:
        given = request.headers.get("X-Gripdrive-Token") or request.query.get("token") or ""
        return hmac.compare_digest(given.encode(), self.token.encode())

    def _origin_ok(self, request: web.Request) -> bool:
        origin = request.headers.get("Origin")
        return origin is None or origin == f"http://{request.host}"

    def _host_ok(self, request: web.Request) -> bool:
        if not self.loopback:
            return True
        name = request.host.rsplit(":", 1)[0] if not request.host.startswith("[") else request.host[1:].split("]")[0]
        return is_loopback(name)

    def _refuse(self, request: web.Request, need_token: bool) -> web.Response | None:
        if not self._host_ok(request):
            return _error(403, "this page answers to a loopback name only (127.0.0.1, localhost)")
        if not self._origin_ok(request):
            return _error(403, "a request from another origin is refused")
        if need_token and not self._token_ok(request):
            return _error(403, "missing or wrong token")
        return None

    # ----- handlers -------------------------------------------------------------------------------------
    async def _page(self, request: web.Request) -> web.StreamResponse:
        refused = self._refuse(request, need_token=not self.loopback)
        if refused is not None:
            return refused
        page = resources.files(__package__).joinpath("assets/view.html").read_text(encoding="utf-8")
        page = page.replace("{{TOKEN}}", html.escape(self.token, quote=True))
        page = page.replace("{{CONTROLS}}", "live" if self.controls is not None else "replay")
        return web.Response(text=page, content_type="text/html",
                            headers={"Cache-Control": "no-store", "X-Frame-Options": "DENY",
                                     "Content-Security-Policy": "default-src 'self'; img-src 'self' data:; "
                                                                "connect-src 'self'; frame-ancestors 'none'"})

    async def _asset(self, request: web.Request) -> web.StreamResponse:
        name = request.match_info["name"]
        if name not in ASSETS:
            return _error(404, "no such file")
        body = resources.files(__package__).joinpath(f"assets/{name}").read_bytes()
        return web.Response(body=body, content_type=CONTENT_TYPES[name[name.rfind("."):]])

    async def _ws(self, request: web.Request) -> web.StreamResponse:
        refused = self._refuse(request, need_token=True)
        if refused is not None:
            return refused
        ws = web.WebSocketResponse(heartbeat=10.0)
        await ws.prepare(request)
        self._sockets.add(ws)
        self.clients += 1
        sender = asyncio.create_task(self._push(ws))
        try:
            async for msg in ws:  # the page sends nothing that matters; this notices it leaving
                if msg.type is WSMsgType.ERROR:
                    break
        finally:
            sender.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await sender
            self.clients -= 1
            self._sockets.discard(ws)
        return ws

    async def _push(self, ws: web.WebSocketResponse) -> None:
        sent_version = -1
        while not ws.closed:
            update: dict[str, Any] = {"now": self.model.now()}
            if self.model.version != sent_version:
                sent_version = self.model.version
                update["history"] = self.model.history()
            try:
                await ws.send_str(json.dumps(update, separators=(",", ":")))
            except (ConnectionError, RuntimeError):
                return
            await asyncio.sleep(UPDATE_PERIOD_S)

    async def _control(self, request: web.Request) -> web.StreamResponse:
        refused = self._refuse(request, need_token=True)
        if refused is not None:
            return refused
        if self.controls is None:
            return _error(409, "a finished run (a log replay) has no controls")
        try:
            message = await request.json()
        except web.HTTPRequestEntityTooLarge:
            return _error(413, f"a control is at most {MAX_CONTROL_BYTES} bytes")
        except (json.JSONDecodeError, UnicodeDecodeError, ValueError):
            return _error(400, "the body is not JSON")
        try:
            entry = self.controls.apply(message, request.remote or "?")
        except ControlError as e:
            return _error(400, str(e))
        return web.json_response({"ok": True, "control": entry})

    async def _report(self, request: web.Request) -> web.StreamResponse:
        refused = self._refuse(request, need_token=True)
        if refused is not None:
            return refused
        name = f"gripdrive-visit-{self.model.run_info.get('run_id') or 'run'}.html"
        return web.Response(text=visit_report(self.model.now(), self.model.history()), content_type="text/html",
                            headers={"Content-Disposition": f'attachment; filename="{name}"'})


def _error(status: int, message: str) -> web.Response:
    return web.json_response({"ok": False, "error": message}, status=status)
