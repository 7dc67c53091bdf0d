"""mavlink_bridge.dialect: endpoint strings checked before anything is opened, and the
error of one that cannot be opened names it."""
import socket

import pytest

from mavlink_bridge.dialect import EndpointError, check_endpoint, connect


@pytest.mark.parametrize("ep", ["udpin:127.0.0.1:14550", "udpout:127.0.0.1:14550",
                                "udp:0.0.0.0:14550", "tcp:127.0.0.1:5760", "tcpin:0.0.0.0:5760",
                                "udpbcast:192.168.1.255:14550", "/dev/ttyUSB0,57600",
                                "/dev/ttyACM0", "COM3,115200", "mcast:", "uds:/tmp/mav.sock"])
def test_accepted(ep):
    check_endpoint(ep)


@pytest.mark.parametrize("ep, why", [
    ("udpin:127.0.0.1:99999", "0..65535"), ("udpin:127.0.0.1:-1", "0..65535"),
    ("udpout:127.0.0.1", "HOST:PORT"), ("tcp::5760", "HOST:PORT"),
    ("udpot:127.0.0.1:14550", "unknown scheme"), ("/dev/ttyUSB0,fast", "BAUD"),
    ("/dev/ttyUSB0,0", "BAUD"), ("", "empty"), ("   ", "empty")])
def test_refused_with_the_reason(ep, why):
    with pytest.raises(ValueError, match=why):
        check_endpoint(ep)


def test_connect_error_names_the_endpoint(tmp_path):
    with pytest.raises(EndpointError, match="cannot open MAVLink endpoint '.*no-tty,57600'"):
        connect(str(tmp_path / "no-tty") + ",57600", 1, 1)
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    taken = s.getsockname()[1]
    try:
        with pytest.raises(EndpointError, match=f"udpin:127.0.0.1:{taken}"):
            connect(f"udpin:127.0.0.1:{taken}", 1, 1)  # address in use
    finally:
        s.close()
