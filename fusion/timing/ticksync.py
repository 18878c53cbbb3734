"""A logger's device tick -> GPS time, from RTKLIB ``.tag`` arrival times or a constant offset."""

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from fusion.errors import ConfigError, ProcessingError
from fusion.io import ImuLog, TimeTag
from fusion.timing.timebase import t_gps_s_to_gpst_calendar

FloatArray = npt.NDArray[np.float64]
G_M_S2 = 9.80665

# --------------------------------------------------------------------------- time


@dataclass(frozen=True)
class TickSync:
    """IMU tick -> GPS time: ``t_gps_s = tick_ms / 1000 + offset_s + rate * (tick - tick0)
    - logger_delay_s + residual_offset_s``.

    ``offset_s`` and ``rate`` come from the lower envelope of (tag arrival time - tick) over the
    run (or a given constant offset); residuals are arrival minus that line (>= 0 ideally: the
    logger receives a line after it is sampled, in chunks).
    """

    method: str  # 'tag' | 'constant'
    offset_s: float
    rate: float  # dimensionless clock-rate error of the tick against GPS time
    tick0_ms: float
    logger_delay_s: float
    residual_offset_s: float = 0.0
    residual_offset_source: str = "none"
    tag_start_t_gps_s: float | None = None
    n_records: int = 0
    n_samples_mapped: int = 0
    line_end_adjust: str = "none"
    residual_min_s: float = float("nan")
    residual_median_s: float = float("nan")
    residual_p99_s: float = float("nan")
    residual_max_s: float = float("nan")
    envelope_fit_rms_s: float = float("nan")
    estimates: dict[str, Any] = dataclasses.field(default_factory=dict)

    @property
    def rate_ppm(self) -> float:
        return self.rate * 1e6

    def t_gps_s(self, tick_ms: FloatArray) -> FloatArray:
        tick = np.asarray(tick_ms, np.float64)
        return (tick * 1e-3 + self.offset_s + self.rate * (tick - self.tick0_ms) * 1e-3
                - self.logger_delay_s + self.residual_offset_s)

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "method": self.method,
            "offset_s": self.offset_s,
            "rate_ppm": self.rate_ppm,
            "tick0_ms": self.tick0_ms,
            "logger_delay_s": self.logger_delay_s,
            "residual_offset_s": self.residual_offset_s,
            "residual_offset_source": self.residual_offset_source,
            "total_latency_s": self.logger_delay_s - self.residual_offset_s,
            "formula": "t_gps_s = tick_ms/1000 + offset_s + rate_ppm*1e-6*(tick_ms - tick0_ms)"
                       "/1000 - logger_delay_s + residual_offset_s",
        }
        if self.method == "tag":
            assert self.tag_start_t_gps_s is not None
            out.update({
                "tag_start_t_gps_s": self.tag_start_t_gps_s,
                "tag_start_gpst": t_gps_s_to_gpst_calendar(self.tag_start_t_gps_s)
                .isoformat(timespec="milliseconds"),
                "n_tag_records": self.n_records,
                "n_samples_mapped": self.n_samples_mapped,
                "line_end_adjust": self.line_end_adjust,
                "arrival_minus_envelope_s": {
                    "min": self.residual_min_s, "median": self.residual_median_s,
                    "p99": self.residual_p99_s, "max": self.residual_max_s,
                },
                "envelope_fit_rms_s": self.envelope_fit_rms_s,
            })
        out["time_offset_estimates"] = self.estimates
        return out


def tag_arrival_t_gps_s(
    line_end_offsets: npt.ArrayLike, tag: TimeTag, line_ends_before: npt.ArrayLike | None = None,
) -> FloatArray:
    """GPS arrival time of each line: the first tag record whose byte count covers its end.

    ``line_ends_before[i]`` is added to the line's end offset to get the position in the file
    the tag counted (the number of line ends up to and including line i when the tag counted a
    CRLF original of this LF file; None when the tag counted this file). NaN where the tag
    ended before the line.
    """
    pos = np.asarray(line_end_offsets, np.int64)
    if line_ends_before is not None:
        pos = pos + np.asarray(line_ends_before, np.int64)
    counts = tag.byte_offset.astype(np.int64)
    k = np.searchsorted(counts, pos, side="left")
    out = np.full(pos.size, np.nan)
    ok = k < counts.size
    out[ok] = tag.t_gps_s[k[ok]]
    return out


def tick_sync_from_tag(
    tick_ms: FloatArray,
    arrival_t_gps_s: FloatArray,
    *,
    tag: TimeTag,
    logger_delay_s: float = 0.0,
    window_s: float = 10.0,
    line_end_adjust: str = "none",
) -> TickSync:
    """Fit tick -> GPS time to the lower envelope of (arrival - tick).

    The arrival is at or after the sampling (the logger writes in chunks), so the minimum of
    each ``window_s`` window lies closest to the fixed part of the latency; a straight line
    through the window minima (two passes, minima more than 3 MAD above the first line dropped)
    gives offset and rate.
    """
    tick = np.asarray(tick_ms, np.float64)
    arr = np.asarray(arrival_t_gps_s, np.float64)
    ok = np.isfinite(arr)
    if np.count_nonzero(ok) < 10:
        raise ProcessingError(
            f"only {int(np.count_nonzero(ok))} IMU lines are covered by the time tags: "
            "the .tag file does not belong to this log")
    tick0 = float(tick[ok][0])
    x_s = (tick[ok] - tick0) * 1e-3
    d_s = arr[ok] - tick[ok] * 1e-3
    win = np.floor(x_s / window_s).astype(np.int64)
    starts = np.flatnonzero(np.r_[True, np.diff(win) != 0])
    ends = np.r_[starts[1:], win.size]
    mx = np.empty(starts.size)
    md = np.empty(starts.size)
    for j, (a, b) in enumerate(zip(starts, ends, strict=True)):
        i = a + int(np.argmin(d_s[a:b]))
        mx[j], md[j] = x_s[i], d_s[i]
    keep = np.ones(mx.size, bool)
    if mx.size >= 2:
        for _ in range(2):
            c = np.polyfit(mx[keep], md[keep], 1)
            r = md - np.polyval(c, mx)
            mad = float(np.median(np.abs(r[keep] - np.median(r[keep])))) + 1e-4
            keep = r <= 3.0 * 1.4826 * mad
            if np.count_nonzero(keep) < 2:
                keep[:] = True
                break
        slope, icpt = np.polyfit(mx[keep], md[keep], 1)
    else:
        slope, icpt = 0.0, float(md[0])
    fit_rms = float(np.sqrt(np.mean((md[keep] - (icpt + slope * mx[keep])) ** 2)))
    res = d_s - (icpt + slope * x_s)
    return TickSync(
        method="tag", offset_s=float(icpt), rate=float(slope), tick0_ms=tick0,
        logger_delay_s=float(logger_delay_s), tag_start_t_gps_s=tag.start_t_gps_s,
        n_records=int(tag.tick_ms.size), n_samples_mapped=int(np.count_nonzero(ok)),
        line_end_adjust=line_end_adjust,
        residual_min_s=float(res.min()), residual_median_s=float(np.median(res)),
        residual_p99_s=float(np.percentile(res, 99)), residual_max_s=float(res.max()),
        envelope_fit_rms_s=fit_rms,
    )


def line_end_adjustment(log: ImuLog, raw: bytes, tag: TimeTag, mode: str) -> tuple[
        npt.NDArray[np.int64] | None, str]:
    """Line ends to add so positions match the tag's byte counts ('auto' | 'crlf' | 'none')."""
    # newlines up to and including each data line's end
    nl_upto = log.line.copy()
    if raw and not raw.endswith(b"\n") and int(log.line_end_offsets[-1]) == len(raw):
        nl_upto[-1] -= 1  # the last line has no line end (a skipped partial line keeps its own)
    if mode == "none":
        return None, "none"
    if mode == "crlf":
        return nl_upto, "crlf"
    if mode != "auto":
        raise ConfigError("tag_line_ends", f"must be 'auto', 'crlf' or 'none', got {mode!r}")
    if b"\r\n" in raw[:4096]:
        return None, "none"  # the file still has its CRLF ends: offsets match the tag's counts
    last = int(tag.byte_offset[-1]) if tag.byte_offset.size else 0
    size = len(raw)
    n_nl = raw.count(b"\n")
    if abs(last - (size + n_nl)) < abs(last - size):
        return nl_upto, "crlf (auto: the tag counted CRLF line ends, this file has LF)"
    return None, "none (auto)"


