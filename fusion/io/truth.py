"""Truth of a simulated sample (``truth.csv``): position, velocity, heading at every DAQ scan.

Columns by header name: ``gps_week, gps_sow, north_m, east_m, v_north_m_s, v_east_m_s,
heading_deg`` (local NED about ``base_llh``); further numeric columns are kept in ``extra``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from fusion.errors import InputFormatError
from fusion.io._common import PathLike, decode_text, display, parse_table_lines, read_bytes
from fusion.timing.timebase import week_sow_to_t_gps_s

F64 = npt.NDArray[np.float64]
TRUTH_COLUMNS = (
    "gps_week",
    "gps_sow",
    "north_m",
    "east_m",
    "v_north_m_s",
    "v_east_m_s",
    "heading_deg",
)


@dataclass(frozen=True)
class Truth:
    t_gps_s: F64
    north_m: F64
    east_m: F64
    v_north_m_s: F64
    v_east_m_s: F64
    heading_deg: F64
    extra: dict[str, F64] = field(default_factory=dict)

    @property
    def psi_rad(self) -> F64:
        return np.deg2rad(self.heading_deg)


def read_truth_csv(path: PathLike, display_name: str | None = None) -> Truth:
    name = display(path, display_name)
    text = decode_text(read_bytes(path, name), name)
    lines = text.split("\n")
    k = next((i for i, s in enumerate(lines) if s.strip()), None)
    if k is None:
        raise InputFormatError("empty file: no header line", file=name)
    header = [h.strip() for h in lines[k].split(",")]
    missing = [c for c in TRUTH_COLUMNS if c not in header]
    if missing:
        raise InputFormatError(
            f"header lacks column(s) {', '.join(missing)}", file=name, line=k + 1, field=missing[0]
        )
    dup = sorted({h for h in header if header.count(h) > 1})
    if dup:
        raise InputFormatError(f"repeated column {dup[0]!r}", file=name, line=k + 1, field=dup[0])
    body = "\n".join([""] * (k + 1) + lines[k + 1 :])
    values, line_no = parse_table_lines(body, name=name, field_names=header, what="columns")
    col = {h: values[:, i] for i, h in enumerate(header)}
    t = week_sow_to_t_gps_s(col["gps_week"], col["gps_sow"])
    back = np.flatnonzero(np.diff(t) <= 0)
    if back.size:
        i = int(back[0]) + 1
        raise InputFormatError(
            "time does not increase", file=name, line=int(line_no[i]), field="gps_sow"
        )
    extra = {h: v for h, v in col.items() if h not in TRUTH_COLUMNS}
    return Truth(
        t_gps_s=t,
        north_m=col["north_m"],
        east_m=col["east_m"],
        v_north_m_s=col["v_north_m_s"],
        v_east_m_s=col["v_east_m_s"],
        heading_deg=col["heading_deg"],
        extra=extra,
    )
