"""IMU-to-body mounting: the direction-cosine matrix of a list of roll/pitch/yaw rotations."""

import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from fusion.errors import ConfigError

FloatArray = npt.NDArray[np.float64]
G_M_S2 = 9.80665

# --------------------------------------------------------------------------- mounting


def _rot_x(a: float) -> FloatArray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rot_y(a: float) -> FloatArray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rot_z(a: float) -> FloatArray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def mounting_matrix(rpy_deg: Sequence[Sequence[float]]) -> FloatArray:
    """C_b_imu with v_b = C_b_imu @ v_imu: the rotations applied in order.

    ``C = C_k ... C_1``, ``C_i = R_z(yaw_i) R_y(pitch_i) R_x(roll_i)`` (degrees in).
    """
    C = np.eye(3)
    for i, rpy in enumerate(rpy_deg):
        if len(rpy) != 3:
            raise ConfigError(f"mounting_rpy_deg[{i}]", "must be [roll, pitch, yaw] in degrees")
        r, p, y = (math.radians(float(a)) for a in rpy)
        C = _rot_z(y) @ _rot_y(p) @ _rot_x(r) @ C
    return C

