"""``ShmPlantPort``: the FC's plant port over the shared-memory channel (``vehicle.shm_link``).

Same ``PlantPort`` protocol and the same lost-plant rule as ``UdpPlantPort``
(``fc/runtime/plant_port.py``): a request unanswered for ``lost_after_s`` raises
``PlantLostError``; if the plant's PID is known, its exit ends the wait at once
(pidfd) with the same error. The channel carries the datagrams of
``vehicle.plant_link`` unchanged (spec: ``docs/plant_link.md``, "Shared-memory
transport"). Shared memory loses nothing, so nothing is ever retransmitted
(``retransmissions`` stays 0; the plant drops only malformed or refused requests, and
an unanswered request ends in PlantLostError as over UDP).

Besides ``exchange`` the port has the optional split form of it that ``FlightLoop``
uses at speedup 0 (``fc/runtime/plant_port.py``, "Split exchange"): ``send_servo`` publishes
the SERVO and returns at once, ``receive_state`` waits for its STATE, so the FC can
do other work while the plant steps.
"""
from __future__ import annotations

import time

from fc.runtime.plant_port import PlantLostError
from vehicle.plant_link import (LinkError, decode_state_reply, encode_bye, encode_hello,
                                encode_servo, encode_world)
from vehicle.shm_link import PeerGone, ShmChannel
from vehicle.types import SensorSample, Vec4, VehicleState


class ShmPlantPort:
    """Lockstep client of ``sitl-plant --shm PATH`` over a ``ShmChannel`` (role client).

    channel: the channel this process created (``ShmChannel.create``); the port owns
    it from now on and closes it in ``close``.
    plant_pid: the plant process, watched for a quick PlantLostError (None: only the timeout).
    lost_after_s: raise PlantLostError when a request is unanswered this long, s.

    Counters: ``exchanges`` (completed), ``retransmissions`` (always 0), ``ignored``
    (replies that were not the awaited STATE), and the channel's (``link_counters()``).
    """

    # every sample comes through the plant link's decoder, which refuses a STATE with a
    # non-finite value: FlightLoop tells FlightController.tick to skip its own check
    samples_finite = True

    def __init__(self, channel: ShmChannel, plant_pid: int | None = None,
                 lost_after_s: float = 1.0) -> None:
        if not lost_after_s > 0.0:
            raise ValueError("need lost_after_s > 0")
        self.channel = channel
        self.plant_pid = plant_pid
        self.lost_after_s = float(lost_after_s)
        self.exchanges = 0
        self.retransmissions = 0
        self.ignored = 0
        self._lost: str | None = None
        self._pending: int | None = None          # frame of the SERVO sent by send_servo
        self._pending_error: LinkError | None = None
        if plant_pid is not None:
            try:
                channel.watch_peer(plant_pid)
            except PeerGone:
                self._lost = f"plant process {plant_pid} is not running"

    # ----------------------------------------------------------------- public
    def hello(self) -> tuple[int, VehicleState, SensorSample]:
        """Ask for the plant's current frame counter and state (answers any frame)."""
        self.channel.discard()
        return self._request(encode_hello(), None, "HELLO")

    def set_world(self, values) -> None:
        """WORLD: the world's SIM_* parameters, applied before the plant's next step (as
        ``UdpPlantPort.set_world``); waits for its answer."""
        self.channel.discard()
        self._request(encode_world(values), None, "WORLD")

    def exchange(self, frame: int, dt_s: float, omega: Vec4) -> tuple[VehicleState, SensorSample]:
        """Send SERVO ``frame`` and wait for the STATE of that frame (others are ignored).

        Raises LinkError (a ValueError) for non-finite dt_s or omega, PlantLostError
        after lost_after_s without the answer or when the plant process exits.
        """
        _, state, sample = self._request(encode_servo(frame, dt_s, omega), frame, None)
        self.exchanges += 1
        return state, sample

    def send_servo(self, frame: int, dt_s: float, omega: Vec4) -> None:
        """First half of ``exchange``: publish SERVO ``frame`` and return without waiting.

        Raises nothing: an error (LinkError for non-finite values, PlantLostError for a
        plant already lost) is raised by the ``receive_state`` that follows, so the
        caller sees it where ``exchange`` would have raised it.
        """
        self._pending = frame
        self._pending_error = None
        if self._lost is not None:
            return
        try:
            data = encode_servo(frame, dt_s, omega)
        except LinkError as exc:
            self._pending_error = exc
            return
        self.channel.send(data)

    def receive_state(self, want_state: bool = True
                      ) -> tuple[VehicleState | None, SensorSample]:
        """Second half of ``exchange``: wait for the STATE answering the last
        ``send_servo`` and return (state, sample) as ``exchange`` does; state is None if
        ``want_state`` is False (the true state is then not decoded).

        The wait for the answer (``lost_after_s``) starts here, not at send_servo.
        Raises what ``exchange`` raises (PlantLostError, LinkError), and RuntimeError
        without a pending send_servo.
        """
        frame = self._pending
        if frame is None:
            raise RuntimeError("receive_state without a pending send_servo")
        self._pending = None
        err = self._pending_error
        if err is not None:
            self._pending_error = None
            raise err
        if self._lost is not None:
            raise PlantLostError(f"no answer to SERVO {frame}: {self._lost}")
        _, state, sample = self._await_state(frame, None, want_state)
        self.exchanges += 1
        return state, sample

    @property
    def pending(self) -> bool:
        """True between a send_servo and its receive_state."""
        return self._pending is not None

    def bye(self) -> None:
        """Send BYE (unacknowledged; a plant that misses it stops on its idle timeout)."""
        if self._lost is None:
            self.channel.send(encode_bye())

    def close(self) -> None:
        self.channel.close()

    def link_counters(self) -> dict[str, int]:
        return self.channel.counters()

    def __enter__(self) -> "ShmPlantPort":
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    # ---------------------------------------------------------------- private
    def _request(self, datagram: bytes, frame: int | None, what: str | None
                 ) -> tuple[int, VehicleState, SensorSample]:
        if self._lost is not None:
            raise PlantLostError(f"no answer to {what or f'SERVO {frame}'}: {self._lost}")
        self.channel.send(datagram)
        return self._await_state(frame, what)

    def _await_state(self, frame: int | None, what: str | None, want_state: bool = True
                     ) -> tuple[int, VehicleState | None, SensorSample]:
        """Wait up to lost_after_s for the STATE of ``frame`` (any frame if None); other
        datagrams are counted in ``ignored``. what: the request, for errors (None: SERVO
        frame, the text built only on an error)."""
        ch = self.channel
        remaining = self.lost_after_s
        give_up = time.monotonic() + remaining
        while True:
            try:
                data = ch.recv(remaining) if remaining > 0 else None
            except PeerGone:
                self._lost = f"plant process {self.plant_pid} exited"
                raise PlantLostError(f"no answer to {what or f'SERVO {frame}'}: "
                                     f"{self._lost}") from None
            if data is None:
                raise PlantLostError(f"no answer to {what or f'SERVO {frame}'} from the plant "
                                     f"over {ch.path} within {self.lost_after_s:g} s")
            try:
                reply = decode_state_reply(data, want_state)
            except LinkError:
                reply = None
            if reply is not None and (frame is None or reply[0] == frame):
                return reply
            self.ignored += 1
            remaining = give_up - time.monotonic()  # keep waiting for the awaited answer
