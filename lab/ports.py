"""Free UDP ports on loopback, for the demo and the loopback tests."""

from __future__ import annotations

import socket

__all__ = ["free_port_base", "free_udp_port", "udp_port_is_free"]


def udp_port_is_free(port: int, host: str = "127.0.0.1") -> bool:
    """Whether a UDP socket can bind ``host:port`` now."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        s.bind((host, port))
        return True
    except OSError:
        return False
    finally:
        s.close()


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that nothing holds now (the OS picks it)."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]
    finally:
        s.close()


def free_port_base(n: int, *, step: int = 10, tries: int = 60) -> int:
    """A base port ``p`` with ``p + step * i`` free on 127.0.0.1 for every ``i < n``.

    The base is one the OS hands out (so parallel test workers do not all try the same
    block), and every port of the block is checked, not assumed.

    Raises
    ------
    RuntimeError
        No such block after ``tries`` attempts.
    """
    if n < 1:
        raise ValueError("n must be >= 1")
    for _ in range(tries):
        base = free_udp_port()
        if base + step * (n - 1) <= 65535 and all(udp_port_is_free(base + step * i) for i in range(n)):
            return base
    raise RuntimeError("no free block of UDP ports on 127.0.0.1")
