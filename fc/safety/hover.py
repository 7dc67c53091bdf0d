"""Hover thrust learnt in flight, and the pilot's throttle curve built on it (ArduCopter).

``MOT_THST_HOVER`` is the thrust that holds altitude, as a fraction of the maximum
thrust the mixer can command (``Mixer.max_thrust_n``): the same meaning as
ArduCopter's (``AP_MotorsMulticopter``: "motor thrust needed to hover expressed as a
number from 0 to 1"). It is a measurement of the vehicle, not of its model: the
learner averages the thrust the controller really commands while the vehicle holds
its altitude, so a lighter, heavier or weaker-motored airframe than the controller's
model gets its own value.

Learning (``MOT_HOVER_LEARN`` 1 or 2), as ArduCopter's ``Copter::update_throttle_hover``
and ``AP_MotorsMulticopter::update_throttle_hover``, at 100 Hz of simulation time:

    only when armed and flying, in a mode that controls the throttle (not STABILIZE),
    with no climb or descent demanded, |v_d| < 0.6 m/s, |roll|, |pitch| < 5°, thrust > 0:
    hover ← clamp(hover + dt/(dt + 10 s)·(thrust_frac - hover), 0.125, 0.6875)

"No climb or descent demanded" is ArduCopter's ``is_zero(vel_desired.z)``; here the
altitude reference of the command filter must move slower than
``LEARN_CLIMB_REF_MAX_M_S`` (the filter approaches its target exponentially, so its
rate is never exactly zero). With ``MOT_HOVER_LEARN`` 2 the learnt value is saved on
disarm like a parameter set over MAVLink (``Commander``); with 1 it lives until the
process ends.
"""
from __future__ import annotations

import math

HOVER_TC_S = 10.0                      # AP_MOTORS_THST_HOVER_TC
HOVER_MIN = 0.125                      # AP_MOTORS_THST_HOVER_MIN
HOVER_MAX = 0.6875                     # AP_MOTORS_THST_HOVER_MAX
HOVER_LEARN_HZ = 100.0                 # Copter::update_throttle_hover's rate
LEARN_VD_MAX_M_S = 0.6                 # |vertical speed| below this
LEARN_TILT_MAX_RAD = math.radians(5.0)  # |roll| and |pitch| below this
LEARN_CLIMB_REF_MAX_M_S = 0.05         # "no climb or descent demanded" (module docstring)

LEARN_OFF, LEARN, LEARN_AND_SAVE = 0, 1, 2   # MOT_HOVER_LEARN values


def hover_learning_allowed(climb_ref_m_s: float, vd_m_s: float, roll_rad: float,
                           pitch_rad: float, thrust_frac: float) -> bool:
    """ArduCopter's level-hover test: no climb demanded, slow, level, thrust > 0."""
    return (abs(climb_ref_m_s) < LEARN_CLIMB_REF_MAX_M_S and abs(vd_m_s) < LEARN_VD_MAX_M_S
            and abs(roll_rad) < LEARN_TILT_MAX_RAD and abs(pitch_rad) < LEARN_TILT_MAX_RAD
            and thrust_frac > 0.0)


def learn_hover(hover_frac: float, thrust_frac: float, dt_s: float) -> float:
    """One step of the hover-thrust filter: first order, time constant HOVER_TC_S, the
    result kept in [HOVER_MIN, HOVER_MAX] (what ArduCopter's throttle curve can reach)."""
    h = hover_frac + (dt_s / (dt_s + HOVER_TC_S)) * (thrust_frac - hover_frac)
    return HOVER_MIN if h < HOVER_MIN else (HOVER_MAX if h > HOVER_MAX else h)


def pilot_throttle(stick: float, hover_frac: float) -> float:
    """The throttle (fraction of the maximum thrust) for a throttle stick in 0..1.

    ArduCopter's ``Mode::get_pilot_desired_throttle`` with the stick's mid at 0.5: a
    cubic expo curve through (0, 0), (0.5, hover) and (1, 1), so mid-stick hovers
    whatever the airframe, once the hover thrust is known.
    """
    s = 0.0 if stick < 0.0 else (1.0 if stick > 1.0 else stick)
    expo = -(hover_frac - 0.5) / 0.375
    expo = -0.5 if expo < -0.5 else (1.0 if expo > 1.0 else expo)
    return s * (1.0 - expo) + expo * s * s * s


def non_takeoff_throttle(hover_frac: float) -> float:
    """Below this throttle a landed vehicle stays landed (ArduCopter: half the hover)."""
    return max(0.0, hover_frac / 2.0)


class HoverLearner:
    """MOT_THST_HOVER's live value, learnt in flight and kept in the parameter store.

    params: the ParamStore (``get``/``set``). ``value`` is the hover thrust fraction in use;
    ``step`` learns at HOVER_LEARN_HZ of simulation time and writes the value to the store
    once a second (a ground station reads the live value, as on ArduCopter); ``store`` on
    disarm writes it and, with MOT_HOVER_LEARN 2, hands it to ``on_saved(name, value)``
    (fc-sim persists it like a PARAM_SET). A value set in the store by someone else (a
    PARAM_SET, a .parm file) is taken over at the next ``step``.
    """

    __slots__ = ("params", "value", "on_saved", "_in_store", "_saved", "_slot")

    def __init__(self, params) -> None:
        self.params = params
        self.value = params.get("MOT_THST_HOVER")
        self.on_saved = None            # Callable[[str, float], None] | None
        self._in_store = self.value     # the value last written to MOT_THST_HOVER
        self._saved = self.value        # ... and last handed to on_saved
        self._slot = -1                 # the last HOVER_LEARN_HZ slot of simulation time

    def due(self, now_s: float, param_value: float) -> bool:
        """True on the first tick of each HOVER_LEARN_HZ slot of simulation time (then call
        ``learn`` if the vehicle is in a level hover). param_value: MOT_THST_HOVER now; a
        value someone else set there is taken over."""
        if param_value != self._in_store:
            self.value = self._in_store = param_value
        slot = int(now_s * HOVER_LEARN_HZ + 1e-9)
        if slot == self._slot:
            return False
        self._slot = slot
        return True

    def learn(self, learn: int, thrust_frac: float) -> None:
        """One learning step (MOT_HOVER_LEARN ``learn``) towards the thrust commanded now;
        the value goes to the store once a second."""
        if learn == LEARN_OFF:
            return
        self.value = learn_hover(self.value, thrust_frac, 1.0 / HOVER_LEARN_HZ)
        if self._slot % int(HOVER_LEARN_HZ) == 0:
            self.store(learn)

    def store(self, learn: int, save: bool = False) -> None:
        """Write the learnt value to MOT_THST_HOVER (learning on); with ``save`` (on disarm)
        and MOT_HOVER_LEARN 2 also save it (ArduCopter: ``save_params_on_disarm``)."""
        if learn == LEARN_OFF:
            return
        if self.value != self._in_store:
            self._in_store = self.params.set("MOT_THST_HOVER", self.value)
        if save and learn == LEARN_AND_SAVE and self._saved != self.value:
            self._saved = self.value
            if self.on_saved is not None:
                self.on_saved("MOT_THST_HOVER", self.value)
