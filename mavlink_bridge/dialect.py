"""The one place that chooses the MAVLink wire version and dialect.

pymavlink decides between MAVLink 1 and 2 from the ``MAVLINK20`` environment
variable, read when ``mavutil`` picks a dialect (at import and in every
``set_dialect``). We set it here, before importing ``mavutil``, so every
connection this process opens speaks MAVLink 2 (needed for STATUSTEXT chunking,
extension fields and 24-bit message ids such as AUTOPILOT_VERSION's uid2), and we
name the dialect explicitly ("ardupilotmega", which includes "common") instead of
relying on pymavlink's default. Every other module imports ``mavlink`` from here.
"""
from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"

from pymavlink import mavutil  # noqa: E402  (must follow the environment variable)
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

DIALECT = "ardupilotmega"
mavutil.set_dialect(DIALECT)


def split_serial(endpoint: str) -> tuple[str, int | None]:
    """``/dev/ttyUSB0,57600`` -> ("/dev/ttyUSB0", 57600) (MAVProxy's syntax); else (endpoint, None)."""
    device, sep, baud = endpoint.rpartition(",")
    if sep and baud.isdigit() and ":" not in device:
        return device, int(baud)
    return endpoint, None


def connect(endpoint: str, sysid: int, compid: int) -> mavutil.mavfile:
    """Open one MAVLink 2 endpoint (``udpin:``, ``udpout:``, ``tcp:``, or a serial
    device as ``DEVICE,BAUD``, e.g. ``/dev/ttyUSB0,57600``; pyserial underneath).

    sysid/compid are what we put in the header of every message we send.
    """
    device, baud = split_serial(endpoint)
    kwargs = {"baud": baud} if baud is not None else {}
    return mavutil.mavlink_connection(device, source_system=sysid, source_component=compid,
                                      dialect=DIALECT, **kwargs)


def packer(sysid: int = 1, compid: int = 1) -> mavlink.MAVLink:
    """A socket-less MAVLink object: ``*_encode`` builds messages, ``pack``/``parse_char`` test them."""
    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    mav.robust_parsing = True
    return mav


__all__ = ["DIALECT", "connect", "mavlink", "mavutil", "packer", "split_serial"]
