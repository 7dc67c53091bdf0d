"""The latency between the flight controller's motor command and the rotors: a command
reaches the rotors ``latency`` ticks after the laws computed it (SimConfig.latency_ticks,
a campaign's ``latency`` factor). Written once (``vehicle.jit``) for the compiled closed
loops (``fcsim.fused_loop``, ``fcsim.batch_loop``) and the Python one
(``fcsim.closed_loop``), so both give the same bits.

The queue is a (latency, 4) float64 array of the commands on their way, filled at the
start with the rotors' initial speeds; tick k's command takes slot k % latency, whose
previous occupant (the command of tick k - latency) goes to the rotors.
"""
from __future__ import annotations

from vehicle.jit import jitable


@jitable(inline=True)
def delayed(queue, k, c1, c2, c3, c4):
    """The command the rotors get at tick k when the laws command (c1..c4) (rad/s):
    the command of ``queue.shape[0]`` ticks ago, with this one queued in its slot; with
    no rows (no latency) the command itself."""
    latency = queue.shape[0]
    if latency == 0:
        return c1, c2, c3, c4
    slot = k % latency
    d1, d2, d3, d4 = queue[slot, 0], queue[slot, 1], queue[slot, 2], queue[slot, 3]
    queue[slot, 0], queue[slot, 1], queue[slot, 2], queue[slot, 3] = c1, c2, c3, c4
    return float(d1), float(d2), float(d3), float(d4)
