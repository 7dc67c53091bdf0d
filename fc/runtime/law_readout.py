"""What a ``fc.runtime.FlightController`` reads back from its laws' arrays (it inherits this).

The laws' memory (a ``FlightMemory``, built from the state array when read and cached
until the next flying tick), the adaptive estimates, the effectiveness extension's
estimates, the shaped targets and the torque of a full normalised output: for the
status, the flight log and the figures. Nothing here changes what the laws do.
"""
from __future__ import annotations

from fc.laws.controller import FlightMemory, initial_memory, memory_from_state, memory_to_state
from fc.laws.estimates import AdaptiveEstimates
from fc.laws.layout import (P_TAU_PITCH, P_TAU_ROLL, P_TAU_YAW, S_DIST_ROLL, S_DIST_YAW,
                            S_SIG_ALT, S_SIG_YAW, S_TGT)

# where the memory of the laws is (FlightController._mem_src)
MEM_NONE, MEM_IDLE, MEM_ARRAYS = 0, 1, 2


class LawReadout:
    """The readers of ``FlightController`` (its ``_mem_src``, ``_mem_cache``, ``_state``,
    ``_idle_sample`` and ``_params_arr``)."""

    @property
    def memory(self) -> FlightMemory | None:
        """Everything the laws remember (None before the first flying tick)."""
        src = self._mem_src
        if src == MEM_ARRAYS:
            m = self._mem_cache
            if m is None:
                m = self._mem_cache = memory_from_state(self._state)
            return m
        if src == MEM_IDLE:
            return initial_memory(self._idle_sample)
        return None

    @memory.setter
    def memory(self, mem: FlightMemory | None) -> None:
        self._mem_cache = None
        if mem is None:
            self._mem_src = MEM_NONE
        else:
            memory_to_state(mem, self._state)
            self._mem_src = MEM_ARRAYS

    def estimates(self) -> AdaptiveEstimates:
        """memory.estimates without building the whole memory (status, every few ticks)."""
        if self._mem_src == MEM_ARRAYS:
            return AdaptiveEstimates(*(float(x) for x in self._state[:5]))
        return AdaptiveEstimates()

    def extension_estimates(self) -> tuple[float, ...]:
        """The effectiveness-adaptive extension's estimates (ABS_EFF 1; docs/control.md):
        σ̂ of the thrust, roll, pitch, yaw, then δ̂ of roll, pitch, yaw (1/s²); the model's
        (1, 1, 1, 1, 0, 0, 0) before the first flying tick or with the extension off."""
        if self._mem_src != MEM_ARRAYS:
            return (1.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0)
        S = self._state
        return (*(1.0 + float(S[k]) for k in range(S_SIG_ALT, S_SIG_YAW + 1)),
                *(float(S[k]) for k in range(S_DIST_ROLL, S_DIST_YAW + 1)))

    def shaped(self) -> tuple[float, ...]:
        """The shaped targets of the last flying tick with their rates and accelerations:
        altitude (m up, m/s, m/s²), then roll, pitch, yaw (rad, rad/s, rad/s²); zeros
        before the first (the flight log)."""
        if self._mem_src != MEM_ARRAYS:
            return (0.0,) * 12
        S = self._state
        return tuple(float(S[S_TGT + j]) for j in range(12))

    def full_output_torques(self) -> tuple[float, float, float]:
        """The torque of a full normalised output per axis (N·m; fc.laws.cascaded_pid), to
        log the torques as ArduCopter's normalised outputs."""
        p = self._params_arr
        return (float(p[P_TAU_ROLL]), float(p[P_TAU_PITCH]), float(p[P_TAU_YAW]))

    def shaped_targets(self) -> tuple[float, float, float, float]:
        """The shaped targets the laws tracked on the last flying tick: altitude (m up),
        roll, pitch, yaw (rad); zeros before the first (for logging and figures)."""
        return self.shaped()[0::3]
