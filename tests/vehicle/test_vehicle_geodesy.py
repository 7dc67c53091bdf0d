"""vehicle.geodesy: pymap3d loaded without python-dateutil (fc-sim's start-up), which any
later import still finds."""
import importlib.util
import subprocess
import sys

import pytest


@pytest.mark.skipif(importlib.util.find_spec("dateutil") is None,
                    reason="python-dateutil is not installed (matplotlib brings it)")
def test_geodesy_does_not_load_dateutil_and_leaves_it_importable():
    code = ("import sys, vehicle.geodesy as g\n"
            "assert 'dateutil' not in sys.modules, 'dateutil loaded'\n"
            "n, e, d = g.lla_to_ned(-35.36, 149.17, 590.0, (-35.363261, 149.165230, 584.0))\n"
            "lat, lon, alt = g.ned_to_lla((n, e, d), (-35.363261, 149.165230, 584.0))\n"
            "assert abs(lat + 35.36) < 1e-9 and abs(lon - 149.17) < 1e-9 and abs(alt - 590) < 1e-6\n"
            "import dateutil.parser\n"
            "print(dateutil.parser.parse('2026-12-25T01:00:00').year)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "2026"
