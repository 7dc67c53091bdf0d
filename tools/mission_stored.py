"""A mission as ArduCopter stores it: what a download gives back after an upload.

ArduCopter does not keep the MAVLink items it was sent: it packs each command into its own
small types and rebuilds zeroed items on download (home as item 0 in frame 0, frames
0/3/10 with no _INT numbers, parameters it does not keep as 0, integer ones truncated,
altitude through float32 centimetres). The rules are the vehicle's own, written once in
``mavlink_bridge.mission_codec`` (fc-sim stores missions with it); this module applies
them to a plan, so tools/mission.py compares a download with a plan, and writes downloads,
the same way whatever the vehicle.
"""
from __future__ import annotations

from dataclasses import fields

import numpy as np

import mission_files as mf
from mavlink_bridge.mission_codec import ItemError, store_item

ml = mf.ml
F32 = np.float32


def _stored_z(st, z: float, from_vehicle: bool) -> float:
    """The altitude a download returns. A download's own z is float32(cm) * 0.01 already:
    ``from_vehicle`` rounds it back to its centimetre instead of truncating z*100 again
    (ArduCopter's own re-upload of a download is not idempotent; this is)."""
    if not st.has_location:
        return st.xyz[2]
    cm = round(float(z) * 100.0) if from_vehicle else st.alt_cm
    return float(F32(F32(cm) * F32(0.01)))


def _generic(it: mf.Item) -> mf.Item:
    """A command whose packing mission_codec does not model (rare in Copter plans): its
    parameters as float32 with NaN as 0, no location (an approximation)."""
    p = [0.0 if v != v else v for v in it.params]
    return mf.Item(it.seq, ml.MAV_FRAME_GLOBAL, it.command, 0, 1, *p, 0, 0, 0.0, it.mission_type)


def ardupilot_stored(items: list[mf.Item], home=None, from_vehicle: bool = False) -> list[mf.Item]:
    """items as ArduCopter (4.x, Copter build) gives them back on download after an upload.

    Item 0 is the vehicle's home, not what was uploaded: ``home`` (an Item, e.g. a
    download's item 0, or (lat, lon, alt AMSL)), else item 0's own position, as a
    NAV_WAYPOINT in frame 0 with params 0; current 0, autocontinue 1 everywhere.
    ``from_vehicle``: the items are a download (``_stored_z``), which makes the function
    idempotent. An item ArduCopter refuses raises MissionFileError with its
    MAV_MISSION_RESULT (a frame it does not take: UNSUPPORTED_FRAME).
    """
    out = []
    for seq, it in enumerate(items):
        if seq == 0:
            h = it if home is None else home
            x, y, z = (h.x, h.y, h.z) if isinstance(h, mf.Item) else \
                (mf.deg_to_e7(h[0]), mf.deg_to_e7(h[1]), h[2])
            z = float(F32(F32(round(float(z) * 100.0)) * F32(0.01)))
            out.append(mf.Item(0, ml.MAV_FRAME_GLOBAL, ml.MAV_CMD_NAV_WAYPOINT, x=x, y=y, z=z,
                               mission_type=it.mission_type))
            continue
        st = store_item(seq, it.frame, it.command, it.params, it.x, it.y, it.z)
        if isinstance(st, ItemError):
            if st.result == ml.MAV_MISSION_UNSUPPORTED and it.command in ml.enums["MAV_CMD"]:
                out.append(_generic(it))
                continue
            name = ml.enums["MAV_MISSION_RESULT"][st.result].name
            raise mf.MissionFileError(f"item {seq} ({it.name}): {st.reason}; ArduCopter "
                                      f"refuses it ({name})")
        x, y = (st.lat_e7, st.lon_e7) if st.has_location else st.xyz[:2]
        out.append(mf.Item(seq, st.frame, it.command, 0, 1, *st.params, x, y,
                           _stored_z(st, it.z, from_vehicle), it.mission_type))
    return out


def mission_diff(planned: list[mf.Item], downloaded: list[mf.Item]) -> list[str]:
    """How a download differs from the uploaded plan, both as ArduCopter stores them (item 0,
    the vehicle's home, is not compared): [] when the vehicle holds the plan."""
    if not downloaded:
        return ["the vehicle has no mission"]
    want = ardupilot_stored(planned, home=downloaded[0])
    got = ardupilot_stored(downloaded, from_vehicle=True)
    out = [f"{len(got) - 1} items on the vehicle, {len(want) - 1} planned"] \
        if len(want) != len(got) else []
    for a, b in zip(want[1:], got[1:]):
        if a != b:
            out.append(f"item {a.seq}: " + ", ".join(
                f"{f.name} {getattr(a, f.name)!r} planned, {getattr(b, f.name)!r} on the vehicle"
                for f in fields(mf.Item) if getattr(a, f.name) != getattr(b, f.name)))
    return out
