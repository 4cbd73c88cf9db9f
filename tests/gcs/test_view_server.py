"""The operator view's server over real loopback sockets: the handshake, the token, the
origin check, frames, refusals, and a page that stops reading (dropped, the run goes on)."""

from __future__ import annotations

import asyncio
import base64
import json
import os
import socket
import time
import urllib.request

import aiohttp
import pytest

from gcs.view.server import ViewServer, parse_address


class FakeLive:
    """A live frame source: records the commands it was given."""

    mode = "live"

    def __init__(self, n: int = 3) -> None:
        self.n = n
        self.commands = []

    def static(self, *, commands: bool) -> dict:
        return {"type": "static", "mode": "live", "commands": commands, "vehicles": [{"sysid": i + 1} for i in range(3)]}

    def submit_command(self, command: dict, reply) -> None:
        if command["sysids"] != "all" and any(s > self.n for s in command["sysids"]):
            raise ValueError(f"no vehicle {command['sysids'][0]} in this mission")
        self.commands.append(command)
        reply({"type": "ack", "id": command["id"], "ok": True, "results": {}, "error": ""})


def frame(seq: int, pad: int = 0) -> dict:
    return {"type": "frame", "seq": seq, "t": seq * 0.2, "counts": {"vehicles": 3}, "pad": "x" * pad}


@pytest.fixture
def server():
    s = ViewServer(FakeLive(), port=0, send_timeout_s=1.0, max_buffer_bytes=256 * 1024).start()
    yield s
    s.close()


async def _session(server, *, token=None, origin=None):
    headers = {"Origin": origin} if origin else {}
    sess = aiohttp.ClientSession()
    ws = await sess.ws_connect(f"http://127.0.0.1:{server.port}/ws", headers=headers)
    await ws.send_json({"type": "hello", "token": token if token is not None else ""})
    static = await ws.receive_json(timeout=5)
    return sess, ws, static


async def _next(ws, kind: str, *, timeout_s: float = 5.0) -> dict:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        msg = await ws.receive_json(timeout=max(deadline - time.monotonic(), 0.01))
        if msg["type"] == kind:
            return msg
    raise AssertionError(f"no {kind} within {timeout_s} s")


def test_parse_address() -> None:
    assert parse_address("127.0.0.1:8080") == ("127.0.0.1", 8080)
    assert parse_address(":0") == ("127.0.0.1", 0)
    assert parse_address("localhost") == ("localhost", 0)
    assert parse_address("[::1]:9000") == ("::1", 9000)
    with pytest.raises(ValueError, match="not a number"):
        parse_address("127.0.0.1:http")
    with pytest.raises(ValueError, match="0-65535"):
        parse_address("127.0.0.1:70000")


def test_page_and_assets_served_and_nothing_else(server) -> None:
    base = f"http://127.0.0.1:{server.port}"
    with urllib.request.urlopen(base + "/", timeout=5) as r:
        assert r.status == 200 and b"<html" in r.read().lower()
    for name in ("view.js", "view.css"):
        with urllib.request.urlopen(f"{base}/static/{name}", timeout=5) as r:
            assert r.status == 200 and len(r.read()) > 100
    for bad in ("/static/server.py", "/static/..%2Fserver.py", "/static/%2e%2e/protocol.py", "/ws.py"):
        with pytest.raises(urllib.error.HTTPError) as e:
            urllib.request.urlopen(base + bad, timeout=5)
        assert e.value.code == 404
    assert server.url.startswith(f"http://127.0.0.1:{server.port}/#token=")
    assert len(server.token) >= 20


def test_token_decides_commands_and_frames_arrive_newest(server) -> None:
    async def go():
        sess, ws, static = await _session(server, token=server.token)
        assert static["type"] == "static" and static["commands"] is True
        sess2, ws2, static2 = await _session(server, token="wrong")
        assert static2["commands"] is False
        for k in range(1, 4):
            server.publish(frame(k))
            got = await _next(ws, "frame")
            assert got["seq"] == k
        # Both pages get the frames; the one without the token may watch, not command.
        assert (await _next(ws2, "frame"))["seq"] >= 1
        await ws2.send_json({"type": "command", "id": "x", "action": "hold", "sysids": [1], "token": "wrong"})
        ack = await _next(ws2, "ack")
        assert ack["ok"] is False and "token" in ack["error"]
        await ws.send_json({"type": "command", "id": "y", "action": "rtl", "sysids": "all", "token": server.token})
        ack = await _next(ws, "ack")
        assert ack["ok"] is True and ack["id"] == "y"
        for bad, why in ((dict(action="land", sysids=[1]), "unknown action"),
                         (dict(action="hold", sysids=[True]), "sysids"),
                         (dict(action="hold", sysids=[]), "sysids"),
                         (dict(action="hold", sysids=[9]), "no vehicle 9")):
            await ws.send_json({"type": "command", "id": "z", "token": server.token, **bad})
            ack = await _next(ws, "ack")
            assert ack["ok"] is False and why in ack["error"], (bad, ack)
        await ws.send_str("{not json")
        await ws.send_json({"type": "no-such"})
        server.publish(frame(99))
        assert (await _next(ws, "frame"))["seq"] == 99      # still served after bad messages
        for s in (sess, sess2):
            await s.close()

    asyncio.run(go())
    assert server.source.commands == [{"id": "y", "action": "rtl", "sysids": "all"}]
    assert server.counters["refused_commands"] == 5
    assert server.counters["bad_messages"] == 2
    with urllib.request.urlopen(f"http://127.0.0.1:{server.port}/state.json", timeout=5) as r:
        state = json.loads(r.read())
    assert state["last_frame"]["seq"] == 99 and state["refused_commands"] == 5
    assert server.token not in json.dumps(state)


def test_another_origin_is_refused_at_the_handshake(server) -> None:
    async def go():
        async with aiohttp.ClientSession() as sess:
            with pytest.raises(aiohttp.WSServerHandshakeError) as e:
                await sess.ws_connect(f"http://127.0.0.1:{server.port}/ws", headers={"Origin": "http://evil.example"})
            assert e.value.status == 403
        sess, ws, static = await _session(server, token=server.token, origin=f"http://127.0.0.1:{server.port}")
        assert static["commands"] is True
        await sess.close()

    asyncio.run(go())
    assert server.counters["refused_origin"] == 1


def _raw_websocket(port: int) -> socket.socket:
    """A page that shakes hands, says hello and then never reads again."""
    s = socket.create_connection(("127.0.0.1", port), timeout=5)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    key = base64.b64encode(os.urandom(16)).decode()
    s.sendall((f"GET /ws HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
               f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n").encode())
    head = b""
    while b"\r\n\r\n" not in head:
        head += s.recv(1)
    assert b" 101 " in head.split(b"\r\n")[0]
    payload = json.dumps({"type": "hello", "token": ""}).encode()
    mask = os.urandom(4)
    s.sendall(bytes([0x81, 0x80 | len(payload)]) + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(payload)))
    return s


def test_a_page_that_stops_reading_is_dropped_and_the_others_go_on(server) -> None:
    stuck = _raw_websocket(server.port)
    try:
        async def go():
            sess, ws, _ = await _session(server)
            seen = 0
            deadline = time.monotonic() + 20.0
            k = 0
            while server.counters["dropped_clients"] == 0 and time.monotonic() < deadline:
                k += 1
                t0 = time.perf_counter()
                server.publish(frame(k, pad=64 * 1024))
                assert time.perf_counter() - t0 < 0.5      # publishing never waits on a page
                got = await _next(ws, "frame")
                seen = max(seen, got["seq"])
            assert server.counters["dropped_clients"] == 1
            server.publish(frame(k + 1))
            assert (await _next(ws, "frame"))["seq"] == k + 1
            await sess.close()
            return seen

        seen = asyncio.run(go())
        assert seen > 1
    finally:
        stuck.close()


def test_a_taken_port_is_a_clear_error(server) -> None:
    with pytest.raises(OSError):
        ViewServer(FakeLive(), port=server.port).start()
