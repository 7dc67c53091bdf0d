"""Per-tick flight log (CSV, full float precision) written by ``fc-sim --log DIR``."""
from __future__ import annotations

from pathlib import Path

COLUMNS = ("t", "n", "e", "d", "vn", "ve", "vd", "roll", "pitch", "yaw", "p", "q", "r",
           "w1", "w2", "w3", "w4", "cmd1", "cmd2", "cmd3", "cmd4")


class FlightLog:
    """Appends one row per tick; repr() of floats round-trips exactly (bit-identical compare)."""

    def __init__(self, directory: str | Path) -> None:
        self.path = Path(directory) / "flight.csv"
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fh = open(self.path, "w", buffering=1 << 16)
        self._fh.write(",".join(COLUMNS) + "\n")

    def on_tick(self, t_s: float, state, cmd) -> None:
        v = (t_s, *state.pos_ned_m, *state.vel_ned_m_s, *state.euler_rad, *state.rates_b_rad_s,
             *state.rotor_omega_rad_s, *cmd.omega_rad_s)
        self._fh.write(",".join(map(repr, v)) + "\n")

    def close(self) -> None:
        self._fh.close()
