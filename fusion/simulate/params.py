"""SimParams: every knob of a simulated field run, with the demo recording's defaults.

Times called ``*_s`` without further qualification are seconds of true (GPS) time since the
DAQ's first sample, ``tau_s`` in the code. Distances are metres in the local NED frame about
the base receiver (``fusion`` contract, frame n).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Any

from fusion.errors import ConfigError

ENCODINGS = ("text", "float32", "float64")
# parameters written to truth_extra.json only when not at their default
_LISTED_WHEN_SET = ("timeref_fall_tau_s", "pps_gaps")
# the motion knobs (a start at speed, a walker's gait): also listed only when set
_MOTION_KNOBS = ("start_at_speed", "step_hz", "step_speed_amp_m_s")


@dataclass(frozen=True)
class SimParams:
    """Parameters of one simulated recording (frozen; use ``dataclasses.replace`` to vary)."""

    seed: int = 7
    # UTC instant of the DAQ's first sample (naive datetimes are taken as UTC).
    start_utc: datetime = datetime(1998, 5, 14, 10, 31, 7, 550000, tzinfo=UTC)
    # Base receiver (origin of the local NED frame), WGS84.
    base_lat_deg: float = 48.1316
    base_lon_deg: float = 11.5497
    base_h_m: float = 567.0
    # Height of the antenna-baseline centre (= IMU) above the base's ellipsoidal height.
    rover_up_m: float = 1.9

    # Timeline. duration_s None: rest0 + the drive of ``laps`` laps + rest1.
    # duration_s given: ``laps`` is ignored and the drive fills the time between the rests.
    duration_s: float | None = None
    rest0_s: float = 180.0
    rest1_s: float = 60.0
    laps: float = 6.0
    stops: int = 2
    stop_s: float = 12.0
    speed_m_s: float = 5.0
    accel_time_s: float = 6.0  # duration of each smooth start / stop (raised-cosine acceleration)
    # True: the recording starts while driving at speed_m_s (no rest phase; rest0_s must be 0)
    start_at_speed: bool = False
    # a walker's gait: while cruising the speed rises and falls once per step,
    # v = speed_m_s + step_speed_amp_m_s (1 - cos(2 pi step_hz t)) (whole steps per leg)
    step_hz: float = 0.0
    step_speed_amp_m_s: float = 0.0

    # Circuit: rounded rectangle, straights l1 and l2, corner arcs of radius_m; l2 = 0 is a
    # stadium (two straights, two half circles). The run starts at the middle of the first
    # l1 straight, at (start_north_m, start_east_m), heading psi0_deg; turn +1 = right turns.
    l1_m: float = 55.0
    l2_m: float = 35.0
    radius_m: float = 9.0
    transition_m: float = 4.0  # curvature ramp length at each straight/arc junction (0: step)
    psi0_deg: float = 112.0
    turn: int = 1
    start_north_m: float = 25.0
    start_east_m: float = -40.0

    # DAQ
    sample_rate_hz: float = 25.0
    clock_ppm: float = 42.0  # true rate = nominal * (1 + clock_ppm * 1e-6)
    encoding: str = "text"

    # GPS sessions (both solution kinds): first epoch daq_lead_s after the DAQ's first sample,
    # last epoch gps_lag_s before its last.
    daq_lead_s: float = 45.0
    gps_lag_s: float = 20.0
    float_s: float = 40.0  # first seconds of the carrier-phase session are float (Q = 2)
    refloat_s: float = 0.0  # float seconds after each outage
    outages: tuple[tuple[float, float], ...] = ()  # [start, end] s since the DAQ's first sample
    baseline_m: float = 1.40
    antenna_1_to_2_azimuth_in_body_deg: float = 0.0
    cp_sd_m: float = 0.007  # fixed carrier-phase noise per horizontal axis (vertical x 2)
    float_err_min_m: float = 0.1
    float_err_max_m: float = 0.3
    float_sd_m: float = 0.3  # sd written for float epochs
    pr_sd_m: float = 0.8  # sd written for pseudorange epochs
    pr_white_m: float = 0.3
    pr_gm_sigma_m: float = 0.6
    pr_gm_tau_s: float = 15.0

    # Platform: constant tilt of the IMU (and the antenna plate) against the level vehicle.
    tilt_roll_deg: float = 0.5
    tilt_pitch_deg: float = -0.6

    # Time reference channel
    marker_after_s: float = 35.0  # marker_utc = floor(UTC of first sample + marker_after_s)
    marker_delay_s: float = 0.37  # fraction of that UTC second at which the button was pressed
    marker_swallows_pps: bool = False  # True: force a delay that makes the marker cover a PPS
    missing_pps: int = 0  # number of PPS pulses dropped at random
    pps_width_s: float = 0.1
    marker_width_s: float = 0.5
    timeref_high_V: float = 5.0  # noqa: N815
    timeref_tau_s: float = 0.003  # first-order analog rise / fall (time constant)
    # the fall's own time constant (None: timeref_tau_s; 0: a sharp fall)
    timeref_fall_tau_s: float | None = None
    # PPS pulses dropped in these [start, end) windows (s since the first sample), e.g. a
    # receiver without a fix; in addition to ``missing_pps`` random ones
    pps_gaps: tuple[tuple[float, float], ...] = ()
    timeref_noise_V: float = 0.010  # noqa: N815

    # Inertial sensors (input-referred errors)
    acc_noise_g: float = 7.0e-4  # white, per sample
    acc_bias_sigma_g: float = 1.0e-4  # Gauss-Markov in-run bias
    acc_bias_tau_s: float = 300.0
    gyro_noise_deg_s: float = 0.04
    gyro_bias_sigma_deg_s: float = 0.003
    gyro_bias_tau_s: float = 400.0
    acc_turn_on_sd_V: float = 0.02  # noqa: N815 (calibration file k0 = true k0 + N(0, this))
    gyro_turn_on_sd_V: float = 0.0006  # noqa: N815
    temp_start_degC: float | None = None  # noqa: N815 (None: drawn in [20, 26])
    temp_drift_degC: float = 3.0  # noqa: N815
    temp_tau_s: float = 900.0
    g_m_s2: float = 9.80665  # gravity used by the physics and as the calibration's unit g
    earth_rate: bool = True  # gyros see the earth rate
    coriolis: bool = False  # accelerometers see 2 Omega x v (the paper neglects it)

    def with_(self, **changes: Any) -> SimParams:
        return dataclasses.replace(self, **changes)

    def start_utc_aware(self) -> datetime:
        if self.start_utc.tzinfo is None:
            return self.start_utc.replace(tzinfo=UTC)
        return self.start_utc.astimezone(UTC)

    def to_json_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.name in _LISTED_WHEN_SET + _MOTION_KNOBS and value == f.default:
                continue  # knobs added later: earlier recordings' truth files stay as they were
            if isinstance(value, datetime):
                value = self.start_utc_aware().isoformat().replace("+00:00", "Z")
            elif isinstance(value, tuple):
                value = [list(v) if isinstance(v, tuple) else v for v in value]
            out[f.name] = value
        return out

    def validate(self) -> None:
        """Raise ConfigError naming the first bad key."""
        finite = [
            f.name
            for f in dataclasses.fields(self)
            if isinstance(getattr(self, f.name), float) and not math.isfinite(getattr(self, f.name))
        ]
        if finite:
            raise ConfigError(finite[0], "must be finite")
        if self.start_at_speed:
            if self.rest0_s != 0.0:
                raise ConfigError("rest0_s", f"{self.rest0_s} s: a run that starts at speed "
                                             "has no initial rest (rest0_s 0)")
        elif self.rest0_s < 120.0:
            raise ConfigError(
                "rest0_s", f"{self.rest0_s} s: the run must start with >= 120 s at rest "
                           "(or start_at_speed with rest0_s 0)"
            )
        if self.step_hz < 0.0 or self.step_speed_amp_m_s < 0.0:
            raise ConfigError("step_hz", "step_hz and step_speed_amp_m_s must be >= 0")
        if self.rest1_s < 0.0:
            raise ConfigError("rest1_s", "must be >= 0")
        if self.sample_rate_hz <= 0.0:
            raise ConfigError("sample_rate_hz", "must be > 0")
        if abs(self.clock_ppm) > 1000.0:
            raise ConfigError("clock_ppm", f"{self.clock_ppm}: |clock error| must be <= 1000 ppm")
        if self.encoding not in ENCODINGS:
            raise ConfigError("encoding", f"{self.encoding!r}: expected one of {ENCODINGS}")
        if self.speed_m_s <= 0.0:
            raise ConfigError("speed_m_s", "must be > 0")
        if self.accel_time_s <= 0.0:
            raise ConfigError("accel_time_s", "must be > 0")
        if self.stops < 0:
            raise ConfigError("stops", "must be >= 0")
        if self.stop_s < 0.0:
            raise ConfigError("stop_s", "must be >= 0")
        if self.laps <= 0.0 and self.duration_s is None:
            raise ConfigError("laps", "must be > 0")
        if self.turn not in (1, -1):
            raise ConfigError("turn", "must be +1 (right turns) or -1 (left turns)")
        if self.radius_m <= 0.0:
            raise ConfigError("radius_m", "must be > 0")
        if self.l1_m <= 0.0 or self.l2_m < 0.0:
            raise ConfigError("l1_m", "need l1_m > 0 and l2_m >= 0")
        arc_m = 0.5 * math.pi * self.radius_m
        shortest = min(x for x in (self.l1_m, self.l2_m, arc_m) if x > 0.0)
        if not 0.0 <= self.transition_m <= shortest:
            raise ConfigError(
                "transition_m", f"{self.transition_m} m: must be in [0, {shortest:.3f}] m"
            )
        if self.baseline_m <= 0.0:
            raise ConfigError("baseline_m", "must be > 0")
        if self.daq_lead_s < 0.0 or self.gps_lag_s < 0.0:
            raise ConfigError("daq_lead_s", "daq_lead_s and gps_lag_s must be >= 0")
        if not 0.0 <= self.marker_delay_s < 1.0:
            raise ConfigError("marker_delay_s", "must be in [0, 1) s")
        if self.marker_after_s < 0.0:
            raise ConfigError("marker_after_s", "must be >= 0")
        if self.missing_pps < 0:
            raise ConfigError("missing_pps", "must be >= 0")
        if self.timeref_tau_s < 0.0:
            raise ConfigError("timeref_tau_s", "must be >= 0")
        if self.timeref_fall_tau_s is not None and self.timeref_fall_tau_s < 0.0:
            raise ConfigError("timeref_fall_tau_s", "must be >= 0 (or null: as timeref_tau_s)")
        for i, gap in enumerate(self.pps_gaps):
            if len(gap) != 2 or not gap[0] < gap[1]:
                raise ConfigError(f"pps_gaps[{i}]",
                                  f"{gap}: expected [start_s, end_s], start < end")
        for i, outage in enumerate(self.outages):
            if len(outage) != 2 or not outage[0] < outage[1]:
                raise ConfigError(
                    f"outages[{i}]", f"{outage}: expected [start_s, end_s], start < end"
                )
        if self.float_err_min_m > self.float_err_max_m:
            raise ConfigError("float_err_min_m", "must be <= float_err_max_m")
        if self.duration_s is not None and self.duration_s <= 0.0:
            raise ConfigError("duration_s", "must be > 0")


def drive_at_speed_params(**changes: Any) -> SimParams:
    """A drive that starts at speed: no rest phase, the GPS from the first seconds on.

    A road-sized circuit (straights of 200 m and 120 m, 40 m corners) at 12 m/s, first fixes
    2 s after the DAQ's first sample (the receiver had its fix before the logging started: no
    float phase), one stop on the way.
    """
    base = SimParams(start_at_speed=True, rest0_s=0.0, rest1_s=20.0, speed_m_s=12.0,
                     l1_m=200.0, l2_m=120.0, radius_m=40.0, transition_m=10.0,
                     duration_s=300.0, stops=1, stop_s=10.0, daq_lead_s=2.0, gps_lag_s=5.0,
                     float_s=0.0, marker_after_s=5.0)
    return dataclasses.replace(base, **changes)


def walk_params(**changes: Any) -> SimParams:
    """A handheld walk: 1.4 m/s with a 1.8 Hz gait (the speed rising and falling by
    0.3 m/s per step, about 1.7 m/s^2 along the track), tight turns (2 m radius, 40 deg/s),
    standing still at times (three stops of 8 s), the IMU in the hand (tilted 3 deg / -4 deg).
    By default it starts with the paper's rest phase; ``start_at_speed=True, rest0_s=0``
    starts walking."""
    base = SimParams(speed_m_s=1.4, accel_time_s=1.5, step_hz=1.8, step_speed_amp_m_s=0.15,
                     l1_m=14.0, l2_m=8.0, radius_m=2.0, transition_m=1.0, stops=3, stop_s=8.0,
                     duration_s=360.0, rest0_s=120.0, rest1_s=10.0, tilt_roll_deg=3.0,
                     tilt_pitch_deg=-4.0, daq_lead_s=2.0, gps_lag_s=5.0, float_s=0.0,
                     marker_after_s=5.0)
    return dataclasses.replace(base, **changes)
