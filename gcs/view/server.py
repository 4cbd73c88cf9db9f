"""The operator view's web server: the page, its assets, and a websocket of frames.

One aiohttp server on its own thread and event loop, so the ground station's loop never
waits on a browser: the loop hands each new frame over with :meth:`ViewServer.publish`,
which only schedules it (``call_soon_threadsafe``) and returns. The server serialises a
live frame once and gives every page the newest one; a page that has not taken the last
one when the next arrives simply skips it. A page that stops reading (its socket's send
buffer full for :attr:`ViewServer.send_timeout_s`, or more than ``max_buffer_bytes``
queued) is dropped and counted; the run goes on.

Security, for a server that can switch vehicles' modes:

* it binds to loopback unless told otherwise;
* a websocket whose ``Origin`` is not this server's own (another site open in the same
  browser) is refused at the handshake and counted;
* a command must carry the run's token, which is printed at start as the URL's fragment
  (``#token=...``): browsers never send a fragment in a request, and the server keeps no
  access log, so the token is in no log;
* a refused command is answered (``ack`` with the reason) and counted.

Aiohttp was chosen because one well-kept library serves the HTTP page, the static files
and the websocket on asyncio, with back-pressure on every send (``send_str`` waits for
the socket to drain), and needs no framework of ours.
"""

from __future__ import annotations

import asyncio
import hmac
import json
import math
import secrets
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

from .protocol import ACTIONS, FRAME_HZ

__all__ = ["ClientPlayback", "ViewServer", "parse_address"]

STATIC_DIR = Path(__file__).parent / "static"
#: The files the server hands out (nothing else under the package is reachable).
ASSETS = {"view.js": "text/javascript", "view.css": "text/css"}
#: Largest message a page may send (commands are a few hundred bytes).
MAX_MESSAGE_BYTES = 16 * 1024


def _rect_ok(rect) -> bool:
    if not (isinstance(rect, list) and len(rect) == 4):
        return False
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in rect):
        return False
    return rect[0] < rect[2] and rect[1] < rect[3]


def parse_address(text: str) -> tuple[str, int]:
    """``HOST:PORT`` (``PORT`` 0: a free one), ``:PORT`` or ``HOST`` -> ``(host, port)``.

    Raises
    ------
    ValueError
        A port that is not an integer in 0-65535.
    """
    text = text.strip()
    host, sep, port = text.rpartition(":")
    if not sep:
        host, port = text, "0"
    host = host.strip("[]") or "127.0.0.1"
    try:
        p = int(port)
    except ValueError:
        raise ValueError(f"--view wants HOST:PORT, got {text!r} (port {port!r} is not a number)") from None
    if not 0 <= p <= 65535:
        raise ValueError(f"--view port must be in 0-65535, got {p}")
    return host, p


@dataclass
class ClientPlayback:
    """A replay page's own clock: where it is, whether it plays, and how fast."""

    t: float
    playing: bool = True
    speed: float = 1.0


@dataclass(eq=False)
class _Client:
    ws: object
    playback: ClientPlayback | None
    ready: bool = False            # said hello: frames may go
    commands: bool = False         # said hello with the run's token
    wake: asyncio.Event = field(default_factory=asyncio.Event)
    lock: asyncio.Lock = field(default_factory=asyncio.Lock)
    seq: int = 0


class ViewServer:
    """Serve the page over a frame source, on a thread of its own.

    Parameters
    ----------
    source : object
        ``mode`` (``"live"`` or ``"replay"``) and ``static(commands=bool) -> dict``. A live
        source gets its frames through :meth:`publish` and takes commands through
        ``submit_command(command: dict, reply)``; a replay source has ``span`` and
        ``frame_at(t, seq=, playing=, speed=) -> dict``.
    host : str
        Address to bind (``127.0.0.1``).
    port : int
        0 for a free port (read :attr:`port` after :meth:`start`).
    token : str, optional
        The operator's token (default: a fresh random one).
    frame_hz : float
        Replay frames per second per page (live frames go out as they are published).
    send_timeout_s : float
        A page whose socket takes longer than this to take one frame is dropped.
    max_buffer_bytes : int
        A page with more than this waiting in its socket's buffer is dropped.
    """

    def __init__(self, source, *, host: str = "127.0.0.1", port: int = 0, token: str | None = None,
                 frame_hz: float = FRAME_HZ, send_timeout_s: float = 2.0,
                 max_buffer_bytes: int = 4 * 1024 * 1024) -> None:
        if not frame_hz > 0:
            raise ValueError("frame_hz must be > 0")
        self.source = source
        self.host, self.port = host, int(port)
        self.token = token or secrets.token_urlsafe(18)
        self.frame_hz = float(frame_hz)
        self.send_timeout_s = float(send_timeout_s)
        self.max_buffer_bytes = int(max_buffer_bytes)
        self.counters = {"connections": 0, "frames_sent": 0, "frames_published": 0, "dropped_clients": 0,
                         "refused_origin": 0, "refused_commands": 0, "commands": 0, "bad_messages": 0}
        self.frame_ms: deque = deque(maxlen=512)     # server time per published live frame
        self._latest_text: str | None = None
        self._latest_counts: dict = {}
        self._clients: set[_Client] = set()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self._stopping: asyncio.Event | None = None

    # -- the thread ----------------------------------------------------------------------
    @property
    def url(self) -> str:
        """The page's address with the token in its fragment (say it to the operator only)."""
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/#token={self.token}"

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive() and self._ready.is_set()

    def start(self, *, timeout_s: float = 10.0) -> "ViewServer":
        """Bind and serve in the background; raises OSError when the address is taken."""
        self._thread = threading.Thread(target=self._run, name="gcs-view", daemon=True)
        self._thread.start()
        if not self._ready.wait(timeout_s):
            raise TimeoutError(f"the view server did not start within {timeout_s} s")
        if self._error is not None:
            raise self._error
        return self

    def close(self, *, timeout_s: float = 5.0) -> None:
        """Close every page's socket and stop the thread."""
        loop, stopping = self._loop, self._stopping
        if loop is not None and stopping is not None and not loop.is_closed():
            try:
                loop.call_soon_threadsafe(stopping.set)
            except RuntimeError:      # the loop closed already
                pass
        if self._thread is not None:
            self._thread.join(timeout_s)

    def disconnect_all(self, *, timeout_s: float = 5.0) -> int:
        """Close every page's websocket now (the pages reconnect by themselves); returns
        how many were closed. For tests of the page's reconnect, and for an operator who
        wants every open page to say hello (and show its token) again."""
        async def close_all() -> int:
            clients = list(self._clients)
            for c in clients:
                await c.ws.close()
            return len(clients)
        return asyncio.run_coroutine_threadsafe(close_all(), self._loop).result(timeout_s)

    def _run(self) -> None:
        loop = asyncio.new_event_loop()
        self._loop = loop
        try:
            loop.run_until_complete(self._serve())
        except BaseException as exc:  # noqa: BLE001 - reported to start(), never raised in the thread
            self._error = exc
            self._ready.set()
        finally:
            loop.close()

    async def _serve(self) -> None:
        from aiohttp import web

        self._stopping = asyncio.Event()
        app = web.Application(client_max_size=MAX_MESSAGE_BYTES)
        app.router.add_get("/", self._index)
        app.router.add_get("/static/{name}", self._asset)
        app.router.add_get("/state.json", self._state)
        app.router.add_get("/ws", self._websocket)
        runner = web.AppRunner(app, access_log=None, handle_signals=False)
        await runner.setup()
        try:
            site = web.TCPSite(runner, self.host, self.port)
            await site.start()
            self.port = site._server.sockets[0].getsockname()[1]
            self._ready.set()
            await self._stopping.wait()
            for c in list(self._clients):
                await c.ws.close()
        finally:
            await runner.cleanup()

    def cpu_s(self, *, timeout_s: float = 5.0) -> float:
        """CPU seconds the server's thread has used so far (its whole work: serialising,
        handshakes, every send), for the benchmark."""
        async def read() -> float:
            return time.thread_time()
        return asyncio.run_coroutine_threadsafe(read(), self._loop).result(timeout_s)

    # -- live frames ---------------------------------------------------------------------
    def publish(self, frame: dict) -> None:
        """Hand a new live frame to every page; returns at once (never blocks the caller)."""
        loop = self._loop
        if loop is None or not self._ready.is_set() or loop.is_closed():
            return
        try:
            loop.call_soon_threadsafe(self._on_frame, frame)
        except RuntimeError:   # the loop is closing
            pass

    def _on_frame(self, frame: dict) -> None:
        t0 = time.perf_counter()
        self._latest_text = json.dumps(frame, separators=(",", ":"))
        self._latest_counts = dict(frame.get("counts") or {}, seq=frame.get("seq"), t=frame.get("t"))
        self.counters["frames_published"] += 1
        for c in self._clients:
            c.wake.set()
        self.frame_ms.append((time.perf_counter() - t0) * 1e3)

    # -- replies from other threads ------------------------------------------------------
    def _reply_to(self, client: _Client):
        """A thread-safe ``reply(message)`` that sends ``message`` to ``client``'s page."""
        def reply(message: dict) -> None:
            loop = self._loop
            if loop is None or loop.is_closed():
                return
            try:
                loop.call_soon_threadsafe(lambda: asyncio.ensure_future(self._send(client, message)))
            except RuntimeError:
                pass
        return reply

    # -- HTTP ----------------------------------------------------------------------------
    async def _index(self, request):
        from aiohttp import web

        return web.Response(body=(STATIC_DIR / "index.html").read_bytes(), content_type="text/html",
                            headers={"Cache-Control": "no-cache"})

    async def _asset(self, request):
        from aiohttp import web

        name = request.match_info["name"]
        if name not in ASSETS:
            raise web.HTTPNotFound()
        return web.Response(body=(STATIC_DIR / name).read_bytes(), content_type=ASSETS[name],
                            headers={"Cache-Control": "no-cache"})

    async def _state(self, request):
        """Counters and the last frame's counts (for tests and monitoring; no token needed,
        nothing in it commands anything)."""
        from aiohttp import web

        return web.json_response({"mode": self.source.mode, "clients": len(self._clients),
                                  "last_frame": self._latest_counts, **self.counters})

    def _same_origin(self, origin: str, request) -> bool:
        ours = {f"http://{request.host}", f"http://127.0.0.1:{self.port}", f"http://localhost:{self.port}",
                f"http://{self.host}:{self.port}"}
        return origin in ours

    async def _websocket(self, request):
        from aiohttp import WSMsgType, web

        origin = request.headers.get("Origin")
        if origin is not None and not self._same_origin(origin, request):
            self.counters["refused_origin"] += 1
            return web.Response(status=403, text=f"origin {origin} is not this page's")
        ws = web.WebSocketResponse(heartbeat=10.0, max_msg_size=MAX_MESSAGE_BYTES)
        await ws.prepare(request)
        span = getattr(self.source, "span", None)
        client = _Client(ws, ClientPlayback(t=float(span[0])) if self.source.mode == "replay" else None)
        self._clients.add(client)
        self.counters["connections"] += 1
        sender = asyncio.ensure_future(self._send_frames(client))
        try:
            async for msg in ws:
                if msg.type == WSMsgType.TEXT:
                    await self._on_message(client, msg.data)
                elif msg.type == WSMsgType.BINARY:
                    self.counters["bad_messages"] += 1
        finally:
            sender.cancel()
            await asyncio.gather(sender, return_exceptions=True)
            self._clients.discard(client)
        return ws

    # -- messages from a page ------------------------------------------------------------
    async def _on_message(self, client: _Client, data: str) -> None:
        try:
            msg = json.loads(data)
            kind = msg["type"]
        except (ValueError, KeyError, TypeError):
            self.counters["bad_messages"] += 1
            return
        if kind == "hello":
            client.commands = self._token_ok(msg.get("token")) and self.source.mode == "live"
            await self._send(client, self.source.static(commands=client.commands))
            client.ready = True
            client.wake.set()
        elif kind == "command":
            await self._on_command(client, msg)
        elif kind == "replay" and client.playback is not None:
            self._on_replay(client.playback, msg)
            client.wake.set()
        else:
            self.counters["bad_messages"] += 1

    def _token_ok(self, token) -> bool:
        return isinstance(token, str) and hmac.compare_digest(token.encode(), self.token.encode())

    async def _on_command(self, client: _Client, msg: dict) -> None:
        cid = str(msg.get("id", ""))[:64]
        action, sysids = msg.get("action"), msg.get("sysids")
        error = ""
        if not self._token_ok(msg.get("token")):
            error = "refused: no valid token (open the URL the ground station printed at start)"
        elif self.source.mode != "live":
            error = "refused: this is a replay; there is nothing to command"
        elif action not in ACTIONS and action != "obstacle":
            error = f"refused: unknown action {action!r} (one of {', '.join(ACTIONS)}, obstacle)"
        elif action == "obstacle" and not _rect_ok(msg.get("rect")):
            error = "refused: an obstacle needs rect [x0, y0, x1, y1] (ENU m, finite, x0 < x1, y0 < y1)"
        elif action != "obstacle" and not (sysids == "all" or (
                isinstance(sysids, list) and sysids
                and all(isinstance(s, int) and not isinstance(s, bool) for s in sysids))):
            error = "refused: sysids must be \"all\" or a list of vehicle ids"
        if error:
            self.counters["refused_commands"] += 1
            await self._send(client, {"type": "ack", "id": cid, "action": action, "sysids": sysids, "ok": False,
                                      "results": {}, "error": error})
            return
        self.counters["commands"] += 1
        command = {"id": cid, "action": action, "sysids": sysids}
        if action == "obstacle":
            command = {"id": cid, "action": action, "sysids": "all", "rect": [float(v) for v in msg["rect"]]}
        try:
            self.source.submit_command(command, self._reply_to(client))
        except ValueError as exc:          # e.g. a vehicle the run does not know
            self.counters["refused_commands"] += 1
            await self._send(client, {"type": "ack", "id": cid, "action": action, "sysids": sysids, "ok": False,
                                      "results": {}, "error": f"refused: {exc}"})

    def update_static(self) -> None:
        """Send every page the source's ``static`` message again (the obstacles changed);
        returns at once."""
        loop = self._loop
        if loop is None or loop.is_closed():
            return

        async def resend() -> None:
            for c in list(self._clients):
                if c.ready:
                    await self._send(c, self.source.static(commands=c.commands))

        try:
            loop.call_soon_threadsafe(lambda: asyncio.ensure_future(resend()))
        except RuntimeError:
            pass

    def _on_replay(self, pb: ClientPlayback, msg: dict) -> None:
        t0, t1 = self.source.span
        op = msg.get("op")
        try:
            if op == "play":
                pb.playing = True
            elif op == "pause":
                pb.playing = False
            elif op == "seek":
                pb.t = min(max(float(msg["t"]), t0), t1)
            elif op == "speed":
                s = float(msg["speed"])
                if not 0 < s <= 1000:
                    raise ValueError(s)
                pb.speed = s
            else:
                raise ValueError(op)
        except (KeyError, TypeError, ValueError):
            self.counters["bad_messages"] += 1

    # -- frames to a page ----------------------------------------------------------------
    async def _send(self, client: _Client, message: dict | str) -> bool:
        """Send one message; a page that does not take it in time is dropped (False)."""
        text = message if isinstance(message, str) else json.dumps(message, separators=(",", ":"))
        ws = client.ws
        if ws.closed:
            return False
        transport = getattr(getattr(ws, "_req", None), "transport", None)
        try:
            if transport is not None and transport.get_write_buffer_size() > self.max_buffer_bytes:
                raise TimeoutError("send buffer full")
            async with client.lock:
                await asyncio.wait_for(ws.send_str(text), self.send_timeout_s)
            return True
        except (TimeoutError, asyncio.TimeoutError, ConnectionError, RuntimeError):
            await self._drop(client)
            return False

    async def _drop(self, client: _Client) -> None:
        if client in self._clients:
            self._clients.discard(client)
            self.counters["dropped_clients"] += 1
        try:
            await asyncio.wait_for(client.ws.close(), 1.0)
        except Exception:   # noqa: BLE001 - it is being dropped because it does not answer
            pass

    async def _send_frames(self, client: _Client) -> None:
        if client.playback is None:
            await self._send_live(client)
        else:
            await self._send_replay(client)

    async def _send_live(self, client: _Client) -> None:
        while not client.ws.closed:
            await client.wake.wait()
            client.wake.clear()
            if client.ready and self._latest_text is not None:
                if not await self._send(client, self._latest_text):
                    return
                self.counters["frames_sent"] += 1

    async def _send_replay(self, client: _Client) -> None:
        pb, period = client.playback, 1.0 / self.frame_hz
        t0, t1 = self.source.span
        last = time.monotonic()
        while not client.ws.closed:
            try:
                await asyncio.wait_for(client.wake.wait(), period)
            except (TimeoutError, asyncio.TimeoutError):
                pass
            client.wake.clear()
            now = time.monotonic()
            if pb.playing:
                pb.t = min(pb.t + (now - last) * pb.speed, t1)
                if pb.t >= t1:
                    pb.playing = False
            last = now
            if not client.ready:
                continue
            client.seq += 1
            frame = self.source.frame_at(pb.t, seq=client.seq, playing=pb.playing, speed=pb.speed)
            if not await self._send(client, frame):
                return
            self.counters["frames_sent"] += 1
            self._latest_counts = dict(frame.get("counts") or {}, seq=frame.get("seq"), t=frame.get("t"))
            if pb.t < t0:
                pb.t = t0
