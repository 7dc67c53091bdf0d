"""Parameters set over MAVLink survive a restart of fc-sim (the --param-store file, like EEPROM)."""
import subprocess
import sys

from conftest import client, free_udp_port, mavutil, wait_for

MAV = mavutil.mavlink


def _start(sitl_factory, store, *extra):
    port = free_udp_port()
    sitl = sitl_factory("--speedup", "1", "--param-store", str(store),
                        "--gcs", f"udpout:127.0.0.1:{port}", *extra)
    conn = client(port)
    assert conn.wait_heartbeat(timeout=20) is not None, sitl.banner
    return sitl, conn


def _read(conn, name):
    conn.mav.param_request_read_send(conn.target_system, conn.target_component,
                                     name.encode(), -1)
    return wait_for(conn, lambda m: m.param_id == name, "PARAM_VALUE", timeout_s=10).param_value


def test_param_set_survives_a_restart(sitl_factory, tmp_path):
    store = tmp_path / "params.parm"
    sitl, conn = _start(sitl_factory, store)
    assert _read(conn, "RTL_ALT") == 1500.0
    conn.mav.param_set_send(conn.target_system, conn.target_component, b"RTL_ALT", 3000.0,
                            MAV.MAV_PARAM_TYPE_REAL32)
    wait_for(conn, lambda m: m.param_id == "RTL_ALT" and m.param_value == 3000.0, "PARAM_VALUE",
             timeout_s=10)
    assert "\nRTL_ALT 3000\n" in store.read_text()  # saved synchronously, before the echo
    err = sitl.stop()
    conn.close()
    assert sitl.proc.returncode == 0, err

    sitl2, conn2 = _start(sitl_factory, store)
    assert _read(conn2, "RTL_ALT") == 3000.0
    assert _read(conn2, "ANGLE_MAX") == 3000.0  # untouched ones are still the defaults
    err = sitl2.stop()
    conn2.close()
    assert sitl2.proc.returncode == 0, err


def test_command_line_param_overrides_the_store_without_being_saved(sitl_factory, tmp_path):
    store = tmp_path / "params.parm"
    store.write_text("RTL_ALT 2500\nWPNAV_SPEED 700\n")
    sitl, conn = _start(sitl_factory, store, "--param", "RTL_ALT=4000")
    assert _read(conn, "RTL_ALT") == 4000.0
    assert _read(conn, "WPNAV_SPEED") == 700.0
    conn.mav.param_set_send(conn.target_system, conn.target_component, b"WPNAV_SPEED", 900.0,
                            MAV.MAV_PARAM_TYPE_REAL32)
    wait_for(conn, lambda m: m.param_id == "WPNAV_SPEED" and m.param_value == 900.0,
             "PARAM_VALUE", timeout_s=10)
    sitl.stop()
    conn.close()
    text = store.read_text()
    assert "\nWPNAV_SPEED 900\n" in text and "\nRTL_ALT 2500\n" in text


def test_corrupt_store_refuses_to_start(tmp_path):
    store = tmp_path / "params.parm"
    store.write_text("RTL_ALT 3000\n\x00\x00garbage here\n")
    r = subprocess.run([sys.executable, "-m", "fcsim.cli", "--param-store", str(store),
                        "--gcs", f"udpout:127.0.0.1:{free_udp_port()}", "--duration", "1"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode != 0
    assert str(store) in r.stderr and "--no-param-store" in r.stderr
    assert store.read_text() == "RTL_ALT 3000\n\x00\x00garbage here\n"  # kept as it was
