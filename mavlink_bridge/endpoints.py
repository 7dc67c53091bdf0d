"""MAVLink endpoint strings: checked without importing pymavlink (``fc-sim`` checks its
``--gcs`` options before anything heavy is loaded); ``dialect.connect`` opens them."""
from __future__ import annotations

import os


def split_serial(endpoint: str) -> tuple[str, int | None]:
    """``/dev/ttyUSB0,57600`` -> ("/dev/ttyUSB0", 57600) (MAVProxy's syntax); else (endpoint, None)."""
    device, sep, baud = endpoint.rpartition(",")
    if sep and baud.isdigit() and ":" not in device:
        return device, int(baud)
    return endpoint, None


NET_SCHEMES = ("udpin", "udpout", "udp", "udpbcast", "tcp", "tcpin")   # SCHEME:HOST:PORT
OTHER_SCHEMES = ("mcast", "uds", "unix", "ws", "wss", "wsserver")        # pymavlink's, as given


def check_endpoint(endpoint: str) -> None:
    """Raise ValueError (saying what is wrong) unless ``endpoint`` is a connection string
    ``connect`` (pymavlink) understands:

    - SCHEME:HOST:PORT, SCHEME one of NET_SCHEMES (case as written: pymavlink's match
      is case-sensitive), HOST an IPv4 address or a name (pymavlink has no IPv6; empty
      means every interface for udp/udpin/tcpin) and PORT an integer 0..65535;
    - HOST:PORT alone, pymavlink's legacy form of udpin;
    - one of pymavlink's OTHER_SCHEMES, passed on unchecked;
    - a serial device as DEVICE or DEVICE,BAUD with a positive integer BAUD (a device
      path that itself contains a comma is taken as it is if it exists).

    Whether it can be opened is ``connect``'s business."""
    if not endpoint.strip():
        raise ValueError("empty MAVLink endpoint")
    if endpoint != endpoint.strip():
        raise ValueError(f"{endpoint!r}: leading or trailing blanks")
    scheme, sep, rest = endpoint.partition(":")
    if sep and scheme in NET_SCHEMES:
        host, sep2, port = rest.rpartition(":")
        if not sep2:
            raise ValueError(f"{endpoint!r}: expected {scheme}:HOST:PORT")
        if not host and scheme not in ("udp", "udpin", "tcpin"):
            raise ValueError(f"{endpoint!r}: expected {scheme}:HOST:PORT with a HOST")
        if ":" in host or "[" in host:
            raise ValueError(f"{endpoint!r}: pymavlink has no IPv6; use an IPv4 address or a "
                             "host name")
        _check_port(endpoint, port)
        return
    if sep and scheme in OTHER_SCHEMES:
        return
    if sep and "/" not in scheme and not scheme.upper().startswith("COM"):
        if ":" not in rest and scheme:   # HOST:PORT, pymavlink's legacy udpin form
            _check_port(endpoint, rest)
            return
        raise ValueError(f"{endpoint!r}: unknown scheme {scheme!r} (use one of "
                         f"{', '.join(NET_SCHEMES + OTHER_SCHEMES)}, or a serial DEVICE,BAUD)")
    device, sep3, baud = endpoint.rpartition(",")
    if sep3 and (not baud.isdigit() or int(baud) <= 0 or not device) \
            and not os.path.exists(endpoint):
        raise ValueError(f"{endpoint!r}: expected DEVICE,BAUD with a positive integer BAUD")


def _check_port(endpoint: str, port: str) -> None:
    if not port.isdigit() or not 0 <= int(port) <= 65535:
        raise ValueError(f"{endpoint!r}: port {port!r} is not an integer 0..65535")
