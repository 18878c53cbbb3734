"""Moving a single-antenna track from the antenna to the IMU through the body-frame lever arm."""

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from fusion.gnss.track import GpsTrack

FloatArray = npt.NDArray[np.float64]
G_M_S2 = 9.80665

# --------------------------------------------------------------------------- GPS


def _held_heading(psi_rad: FloatArray) -> FloatArray:
    """Heading with the gaps (standing) filled by the nearest known heading."""
    ok = np.isfinite(psi_rad)
    if not np.any(ok):
        return psi_rad.copy()
    idx = np.flatnonzero(ok)
    nearest = np.interp(np.arange(psi_rad.size), idx, np.arange(idx.size))
    return psi_rad[idx[np.rint(nearest).astype(np.int64)]]


def lever_arm_to_imu(
    tr: GpsTrack, lever_arm_imu_m: Sequence[float], lever_arm_antenna_m: Sequence[float],
) -> tuple[GpsTrack, dict[str, Any]]:
    """Move the track's positions from the antenna to the IMU with the track's heading.

    Lever arms are body-frame (forward, right, down) from the system origin. The horizontal
    part r = antenna - imu is rotated by C_b^n(psi) (eq. (14)) and subtracted; where the
    heading is unknown (standing) the nearest known heading is used.
    """
    r_b = np.asarray(lever_arm_antenna_m, np.float64) - np.asarray(lever_arm_imu_m, np.float64)
    info: dict[str, Any] = {
        "antenna_minus_imu_body_m": [float(v) for v in r_b],
        "horizontal_offset_m": float(np.hypot(r_b[0], r_b[1])),
    }
    if np.hypot(r_b[0], r_b[1]) == 0.0:
        info["corrected"] = False
        return tr, info
    psi = _held_heading(tr.psi_rad)
    c, s = np.cos(psi), np.sin(psi)
    dn = c * r_b[0] - s * r_b[1]
    de = s * r_b[0] + c * r_b[1]
    p = tr.p_ned_m.copy()
    good = np.isfinite(psi)
    p[good, 0] -= dn[good]
    p[good, 1] -= de[good]
    p[good, 2] -= r_b[2]
    info["corrected"] = True
    info["n_epochs_without_heading"] = int(np.count_nonzero(~good))
    return dataclasses.replace(tr, p_ned_m=p), info

