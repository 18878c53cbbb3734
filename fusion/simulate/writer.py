"""Writers of the shared recording formats (docs/formats.md) and of the truth."""

from __future__ import annotations

import json
from datetime import timedelta
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from fusion.simulate.gnss import Solution
from fusion.timing.timebase import GPS_EPOCH, t_gps_s_to_week_sow

FloatArray = npt.NDArray[np.float64]

DAQ_CHANNELS = (
    "acc_x",
    "acc_y",
    "acc_z",
    "gyro_x",
    "gyro_y",
    "gyro_z",
    "temperature",
    "time_reference",
)
DAQ_TEXT_HEADER = "# acc_x_V acc_y_V acc_z_V gyro_x_V gyro_y_V gyro_z_V temp_V timeref_V"
POS_COLUMNS = (
    "%  GPST                  latitude(deg) longitude(deg)  height(m)   Q  ns   sdn(m)   sde(m)"
    "   sdu(m)  sdne(m)  sdeu(m)  sdun(m) age(s)  ratio"
)
POS_LEGEND = (
    "% (lat/lon/height=WGS84/ellipsoidal,Q=1:fix,2:float,3:sbas,4:dgps,5:single,6:ppp,"
    "ns=# of satellites)"
)


def write_json(path: Path, doc: dict[str, Any]) -> None:
    path.write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")


def write_daq(path: Path, volts: FloatArray, encoding: str) -> None:
    """8 channels a scan; text with 5 decimals, or little-endian float32 / float64 interleaved."""
    if volts.ndim != 2 or volts.shape[1] != len(DAQ_CHANNELS):
        raise ValueError(f"DAQ array must be (n, 8), got {volts.shape}")
    if encoding == "text":
        np.savetxt(path, volts, fmt="%.5f", delimiter=" ", header=DAQ_TEXT_HEADER[2:])
    elif encoding == "float32":
        np.ascontiguousarray(volts, dtype="<f4").tofile(path)
    elif encoding == "float64":
        np.ascontiguousarray(volts, dtype="<f8").tofile(path)
    else:
        raise ValueError(f"unknown DAQ encoding {encoding!r}")


def _gpst(t_gps_s: float, decimals: int = 3) -> str:
    dt = GPS_EPOCH + timedelta(seconds=round(float(t_gps_s), 6))
    frac = f"{dt.microsecond / 1e6:.{decimals}f}"[1:]
    return dt.strftime("%Y/%m/%d %H:%M:%S") + frac


def write_pos(path: Path, sol: Solution, base_llh: tuple[float, float, float]) -> None:
    """RTKLIB llh solution, GPST calendar time."""
    lines = ["% program   : fusion.simulate (simulated solution)"]
    if len(sol.t_gps_s):
        for label, t in (("obs start", sol.t_gps_s[0]), ("obs end  ", sol.t_gps_s[-1])):
            week, sow = t_gps_s_to_week_sow(t)
            lines.append(f"% {label} : {_gpst(t, 1)} GPST (week{int(week):04d} {float(sow):.1f}s)")
    lines.append(f"% pos mode  : {sol.mode}")
    lines.append(f"% ref pos   :{base_llh[0]:14.9f} {base_llh[1]:14.9f} {base_llh[2]:10.4f}")
    lines.append("%")
    lines.append(POS_LEGEND)
    lines.append(POS_COLUMNS)
    for i, t in enumerate(sol.t_gps_s):
        lat, lon, h = sol.llh[i]
        sdn, sde, sdu = sol.sd_neu_m[i]
        lines.append(
            f"{_gpst(t)} {lat:14.9f} {lon:14.9f} {h:10.4f} {sol.q[i]:3d} {sol.ns[i]:3d} "
            f"{sdn:8.4f} {sde:8.4f} {sdu:8.4f} {0.0:8.4f} {0.0:8.4f} {0.0:8.4f} "
            f"{1.0:6.2f} {sol.ratio[i]:6.1f}"
        )
    path.write_text("\n".join(lines) + "\n", encoding="ascii")


def write_truth_csv(
    path: Path,
    t_gps_s: FloatArray,
    p_ne_m: FloatArray,
    v_ne_m_s: FloatArray,
    psi_rad: FloatArray,
) -> None:
    """truth.csv: the IMU's state at every DAQ sample (heading in [0, 360) deg)."""
    week, sow = t_gps_s_to_week_sow(t_gps_s)
    heading_deg = np.mod(np.degrees(psi_rad), 360.0)
    heading_deg = np.where(heading_deg >= 360.0 - 5e-6, 0.0, heading_deg)
    table = np.column_stack([week, sow, p_ne_m, np.round(v_ne_m_s, 5) + 0.0, heading_deg])
    np.savetxt(
        path,
        table,
        fmt=["%d", "%.6f", "%.5f", "%.5f", "%.5f", "%.5f", "%.5f"],
        delimiter=",",
        header="gps_week,gps_sow,north_m,east_m,v_north_m_s,v_east_m_s,heading_deg",
        comments="",
    )
