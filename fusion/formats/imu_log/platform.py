"""What carries the IMU: ``"vehicle"`` or ``"pedestrian"``, given or detected from the data.

A car and a person walking differ in two things the recording shows without any setting:

* the speed profile of the GPS: a walk stays below about 2.5 m/s (the 95th percentile of the
  speed while moving is under ``PEDESTRIAN_MAX_P95_SPEED_M_S``), a drive does not;
* the step frequency: every step shakes the specific-force norm at 1.2-3 Hz, so while moving
  most of its power (``step_band_fraction``, the Welch power in ``STEP_BAND_HZ`` over the power
  in 0.3-15 Hz) lies in that band; a car's vibration is broadband and higher.

Pedestrian when both say so; a vehicle otherwise (and when nothing moves, with a note). The
platform decides the non-holonomic constraint (vehicles only, ``fusion.preparation``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from fusion.io import PosSolution

FloatArray = npt.NDArray[np.float64]
PLATFORMS = ("vehicle", "pedestrian")
MOVING_SPEED_M_S = 0.3
PEDESTRIAN_MAX_P95_SPEED_M_S = 3.0
STEP_BAND_HZ = (1.2, 3.0)
PEDESTRIAN_MIN_STEP_FRACTION = 0.3
_RESAMPLE_HZ = 50.0
_FULL_BAND_HZ = (0.3, 15.0)


def speed_of_solution(sol: PosSolution, base_llh: Sequence[float]) -> FloatArray:
    """Horizontal GPS speed at every epoch: the velocity columns, else central differences
    of the positions."""
    if sol.v_n_m_s is not None and sol.v_e_m_s is not None:
        return np.asarray(np.hypot(sol.v_n_m_s, sol.v_e_m_s), np.float64)
    from fusion.gnss.track import to_local_ned

    p = to_local_ned(sol.lat_deg, sol.lon_deg, sol.h_m, base_llh)
    t = sol.t_gps_s
    v = np.gradient(p[:, :2], t, axis=0) if t.size > 2 else np.zeros((t.size, 2))
    return np.asarray(np.hypot(v[:, 0], v[:, 1]), np.float64)


def detect_platform(t_gps_s: FloatArray, f_b_m_s2: FloatArray, t_epochs_s: FloatArray,
                    speed_m_s: FloatArray) -> dict[str, Any]:
    """{"platform", "source": "detected", "why", "speed_p95_m_s", "step_band_fraction",
    "step_frequency_hz", "moving_s"} from the GPS speed at its epochs and the specific-force
    norm at the IMU samples."""
    speed = np.asarray(speed_m_s, np.float64)
    t_ep = np.asarray(t_epochs_s, np.float64)
    ok = np.isfinite(speed)
    moving_ep = ok & (speed > MOVING_SPEED_M_S)
    out: dict[str, Any] = {"source": "detected", "speed_p95_m_s": None,
                           "step_band_fraction": None, "step_frequency_hz": None,
                           "moving_s": 0.0}
    if np.count_nonzero(moving_ep) < 8:
        out.update(platform="vehicle", why="the GPS shows almost no motion: vehicle assumed "
                                           "(set 'platform' to say otherwise)")
        return out
    p95 = float(np.percentile(speed[moving_ep], 95))
    out["speed_p95_m_s"] = p95
    t = np.asarray(t_gps_s, np.float64)
    grid = np.arange(t[0], t[-1], 1.0 / _RESAMPLE_HZ)
    moving = np.interp(grid, t_ep[ok], moving_ep[ok].astype(np.float64)) > 0.5
    out["moving_s"] = float(np.count_nonzero(moving) / _RESAMPLE_HZ)
    norm = np.interp(grid, t, np.linalg.norm(np.asarray(f_b_m_s2)[:, :3], axis=1))
    x = norm[moving]
    nper = int(5 * _RESAMPLE_HZ)
    if x.size < 2 * nper:
        out.update(platform="vehicle", why=f"only {out['moving_s']:.0f} s in motion: too "
                                           "little to tell a walk from a drive, vehicle assumed")
        return out
    from scipy.signal import welch  # here, not at import (scipy.signal is slow to load)

    freq, psd = welch(x - x.mean(), fs=_RESAMPLE_HZ, nperseg=nper)
    full = (freq >= _FULL_BAND_HZ[0]) & (freq <= _FULL_BAND_HZ[1])
    band = (freq >= STEP_BAND_HZ[0]) & (freq <= STEP_BAND_HZ[1])
    total = float(np.sum(psd[full]))
    frac = float(np.sum(psd[band]) / total) if total > 0 else 0.0
    out["step_band_fraction"] = frac
    out["step_frequency_hz"] = float(freq[band][np.argmax(psd[band])]) if np.any(band) else None
    walk_speed = p95 <= PEDESTRIAN_MAX_P95_SPEED_M_S
    steps = frac >= PEDESTRIAN_MIN_STEP_FRACTION
    facts = (f"GPS speed while moving {p95:.1f} m/s (95th percentile; a walk stays under "
             f"{PEDESTRIAN_MAX_P95_SPEED_M_S:g}), {frac:.0%} of the specific-force power at "
             f"{STEP_BAND_HZ[0]:g}-{STEP_BAND_HZ[1]:g} Hz, peak {out['step_frequency_hz']:.1f} "
             f"Hz (steps: at least {PEDESTRIAN_MIN_STEP_FRACTION:.0%})")
    if walk_speed and steps:
        out.update(platform="pedestrian", why="pedestrian: " + facts)
    else:
        out.update(platform="vehicle", why="vehicle: " + facts)
    return out


def platform_report(given: str | None, t_gps_s: FloatArray, f_b_m_s2: FloatArray,
                    t_epochs_s: FloatArray, speed_m_s: FloatArray) -> dict[str, Any]:
    """The platform as given (with what the data say beside it) or as detected."""
    det = detect_platform(t_gps_s, f_b_m_s2, t_epochs_s, speed_m_s)
    if given is None:
        det["note"] = (f"platform not given: detected {det['platform']} ({det['why']}); set "
                       "'platform' in imulog.json to override")
        return det
    rep = dict(det, platform=given, source="given", detected=det["platform"])
    if det["platform"] != given:
        rep["note"] = (f"platform given as {given}, but the data look like a "
                       f"{det['platform']} ({det['why']})")
    return rep
