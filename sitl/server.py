"""``sitl-plant``: the plant as its own process, in lockstep with an FC over loopback UDP.

The wire format and the lockstep rules are specified in ``docs/plant_link.md``; the
codec is ``vehicle.plant_link``. This is the only module of ``sitl`` that touches
sockets, signals or the wall clock, and the clock only for the idle timeout: the
plant advances by the dt_s of each SERVO, never by wall time.

``Lockstep`` holds the rules (no socket, testable in-process); ``serve`` is the
socket loop; ``main`` is the click command.
"""
from __future__ import annotations

import ipaddress
import math
import random
import signal
import socket
import struct
import threading
from dataclasses import dataclass, fields, replace
from typing import Any

import click

from vehicle.airframe import THESIS_AIRFRAME, Airframe, load_airframe
from vehicle.geometry import FRAMES, frame_by_name
from vehicle.plant_link import (MAGIC, MAX_DATAGRAM, MSG_SERVO, SERVO_SIZE, VERSION, ByeFrame,
                                HelloFrame, LinkError, ServoFrame, WorldFrame, decode,
                                encode_state_values)
from vehicle.types import VehicleState

from sitl.battery import DEFAULT_BATTERY, BatteryParams, load_battery
from sitl.plant import BACKENDS, MODELS, Plant
from sitl.sensors import NO_NOISE, SensorNoise, add_noise

DEFAULT_BIND = "127.0.0.1:9810"
FIRST_DATAGRAM_TIMEOUT_S = 30.0  # idle limit before anything has arrived
MAX_DT_S = 1.0                   # a SERVO dt_s must lie in (0, MAX_DT_S]

# --noise: standard deviations of a small-multirotor sensor suite (GPS/EKF-like
# position and velocity, AHRS attitude, MEMS gyro and accelerometer).
DEFAULT_NOISE = SensorNoise(pos_m=0.01, vel_m_s=0.02, attitude_rad=0.002, gyro_rad_s=0.01,
                            accel_m_s2=0.05)


@dataclass(slots=True)
class LinkCounters:
    """What the plant saw on the link; printed when the server exits."""

    stepped: int = 0       # SERVO frames that stepped the plant
    resent: int = 0        # retransmitted SERVO (frame == last_frame): cached STATE resent
    stale: int = 0         # SERVO with frame < last_frame: dropped
    gaps: int = 0          # SERVO with frame > last_frame + 1: stepped once, counter jumped
    frames_lost: int = 0   # SERVO frames skipped over by those gaps
    bad_dt: int = 0        # SERVO with dt_s outside (0, 1] s: dropped
    malformed: int = 0     # datagrams that failed to decode (LinkError): dropped
    unexpected: int = 0    # well-formed but not for the plant (a STATE): dropped
    plant_errors: int = 0  # steps the plant refused (ValueError/ArithmeticError): dropped
    hellos: int = 0        # HELLO answered
    worlds: int = 0        # WORLD applied (and answered)

    def line(self) -> str:
        return " ".join(f"{f.name}={getattr(self, f.name)}" for f in fields(self))


_unpack_servo = struct.Struct("<IHHQ5dI").unpack_from


class Lockstep:
    """The plant side of the lockstep rules, without a socket.

    plant: the ``Plant`` to step. noise, rng: sensor noise and its seeded generator
    (``sitl.sensors.sense``). ``last_frame`` starts at 0 and the cached STATE
    (frame 0) holds the initial state.

    Hot path: a well-formed SERVO is unpacked here (the checks of
    ``vehicle.plant_link.decode``, without building a ServoFrame), the next frame steps
    the plant with ``Plant.advance_values`` and the reply is ``Plant.state_datagram``
    (noise-free: with numba the kernel wrote it in place) or, with noise, the plant's
    observation plus noise drawn as ``sense`` draws it. The bytes are those of ``encode_state(frame, state,
    sense(...))`` either way.
    """

    def __init__(self, plant: Plant, noise: SensorNoise = NO_NOISE, rng: Any = None) -> None:
        self.plant = plant
        self.noise = noise
        self.rng = rng
        self.counters = LinkCounters()
        self.last_frame = 0
        self.cached_state = self._state_datagram(0)

    def _state_datagram(self, frame: int) -> bytes:
        p, noise = self.plant, self.noise
        if noise is NO_NOISE or noise == NO_NOISE:
            return p.state_datagram(frame)
        return encode_state_values(frame, add_noise(p.observation(), noise, self.rng),
                                   p.on_ground)

    def handle(self, data: bytes) -> tuple[bytes | None, bool]:
        """Apply one datagram. Returns (reply datagram or None, True if it was a BYE)."""
        if len(data) == SERVO_SIZE:  # the hot path: decode's checks, no ServoFrame
            magic, version, msg_type, frame, dt_s, w1, w2, w3, w4, _ = _unpack_servo(data)
            if magic == MAGIC and version == VERSION and msg_type == MSG_SERVO:
                # all five finite <=> every x - x is +0.0 (inf - inf and NaN give NaN)
                if (dt_s - dt_s) + (w1 - w1) + (w2 - w2) + (w3 - w3) + (w4 - w4) != 0.0:
                    self.counters.malformed += 1
                    return None, False
                if frame == self.last_frame + 1 and 0.0 < dt_s <= MAX_DT_S:  # the next frame
                    try:
                        self.plant.advance_values(w1, w2, w3, w4, dt_s)
                        reply = self._state_datagram(frame)
                    except (ValueError, ArithmeticError, LinkError):
                        self.counters.plant_errors += 1
                        return None, False
                    self.counters.stepped += 1
                    self.last_frame = frame
                    self.cached_state = reply
                    return reply, False
                return self._servo(frame, dt_s, (w1, w2, w3, w4)), False
        c = self.counters
        try:
            msg = decode(data)
        except LinkError:
            c.malformed += 1
            return None, False
        if type(msg) is ServoFrame:
            return self._servo(msg.frame, msg.dt_s, msg.omega_rad_s), False
        if type(msg) is HelloFrame:
            c.hellos += 1
            return self.cached_state, False
        if type(msg) is ByeFrame:
            return None, True
        if type(msg) is WorldFrame:     # the codec checked it: N_WORLD finite values
            self.plant.set_world(msg.values)
            c.worlds += 1
            return self.cached_state, False
        c.unexpected += 1
        return None, False

    def _servo(self, frame: int, dt_s: float, omega: tuple) -> bytes | None:
        c = self.counters
        if not (0.0 < dt_s <= MAX_DT_S):  # finite: the codec rejects NaN/inf
            c.bad_dt += 1
            return None
        last = self.last_frame
        if frame == last:
            c.resent += 1
            return self.cached_state
        if frame < last:
            c.stale += 1
            return None
        try:
            self.plant.advance(omega, dt_s)
            reply = self._state_datagram(frame)
        except (ValueError, ArithmeticError, LinkError):
            c.plant_errors += 1
            return None
        if frame > last + 1:
            c.gaps += 1
            c.frames_lost += frame - last - 1
        c.stepped += 1
        self.last_frame = frame
        self.cached_state = reply
        return reply


class _Stop(Exception):
    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)


def _raise_stop(signum: int, _frame: Any) -> None:
    signal.signal(signum, signal.SIG_IGN)  # a second signal must not interrupt the shutdown
    raise _Stop(signum)


def serve(sock: socket.socket, lockstep: Lockstep, idle_timeout_s: float) -> str:
    """Answer datagrams on ``sock`` until BYE, idle timeout or SIGTERM/SIGINT.

    Replies go to the sender's address. Returns why it stopped.
    """
    handle, recvfrom, sendto = lockstep.handle, sock.recvfrom, sock.sendto
    old = {}
    if threading.current_thread() is threading.main_thread():  # signals: main thread only
        old = {s: signal.signal(s, _raise_stop) for s in (signal.SIGTERM, signal.SIGINT)}
    try:
        sock.settimeout(max(idle_timeout_s, FIRST_DATAGRAM_TIMEOUT_S))
        first = True
        while True:
            try:
                data, addr = recvfrom(MAX_DATAGRAM)
            except socket.timeout:
                return "idle timeout"
            except ConnectionError:  # ICMP error from an earlier reply (FC gone): keep serving
                continue
            if first:
                sock.settimeout(idle_timeout_s)
                first = False
            reply, bye = handle(data)
            if bye:
                return "bye"
            if reply is not None:
                try:
                    sendto(reply, addr)
                except OSError:
                    pass  # the FC retransmits; never die on a send error
    except _Stop as stop:
        return str(stop)
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def serve_shm(channel: Any, lockstep: Lockstep, idle_timeout_s: float) -> str:
    """Answer requests on a ``vehicle.shm_link.ShmChannel`` (server end) until BYE, idle
    timeout or SIGTERM/SIGINT; the same rules and idle timeout as ``serve``.

    Returns why it stopped.
    """
    handle, recv, send = lockstep.handle, channel.recv, channel.send
    old = {}
    if threading.current_thread() is threading.main_thread():  # signals: main thread only
        old = {s: signal.signal(s, _raise_stop) for s in (signal.SIGTERM, signal.SIGINT)}
    try:
        data = recv(max(idle_timeout_s, FIRST_DATAGRAM_TIMEOUT_S))
        while data is not None:
            reply, bye = handle(data)
            if bye:
                return "bye"
            if reply is not None:
                send(reply)
            data = recv(idle_timeout_s)
        return "idle timeout"
    except _Stop as stop:
        return str(stop)
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def parse_bind(text: str) -> tuple[str, int]:
    """'HOST:PORT' -> (host, port). The link is loopback-only (no authentication)."""
    host, sep, port_text = text.rpartition(":")
    if not sep or not host:
        raise ValueError(f"--bind must be HOST:PORT, got {text!r}")
    if host == "localhost":
        host = "127.0.0.1"
    try:
        loopback = ipaddress.ip_address(host).is_loopback and ":" not in host
        port = int(port_text)
    except ValueError:
        raise ValueError(f"--bind must be an IPv4 loopback HOST:PORT, got {text!r}") from None
    if not loopback:
        raise ValueError(f"the plant link is loopback-only; refusing to bind {host}")
    if not 0 <= port <= 65535:
        raise ValueError(f"port {port} out of range")
    return host, port


def make_plant(model: str, airframe: Airframe, frame: str, substeps: int,
               initial_alt_m: float | None, battery: BatteryParams | None = DEFAULT_BATTERY,
               backend: str = "python", defer_compile: bool = True, seed: int = 0) -> Plant:
    """The plant the server steps: at rest on the ground, or airborne at hover speed.

    battery: the pack's parameters (None: no battery monitor, the STATE battery fields are NaN).
    backend: ``Plant``'s backend ("auto", "python", "numba"); defer_compile: with numba,
    answer on the python path while the compiled kernel loads (``Plant``).
    """
    initial = None
    if initial_alt_m is not None:
        w = airframe.hover_omega_rad_s
        initial = VehicleState(time_s=0.0, pos_ned_m=(0.0, 0.0, -initial_alt_m),
                               rotor_omega_rad_s=(w, w, w, w))
    # numba: answer from the first request on the python path of the same kernels while
    # the compiled one loads (the states are the same bit for bit)
    return Plant(model, airframe, frame_by_name(frame), substeps=substeps, initial=initial,
                 battery=battery, backend=backend,
                 defer_compile=defer_compile and model == "rigid_body", seed=seed)


def battery_params(airframe_file: str | None, cells: int | None, capacity_mah: float | None,
                   soc: float | None, no_battery: bool) -> BatteryParams | None:
    """Defaults < the airframe file's optional [battery] table < the --battery-* options."""
    if no_battery:
        return None
    params = load_battery(airframe_file)
    over = {k: v for k, v in (("cells", cells), ("capacity_mah", capacity_mah),
                              ("initial_soc", soc)) if v is not None}
    return replace(params, **over).validate() if over else params


@click.command(context_settings={"help_option_names": ["-h", "--help"]})
@click.option("--bind", default=None,
              help=f"HOST:PORT to listen on (loopback only; port 0 = ephemeral) [default: "
                   f"{DEFAULT_BIND}].")
@click.option("--shm", "shm_path", type=click.Path(dir_okay=False), default=None,
              help="Serve over the shared-memory channel at this path (made by fc-sim, "
                   "vehicle.shm_link) instead of UDP.")
@click.option("--shm-spin-us", "shm_spin_us", type=click.FloatRange(min=0.0), default=200.0,
              show_default=True,
              help="With --shm: spin this long for the next request before blocking, µs.")
@click.option("--shm-spin-yield", "shm_spin_yield", is_flag=True, default=False,
              help="With --shm: sched_yield() while spinning (when the FC may share this CPU).")
@click.option("--model", type=click.Choice(MODELS), default="rigid_body", show_default=True)
@click.option("--airframe", "airframe_file", type=click.Path(exists=True, dir_okay=False),
              default=None, help="Airframe TOML (default: thesis Table 3-1).")
@click.option("--frame", type=click.Choice(sorted(FRAMES)), default="plus", show_default=True)
@click.option("--substeps", type=click.IntRange(min=1), default=1, show_default=True,
              help="RK4 sub-steps per SERVO.")
@click.option("--backend", type=click.Choice(BACKENDS), default="python", show_default=True,
              help="Rigid-body integrator: compiled (numba), plain Python, or numba if installed.")
@click.option("--defer-compile/--no-defer-compile", "defer_compile", default=True,
              show_default=True,
              help="With --backend numba: answer on the python path of the same kernels while "
                   "the compiled one loads (fc-sim turns it off at --speedup 0, where "
                   "throughput counts more than the first answer).")
@click.option("--noise", is_flag=True, default=False, help="Add Gaussian sensor noise.")
@click.option("--noise-seed", type=int, default=0, show_default=True)
@click.option("--seed", "seed", type=int, default=0, show_default=True,
              help="Seed of the world's random processes (the wind's turbulence).")
@click.option("--idle-timeout", "idle_timeout_s", type=click.FloatRange(min=0.0, min_open=True),
              default=10.0, show_default=True,
              help="Exit after this many seconds without a datagram "
                   f"(at least {FIRST_DATAGRAM_TIMEOUT_S:g} s before the first).")
@click.option("--initial-alt", "initial_alt_m", type=click.FloatRange(min=0.0), default=None,
              help="Start airborne this high (m, up), rotors at hover speed.")
@click.option("--battery-cells", type=click.IntRange(min=1), default=None,
              help="LiPo cells in series [default: the airframe file's [battery] table, else 3].")
@click.option("--battery-capacity-mah", type=click.FloatRange(min=0.0, min_open=True), default=None,
              help="Pack capacity, mAh [default: [battery] table, else 2200].")
@click.option("--battery-soc", type=click.FloatRange(0.0, 1.0), default=None,
              help="State of charge at start, 0..1 [default: [battery] table, else 1].")
@click.option("--no-battery", is_flag=True, default=False,
              help="No battery monitor: the battery fields of STATE are NaN.")
def main(bind: str, model: str, airframe_file: str | None, frame: str, substeps: int,
         noise: bool, noise_seed: int, idle_timeout_s: float, initial_alt_m: float | None,
         battery_cells: int | None = None, battery_capacity_mah: float | None = None,
         battery_soc: float | None = None, no_battery: bool = False,
         backend: str = "python", shm_path: str | None = None, shm_spin_us: float = 200.0,
         shm_spin_yield: bool = False, defer_compile: bool = True, seed: int = 0) -> None:
    """Run the plant as a lockstep server over UDP or shared memory (spec: docs/plant_link.md)."""
    try:
        if shm_path is not None and bind is not None:
            raise ValueError("--bind and --shm exclude each other")
        host, port = parse_bind(bind or DEFAULT_BIND)
        airframe = load_airframe(airframe_file) if airframe_file else THESIS_AIRFRAME
        if initial_alt_m is not None and not math.isfinite(initial_alt_m):
            raise ValueError("--initial-alt must be finite")
        battery = battery_params(airframe_file, battery_cells, battery_capacity_mah, battery_soc,
                                 no_battery)
        plant = make_plant(model, airframe, frame, substeps, initial_alt_m, battery, backend,
                           defer_compile, seed)
    except (ValueError, OSError, ImportError) as exc:
        raise click.UsageError(str(exc)) from None
    lockstep = Lockstep(plant, DEFAULT_NOISE if noise else NO_NOISE, random.Random(noise_seed))
    if shm_path is not None:
        _main_shm(shm_path, shm_spin_us * 1e-6, shm_spin_yield, lockstep, idle_timeout_s)
        return
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        try:
            sock.bind((host, port))
        except OSError as exc:
            raise click.ClickException(f"cannot bind {host}:{port}: {exc}") from None
        bound_host, bound_port = sock.getsockname()
        print(f"sitl-plant listening on {bound_host}:{bound_port}", flush=True)
        reason = serve(sock, lockstep, idle_timeout_s)
    finally:
        sock.close()
    for s in (signal.SIGTERM, signal.SIGINT):  # finish the report even if signalled again
        signal.signal(s, signal.SIG_IGN)
    print(f"sitl-plant stopped ({reason}): last_frame={lockstep.last_frame} "
          f"{lockstep.counters.line()}", flush=True)


def _main_shm(path: str, spin_s: float, spin_yield: bool, lockstep: Lockstep,
              idle_timeout_s: float) -> None:
    """``sitl-plant --shm PATH``: attach, announce, serve, report (as the UDP path).

    The channel's creator (the FC) is watched by its pid: when it exits, by SIGKILL
    too, the plant stops at once ("FC process exited") instead of on its idle timeout.
    """
    from vehicle.shm_link import PeerGone, ShmChannel
    try:
        channel = ShmChannel.attach(path, spin_s=spin_s, spin_yield=spin_yield)
    except (OSError, ValueError) as exc:
        raise click.ClickException(f"cannot attach {path}: {exc}") from None
    try:
        try:
            channel.watch_peer(channel.creator_pid)
            print(f"sitl-plant listening on shm:{path}", flush=True)
            reason = serve_shm(channel, lockstep, idle_timeout_s)
        except PeerGone:
            reason = f"FC process {channel.creator_pid} exited"
    finally:
        c = channel.counters()
        channel.close()  # unlinks the name if its creator (the FC) is gone
    for s in (signal.SIGTERM, signal.SIGINT):  # finish the report even if signalled again
        signal.signal(s, signal.SIG_IGN)
    print(f"sitl-plant stopped ({reason}): last_frame={lockstep.last_frame} "
          f"{lockstep.counters.line()} shm_spin_hits={c['spin_hits']} "
          f"shm_blocked={c['blocked']} shm_wakeups={c['wakeups']} "
          f"shm_lost_wakeups={c['lost_wakeups']}", flush=True)


if __name__ == "__main__":
    from vehicle.jit import lean_numba_import
    lean_numba_import()     # the plant process: no thread of it imports scipy or yaml
    main(prog_name="sitl-plant")
