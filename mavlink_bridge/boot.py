"""The ground links while the vehicle boots: open at once, HEARTBEAT with MAV_STATE_BOOT.

ArduPilot answers a ground station before it has finished initialising: while
``init_ardupilot`` runs, the scheduler's delay callback sends HEARTBEAT (and SYS_STATUS)
once a second, and ``GCS_MAVLINK_Copter::vehicle_system_status`` reports MAV_STATE_BOOT
until ``ap.initialised`` is set. fc-sim does the same: ``BootLinks`` opens every
endpoint as soon as the command line is read, before the flight controller's modules are
imported and the plant is started, and a thread sends a HEARTBEAT on each (type
QUADROTOR, autopilot ARDUPILOTMEGA, the mode the vehicle starts in, system_status BOOT)
at once and then at 1 Hz. ``handover()`` stops the thread and gives the open
connections to ``MavlinkBridge``, which from its first poll reads what a ground station
sent meanwhile (the messages wait in the socket's buffer: nothing is lost) and sends the
vehicle's real state.

The thread only writes: a TCP server endpoint (``tcpin:``) accepts its client at the
bridge's first read, so its first HEARTBEAT comes then; UDP and serial links have theirs
at once. The boot HEARTBEATs are not in the telemetry log (it starts with the bridge).
"""
from __future__ import annotations

import threading

from mavlink_bridge import signing as sg
from mavlink_bridge.dialect import EndpointError, connect, mavlink

BOOT_HEARTBEAT_PERIOD_S = 1.0     # as ArduPilot's delay callback
STABILIZE = 0                     # ArduCopter's custom_mode of the mode it boots in
BOOT_BASE_MODE = (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
                  | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
                  | mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED)   # telemetry.base_mode's, disarmed


class BootLinks:
    """The open endpoints and the thread that announces the booting vehicle on them."""

    def __init__(self, endpoints: list[str], sysid: int, compid: int = 1,
                 signing_key: bytes | None = None,
                 custom_mode: int = STABILIZE) -> None:
        self.endpoints = list(endpoints)
        self.connections: list = []
        self.heartbeats_sent = 0
        self._custom_mode = int(custom_mode)
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._run, daemon=True, name="boot-heartbeat")
        try:
            for i, ep in enumerate(self.endpoints):
                conn = connect(ep, sysid, compid)
                self.connections.append(conn)
                if signing_key is not None:   # signed from the first frame; link ids: the bridge's
                    sg.setup_outgoing(conn.mav, signing_key, i + 1, sg.timestamp_now())
        except EndpointError:
            self.close()
            raise
        if self.connections:
            self._thread.start()

    def _beat(self) -> None:
        with self._lock:
            if self._stop.is_set():
                return
            for conn in self.connections:
                try:
                    conn.mav.heartbeat_send(mavlink.MAV_TYPE_QUADROTOR,
                                            mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                            BOOT_BASE_MODE, self._custom_mode,
                                            mavlink.MAV_STATE_BOOT, 3)
                except OSError:        # nobody listening yet (ECONNREFUSED on udpout): next beat
                    pass
            self.heartbeats_sent += 1

    def _run(self) -> None:
        self._beat()
        while not self._stop.wait(BOOT_HEARTBEAT_PERIOD_S):
            self._beat()

    def handover(self) -> list:
        """Stop announcing and return the open connections (in endpoint order); the caller
        owns them from now on."""
        with self._lock:
            self._stop.set()
        if self._thread.is_alive():
            self._thread.join()
        conns, self.connections = self.connections, []
        return conns

    def close(self) -> None:
        """Stop announcing and close every connection (fc-sim failed before its bridge)."""
        for conn in self.handover():
            try:
                conn.close()
            except OSError:
                pass
