"""mavlink_bridge.dialect: endpoint strings checked before anything is opened, and the
error of one that cannot be opened names it."""
import socket

import pytest

from mavlink_bridge.dialect import EndpointError, check_endpoint, connect


@pytest.mark.parametrize("ep", ["udpin:127.0.0.1:14550", "udpout:127.0.0.1:14550",
                                "udp:0.0.0.0:14550", "tcp:127.0.0.1:5760", "tcpin:0.0.0.0:5760",
                                "tcp:localhost:5760", "udpin::14550", "udp::14550",
                                "tcpin::5760", "127.0.0.1:14550", "localhost:14550",
                                "0.0.0.0:14550", "udpbcast:192.168.1.255:14550",
                                "/dev/ttyUSB0,57600", "/dev/ttyACM0", "COM3,115200", "COM3",
                                "mcast:", "uds:/tmp/mav.sock"])
def test_accepted(ep):
    check_endpoint(ep)


@pytest.mark.parametrize("ep, why", [
    ("udpin:127.0.0.1:99999", "0..65535"), ("udpin:127.0.0.1:-1", "0..65535"),
    ("127.0.0.1:99999", "0..65535"), ("udpout:127.0.0.1", "HOST:PORT"),
    ("tcp::5760", "with a HOST"), ("udpout::14550", "with a HOST"),
    ("udpout:[::1]:14550", "IPv6"), ("udpout:::1:14550", "IPv6"),
    ("udpot:127.0.0.1:14550", "unknown scheme"), ("UDPIN:127.0.0.1:14550", "unknown scheme"),
    ("/dev/ttyUSB0,fast", "BAUD"), ("/dev/ttyUSB0,0", "BAUD"), ("", "empty"), ("   ", "empty"),
    (" udpin:127.0.0.1:14550", "blanks")])
def test_refused_with_the_reason(ep, why):
    with pytest.raises(ValueError, match=why):
        check_endpoint(ep)


def test_a_device_whose_path_has_a_comma_is_taken_as_it_is(tmp_path):
    dev = tmp_path / "usb-FTDI,abc-if00-port0"   # /dev/serial/by-id names can have commas
    dev.write_bytes(b"")
    check_endpoint(str(dev))
    check_endpoint(f"{dev},57600")
    with pytest.raises(ValueError, match="BAUD"):
        check_endpoint(str(tmp_path / "missing,abc"))


def test_every_accepted_network_form_is_one_pymavlink_opens():
    """What check_endpoint lets through, pymavlink opens (loopback, ephemeral ports)."""
    for ep in ("udpin:127.0.0.1:0", "udp:127.0.0.1:0", "127.0.0.1:0",
               "udpout:127.0.0.1:14555", "udpout:localhost:14555"):
        check_endpoint(ep)
        connect(ep, 1, 1).close()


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
