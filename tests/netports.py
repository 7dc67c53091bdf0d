"""Free loopback ports for tests (127.0.0.1 only).

A port is free when chosen, not reserved: a test should bind it soon after. Ports
wanted together are chosen together (``free_udp_ports(n)`` holds all n open while it
picks them), so two of them are never the same.
"""
from __future__ import annotations

import socket


def _free_ports(kind: int, n: int) -> list[int]:
    socks = [socket.socket(socket.AF_INET, kind) for _ in range(n)]
    try:
        for s in socks:
            s.bind(("127.0.0.1", 0))
        return [s.getsockname()[1] for s in socks]
    finally:
        for s in socks:
            s.close()


def free_udp_ports(n: int) -> list[int]:
    """n distinct loopback UDP ports that nobody had bound."""
    return _free_ports(socket.SOCK_DGRAM, n)


def free_udp_port() -> int:
    return free_udp_ports(1)[0]


def free_tcp_port() -> int:
    return _free_ports(socket.SOCK_STREAM, 1)[0]
