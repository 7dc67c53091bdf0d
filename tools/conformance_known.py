"""Where fc-sim answers differently from the ArduCopter recording, and why.

Keys are flattened observation keys (tools/conformance.py ``flatten``: "scenario.key.sub"),
or shell-style patterns of them (``fnmatch``: "mission_bad_items.*.stored"). Each is a
deliberate departure, listed with its reason in docs/mavlink.md, "Differences from
ArduCopter". Anything else that differs fails the comparison.
"""
from __future__ import annotations

from fnmatch import fnmatchcase

_ATOMIC = ("a refused upload leaves the previous mission whole; ArduCopter has already cut "
           "its store to the new count and keeps a mix of the two missions")
_MODES = ("a mode fc-sim does not fly: 'No such mode N' and FAILED, as an ArduCopter built "
          "without it")

KNOWN_DIFFERENCES: dict[str, str] = {
    "identity.capabilities": "fc-sim stores no fence or rally points and has no FTP, terrain "
                             "data, compass calibration or flight termination: it does not "
                             "claim those capabilities",
    "modes_disarmed.ACRO": _MODES,
    "modes_disarmed.CIRCLE": _MODES,
    "modes_disarmed.POSHOLD": _MODES,
    "modes_disarmed.SMART_RTL": _MODES,
    "mission_bad_items.*.count_after": _ATOMIC,
    "mission_bad_items.*.stored": _ATOMIC,
    "mission_bad_items.negative_loiter_time.*": "a negative time is refused (INVALID_PARAM1, "
                                                "said); ArduCopter casts it to 65531 s",
    "mission_bad_items.spline_waypoint.*": "fc-sim does not fly spline waypoints: refused "
                                           "(UNSUPPORTED, said) rather than flown straight",
    "parameters.set_nan": "a NaN PARAM_SET is answered with the unchanged value and a text; "
                          "ArduCopter ignores it without an answer",
    "parameters.set_out_of_range": "fc-sim keeps its table's ranges (WPNAV_SPEED 10..2000 "
                                   "cm/s); ArduCopter stores any finite value",
    "parameters.texts": "fc-sim says why a PARAM_SET was refused or unknown; ArduCopter is "
                        "silent",
}


def known_pattern(key: str) -> str | None:
    """The first KNOWN_DIFFERENCES pattern that covers key, or None."""
    return next((p for p in KNOWN_DIFFERENCES if fnmatchcase(key, p)), None)


def known_reason(key: str) -> str | None:
    pattern = known_pattern(key)
    return None if pattern is None else KNOWN_DIFFERENCES[pattern]
