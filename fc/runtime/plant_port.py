"""The FC's port to the plant: one lockstep exchange per control tick.

``PlantPort`` is the interface the loop runner talks to; ``UdpPlantPort`` implements
it over loopback UDP against ``sitl-plant`` (spec: ``docs/plant_link.md``, codec:
``vehicle.plant_link``). An in-process port can implement the same four methods.

Split exchange (optional, not part of ``PlantPort``): a port may also have
``send_servo(frame, dt_s, omega) -> None`` and ``receive_state(want_state=True) ->
(state | None, sample)``, ``exchange`` in two halves: send_servo raises nothing,
receive_state raises what exchange would (PlantLostError, LinkError) and returns
state None when want_state is False. ``FlightLoop`` uses them at speedup 0 to serve
the ground links while the plant steps (``ShmPlantPort`` has them; ``UdpPlantPort``
does not: its resend timer needs the wait).

The wall-clock timeouts here are I/O timeouts only; control time is the dt_s the
FC sends, which the plant integrates exactly.
"""
from __future__ import annotations

import ipaddress
import socket
import time
from typing import Protocol, runtime_checkable

from vehicle.plant_link import (MAX_DATAGRAM, LinkError, StateFrame, decode, encode_bye,
                                encode_hello, encode_servo, encode_world)
from vehicle.types import SensorSample, Vec4, VehicleState


class PlantLostError(RuntimeError):
    """No answer from the plant within lost_after_s (it died, hung or was never there)."""


@runtime_checkable
class PlantPort(Protocol):
    """What the FC loop needs from a plant, in-process or remote."""

    def hello(self) -> tuple[int, VehicleState, SensorSample]:
        """(plant's last frame, true state, sensor sample) without stepping the plant."""
        ...

    def exchange(self, frame: int, dt_s: float, omega: Vec4) -> tuple[VehicleState, SensorSample]:
        """Step the plant once by dt_s (s) holding omega (rad/s, motors 1..4); the new
        (true state, sensor sample). frame must be the last frame + 1."""
        ...

    def bye(self) -> None:
        """Tell the plant to stop."""
        ...

    # Optional: ``samples_finite = True`` when every sample has been checked finite
    # already (FlightLoop then skips FlightController.tick's own check); the split
    # exchange's ``send_servo(frame, dt_s, omega)`` / ``receive_state(want_state)``;
    # ``set_world(values)``: the world's SIM_* parameters (``vehicle.world``), applied
    # before the next step (a plant without it flies in still air).

    def close(self) -> None:
        """Release the port's resources."""
        ...


class UdpPlantPort:
    """Lockstep client of ``sitl-plant`` over a connected loopback UDP socket.

    address: the plant's (host, port); host must be an IPv4 loopback address.
    reply_timeout_s: resend the same request after this long without its answer, s.
    lost_after_s: raise PlantLostError when a request is unanswered this long, s.

    Counters: ``exchanges`` (completed), ``retransmissions`` (requests resent),
    ``ignored`` (datagrams received that were not the awaited answer: late
    duplicates, stale frames, malformed data).
    """

    # every sample comes through the plant link's decoder, which refuses a STATE with a
    # non-finite value: FlightLoop tells FlightController.tick to skip its own check
    samples_finite = True

    def __init__(self, address: tuple[str, int], reply_timeout_s: float = 0.05,
                 lost_after_s: float = 1.0) -> None:
        host, port = address
        if host == "localhost":
            host = "127.0.0.1"
        if not (ipaddress.ip_address(host).is_loopback and ":" not in host):
            raise ValueError(f"the plant link is loopback-only, got {host!r}")
        if not (0.0 < reply_timeout_s <= lost_after_s):
            raise ValueError("need 0 < reply_timeout_s <= lost_after_s")
        self.address = (host, int(port))
        self.reply_timeout_s = float(reply_timeout_s)
        self.lost_after_s = float(lost_after_s)
        self.exchanges = 0
        self.retransmissions = 0
        self.ignored = 0
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.bind(("127.0.0.1", 0))
        self._sock.connect(self.address)

    # ----------------------------------------------------------------- public
    def hello(self) -> tuple[int, VehicleState, SensorSample]:
        """Ask for the plant's current frame counter and state (answers any frame)."""
        self._drain()
        reply = self._request(encode_hello(), None, "HELLO")
        return reply.frame, reply.state, reply.sample

    def set_world(self, values) -> None:
        """WORLD: the world's SIM_* parameters (``vehicle.world.WORLD_PARAMS`` order), applied
        by the plant before its next step; waits for its answer (resent as HELLO is)."""
        self._drain()
        self._request(encode_world(values), None, "WORLD")

    def exchange(self, frame: int, dt_s: float, omega: Vec4) -> tuple[VehicleState, SensorSample]:
        """Send SERVO ``frame`` and wait for the STATE of that frame (others are ignored).

        Raises LinkError (a ValueError) for non-finite dt_s or omega, PlantLostError
        after lost_after_s without the answer.
        """
        reply = self._request(encode_servo(frame, dt_s, omega), frame, f"SERVO {frame}")
        self.exchanges += 1
        return reply.state, reply.sample

    def bye(self) -> None:
        """Send BYE (once, unacknowledged; a plant that misses it stops on its idle timeout)."""
        try:
            self._sock.send(encode_bye())
        except OSError:
            pass

    def close(self) -> None:
        self._sock.close()

    def __enter__(self) -> "UdpPlantPort":
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    # ---------------------------------------------------------------- private
    def _request(self, datagram: bytes, frame: int | None, what: str) -> StateFrame:
        """Send, then wait for a STATE (of ``frame``, or any if None); resend on timeout."""
        sock = self._sock
        now = time.monotonic()
        give_up = now + self.lost_after_s
        resend_at = now + self.reply_timeout_s
        self._send(datagram)
        while True:
            now = time.monotonic()
            if now >= give_up:
                raise PlantLostError(f"no answer to {what} from the plant at "
                                     f"{self.address[0]}:{self.address[1]} within "
                                     f"{self.lost_after_s:g} s")
            if now >= resend_at:
                self._send(datagram)
                self.retransmissions += 1
                resend_at = now + self.reply_timeout_s
            sock.settimeout(min(resend_at, give_up) - now)
            try:
                data = sock.recv(MAX_DATAGRAM)
            except socket.timeout:
                continue
            except ConnectionError:  # ICMP port unreachable: nobody listens (yet); wait
                time.sleep(max(0.0, min(resend_at, give_up) - time.monotonic()))
                continue
            try:
                msg = decode(data)
            except LinkError:
                self.ignored += 1
                continue
            if type(msg) is StateFrame and (frame is None or msg.frame == frame):
                return msg
            self.ignored += 1

    def _send(self, datagram: bytes) -> None:
        try:
            self._sock.send(datagram)
        except ConnectionError:
            pass  # reported again by recv; the retry loop handles it

    def _drain(self) -> None:
        """Discard datagrams already queued (late answers to an earlier session)."""
        sock = self._sock
        sock.setblocking(False)
        try:
            while True:
                sock.recv(MAX_DATAGRAM)
                self.ignored += 1
        except (BlockingIOError, ConnectionError):
            pass
        finally:
            sock.setblocking(True)
