"""The one preparation stage: ``Preprocessed`` + a validated ``FilterConfig`` -> the filter's
inputs (``FilterInputs``): the alignment, the IMU inputs as the strapdown integrates them
(interval means when configured), the scheduled GPS measurements with the exact time shift of
each fix and their R, P0, Q, and the configuration raised to the rest-phase floors.

``fusion.pipeline.solve``, the sweeps and autotune (``fusion.tuning``) and the augmented
model's evaluation (``fusion.evaluation.scores``) all call it, so every one of them runs the
filter on exactly the same inputs. ``Preparation`` caches what does not depend on the
configuration (alignment per GPS solution, inputs, measurements per schedule, rest floors) for
callers that run many configurations on one recording.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from fusion.config import FilterConfig
from fusion.errors import ProcessingError
from fusion.gnss.track import GpsTrack
from fusion.nav.measurements import Measurements, build_measurements, outage_windows
from fusion.nav.models.rest_floors import apply_rest_floors, rest_noise_floors
from fusion.nav.models.settings import TURN_ON_BIAS_PRIORS
from fusion.results import Alignment, Preprocessed

FloatArray = npt.NDArray[np.float64]

__all__ = ["FilterInputs", "Preparation", "prepare", "initial_state", "interval_means",
           "initial_covariance", "lkf_qc", "effective_config", "sample_intervals", "bias_prior",
           "sensor_class"]


@dataclass(frozen=True)
class FilterInputs:
    """Everything the filter engine (``fusion.nav.engine.run_filter``) runs on."""

    cfg: FilterConfig  # as given
    run_cfg: FilterConfig  # as run: the augmented settings raised to the rest floors
    floors: dict[str, Any]  # {"floors", "basis", "raised"} or {}
    track: GpsTrack
    align: Alignment
    t_gps_s: FloatArray
    dt_s: FloatArray
    f_b_m_s2: FloatArray  # (n, 2) as integrated (interval means when configured)
    omega_z_rad_s: FloatArray  # (n,)
    outages_t_gps_s: list[tuple[float, float]]
    meas: Measurements
    P0_diag: FloatArray  # noqa: N815 (the filter's symbol)
    qc_diag: FloatArray
    R_diag: FloatArray  # noqa: N815
    #: the recording as prepared: cut to ``window_gps_sow`` when configured (``window_cut``);
    #: everything downstream (reference, metrics, series) works on it
    pre: Preprocessed | None = None
    #: what the stage changed and why (the window, the non-holonomic constraint off on foot)
    notes: tuple[str, ...] = ()

    @property
    def start_idx(self) -> int:
        return self.align.start_idx

    def args(self) -> tuple[Any, ...]:
        """Positional arguments of ``run_lkf`` / ``run_filter``: (nav0, i0, f_b, omega, dt, P0,
        qc, idx, shift, z, R)."""
        return (self.align.nav0, self.align.start_idx, self.f_b_m_s2, self.omega_z_rad_s,
                self.dt_s, self.P0_diag, self.qc_diag, self.meas.idx, self.meas.shift,
                self.meas.z, self.R_diag)

    def augmented_args(self) -> tuple[Any, ...]:
        """Positional arguments of ``run_augmented`` before its settings (no qc: the
        augmented model builds its own Q from the sensor noise)."""
        a = self.args()
        return a[:6] + a[7:]


def sample_intervals(t_gps_s: FloatArray) -> FloatArray:
    """dt of each IMU sample to the next (the last repeats the one before)."""
    n = t_gps_s.size
    dt = np.empty(n)
    dt[:-1] = np.diff(t_gps_s)
    dt[-1] = dt[-2] if n > 1 else 0.0
    return dt


class Preparation:
    """The preparation stage of one recording, caching what does not depend on the
    configuration. ``inputs(cfg)`` is the stage; ``prepare`` is it without reuse."""

    def __init__(self, pre: Preprocessed) -> None:
        self.pre = pre
        self.t_gps_s = pre.t_gps_s
        self.dt_s = sample_intervals(pre.t_gps_s)
        f_b = np.ascontiguousarray(pre.imu.f_b_m_s2[:, :2])
        omega = np.ascontiguousarray(pre.imu.omega_z_nav_rad_s)
        self._raw = (f_b, omega)
        self._means: tuple[FloatArray, FloatArray] | None = None
        self._align: dict[str, Alignment] = {}
        self._meas: dict[tuple[Any, ...], Measurements] = {}
        self._floors: dict[float | None, dict[str, Any]] = {}
        self.measurement_builds = 0  # how often measurement arrays were built (cache tests)
        # window cuts (window_gps_sow): one Preparation per window; their rest floors come from
        # the whole recording's rest phase (``_floors_pre``)
        self._windows: dict[tuple[float, float], Preparation] = {}
        self._floors_pre = pre
        self._window_notes: tuple[str, ...] = ()
        self._window: tuple[float, float] | None = None

    def track(self, gps_solution: str) -> GpsTrack:
        if gps_solution not in self.pre.tracks:
            raise ProcessingError(
                f"the recording has no {gps_solution} solution (it has: "
                f"{', '.join(sorted(self.pre.tracks))})")
        return self.pre.tracks[gps_solution]

    def alignment(self, gps_solution: str) -> Alignment:
        if gps_solution not in self._align:
            self._align[gps_solution] = initial_state(self.pre, self.track(gps_solution))
        return self._align[gps_solution]

    def imu_inputs(self, interval_mean: bool) -> tuple[FloatArray, FloatArray]:
        """(f_b (n,2), omega_z (n,)) as the strapdown integrates them."""
        if not interval_mean:
            return self._raw
        if self._means is None:
            self._means = interval_means(*self._raw)
        return self._means

    @staticmethod
    def measurement_key(cfg: FilterConfig,
                        extra_outages: Sequence[tuple[float, float]] = ()) -> tuple[Any, ...]:
        return (cfg.gps_solution, tuple(sorted(cfg.update.to_dict().items())), cfg.observations,
                cfg.outages_gps_sow,
                cfg.velocity_method if "velocity" in cfg.observations else None,
                cfg.use_reported_sd, tuple(extra_outages))

    def outages(self, cfg: FilterConfig, extra_outages: Sequence[tuple[float, float]] = ()
                ) -> list[tuple[float, float]]:
        return outage_windows(float(self.t_gps_s[0]), cfg) + list(extra_outages)

    def measurements(self, cfg: FilterConfig,
                     extra_outages: Sequence[tuple[float, float]] = ()) -> Measurements:
        key = self.measurement_key(cfg, extra_outages)
        if key not in self._meas:
            self.measurement_builds += 1
            i0 = self.alignment(cfg.gps_solution).start_idx
            self._meas[key] = build_measurements(self.t_gps_s, self.track(cfg.gps_solution), cfg,
                                                 i0, self.outages(cfg, extra_outages))
        return self._meas[key]

    def effective(self, cfg: FilterConfig) -> tuple[FilterConfig, dict[str, Any]]:
        """``effective_config`` with the rest-phase floors computed once per recording (and
        the bias states' prior widened without a rest phase, ``bias_prior``)."""
        cfg, _ = platform_config(self.pre, cfg)
        if cfg.model != "augmented" or not cfg.augmented.noise_floor_from_rest:
            return bias_prior(self.pre, cfg), {}
        tau = _attitude_tau_s(self.pre)
        if tau not in self._floors:
            self._floors[tau] = _rest_floors(self._floors_pre, tau)
        fl = self._floors[tau]
        st, raised = apply_rest_floors(cfg.augmented, fl["floors"])
        return (bias_prior(self.pre, dataclasses.replace(cfg, augmented=st)),
                {**fl, "raised": raised})

    def inputs(self, cfg: FilterConfig,
               extra_outages: Sequence[tuple[float, float]] = ()) -> FilterInputs:
        """The stage: everything the filter runs on for this configuration."""
        if cfg.window_gps_sow is not None and self._window != cfg.window_gps_sow:
            return self.windowed(cfg).inputs(cfg, extra_outages)
        tr = self.track(cfg.gps_solution)
        align = self.alignment(cfg.gps_solution)
        f_b, omega = self.imu_inputs(bool(cfg.interval_mean_inputs))
        meas = self.measurements(cfg, extra_outages)
        run_cfg, floors = self.effective(cfg)
        return FilterInputs(
            cfg=cfg, run_cfg=run_cfg, floors=floors, track=tr, align=align,
            t_gps_s=self.t_gps_s, dt_s=self.dt_s, f_b_m_s2=f_b, omega_z_rad_s=omega,
            outages_t_gps_s=self.outages(cfg, extra_outages), meas=meas,
            P0_diag=initial_covariance(cfg, align), qc_diag=lkf_qc(cfg), R_diag=meas.R(cfg),
            pre=self.pre, notes=self._window_notes + tuple(
                n for n in [platform_config(self.pre, cfg)[1]] if n))

    def windowed(self, cfg: FilterConfig) -> Preparation:
        """The stage on the recording cut to ``cfg.window_gps_sow`` (cached per window)."""
        assert cfg.window_gps_sow is not None
        key = cfg.window_gps_sow
        if key not in self._windows:
            cut, note = window_cut(self.pre, key)
            sub = Preparation(cut)
            sub._floors_pre, sub._window, sub._window_notes = self._floors_pre, key, (note,)
            self._windows[key] = sub
        return self._windows[key]


def prepare(pre: Preprocessed, cfg: FilterConfig,
            extra_outages: Sequence[tuple[float, float]] = ()) -> FilterInputs:
    """The preparation stage for one configuration (``Preparation(pre).inputs(cfg)``)."""
    return Preparation(pre).inputs(cfg, extra_outages)


def _attitude_tau_s(pre: Preprocessed) -> float | None:
    pc = pre.imu.report.get("pitch_compensation")
    return (float(pc["tau_s"]) if isinstance(pc, dict) and pc.get("method") == "attitude"
            else None)


def _rest_floors(pre: Preprocessed, tau: float | None) -> dict[str, Any]:
    return rest_noise_floors(pre.imu.f_b_m_s2, np.radians(pre.imu.omega_b_deg_s), pre.t_gps_s,
                             pre.imu.rest.start_idx, pre.imu.rest.end_idx, tau)


def sensor_class(pre: Preprocessed) -> str:
    """The IMU's class for ``TURN_ON_BIAS_PRIORS``: 'imu_log' (a MEMS IMU's log) or 'daq'."""
    return "imu_log" if pre.run.extra.get("kind") == "imu_log" else "daq"


def bias_prior(pre: Preprocessed, cfg: FilterConfig) -> FilterConfig:
    """The bias states' prior: after a rest phase the settings' steady-state sigma (the rest
    phase measured the turn-on biases); without one, widened to the sensor class's turn-on
    sigma (``TURN_ON_BIAS_PRIORS``) unless the configuration already gives a wider
    ``acc_bias_p0_m_s2`` / ``gyro_bias_p0_rad_s``. The paper's LKF has no bias states: its
    configuration is returned unchanged (the solution warns that the biases are unestimated).
    """
    if cfg.model != "augmented" or bool(getattr(pre.imu.rest, "found", True)):
        return cfg
    acc, gyro = TURN_ON_BIAS_PRIORS[sensor_class(pre)]
    st = cfg.augmented
    st = dataclasses.replace(st, acc_bias_p0_m_s2=max(st.acc_bias_p0_m_s2, acc),
                             gyro_bias_p0_rad_s=max(st.gyro_bias_p0_rad_s, gyro))
    return dataclasses.replace(cfg, augmented=st)


def _circmean(a: FloatArray) -> float:
    return float(np.arctan2(np.nanmean(np.sin(a)), np.nanmean(np.cos(a))))


def _effective_n(n: int, interval_s: float, corr_s: float = 30.0) -> float:
    """Independent samples in n epochs of errors correlated over ~corr_s (GPS multipath)."""
    return max(1.0, n * interval_s / corr_s)


#: a course from one antenna aligns the heading only above this speed (m/s): below it the
#: course is noise (walking speed, 1.4 m/s, still aligns)
ALIGN_MIN_SPEED_M_S = 1.0
#: source prefixes of ``Alignment.source``: at rest (GPS mean at the end of the rest phase)
#: or in motion (one epoch's position, velocity and heading)
ALIGNED_AT_REST = "rest phase"
ALIGNED_IN_MOTION = "in motion"


def _track_velocities(tr: GpsTrack) -> FloatArray:
    """(m, 2) the track's velocity where finite, else central differences of its positions."""
    t = tr.t_gps_s
    v = np.zeros((t.size, 2))
    if t.size >= 2:
        with np.errstate(invalid="ignore"):
            v = np.column_stack([np.gradient(tr.p_ned_m[:, 0], t),
                                 np.gradient(tr.p_ned_m[:, 1], t)])
    if tr.v_ned_m_s is not None:
        good = np.all(np.isfinite(tr.v_ned_m_s[:, :2]), axis=1)
        v[good] = tr.v_ned_m_s[good, :2]
    return np.where(np.isfinite(v), v, 0.0)


def _epoch_velocity(tr: GpsTrack, k: int) -> FloatArray:
    """The track's velocity at epoch k, else central differences of its positions."""
    if tr.v_ned_m_s is not None and np.all(np.isfinite(tr.v_ned_m_s[k, :2])):
        return np.asarray(tr.v_ned_m_s[k, :2], np.float64)
    lo, hi = max(k - 1, 0), min(k + 1, tr.t_gps_s.size - 1)
    if hi == lo or not np.all(np.isfinite(tr.p_ned_m[[lo, hi], :2])):
        return np.zeros(2)
    return (tr.p_ned_m[hi, :2] - tr.p_ned_m[lo, :2]) / (tr.t_gps_s[hi] - tr.t_gps_s[lo])


def initial_state(pre: Preprocessed, tr: GpsTrack) -> Alignment:
    """Align from GPS: at the end of the rest phase, or in motion when there is none.

    At rest: the mean of the last minute of rest epochs at the best quality available
    (position and baseline heading); its uncertainty (from the reported sd, allowing for
    time-correlated GPS errors) enters P0 so that a poor alignment (a pseudorange baseline
    heading) is not trusted as if it were exact.

    In motion (no rest phase, or no heading at rest, as with one antenna): the first GPS epoch
    after the rest phase (or from the start) with a heading; from one antenna the heading is
    the course, used only once the speed exceeds ``ALIGN_MIN_SPEED_M_S``. Position, velocity
    and heading come from that epoch (the velocity from the track, else from the positions
    either side), each with its sigma; roll and pitch are the attitude filter's
    (``fusion.sensors.attitude``) or the levelling's, and the turn-on biases are left to the
    filter's bias states (``bias_prior``).
    """
    rest = pre.imu.rest
    found = bool(getattr(rest, "found", True))
    i0 = rest.end_idx
    t_end = pre.t_gps_s[i0]
    t_begin = pre.t_gps_s[rest.start_idx]
    ok = np.isfinite(tr.p_ned_m[:, 0])
    at_rest = ok & (tr.t_gps_s >= t_begin) & (tr.t_gps_s <= t_end) & found
    step = float(np.median(np.diff(tr.t_gps_s))) if tr.t_gps_s.size > 1 else 1.0
    if np.any(at_rest):
        best_q = tr.q[at_rest].min()
        sel = at_rest & (tr.q == best_q)
        sel &= tr.t_gps_s >= max(t_end - 60.0, tr.t_gps_s[sel].min())
        psi_ok = sel & np.isfinite(tr.psi_rad)
        if np.any(psi_ok):
            p = np.mean(tr.p_ned_m[sel, :2], axis=0)
            n_eff = _effective_n(int(np.count_nonzero(sel)), step)
            sd_p = float(np.sqrt(np.nanmean(tr.sd_n_m[sel] ** 2 + tr.sd_e_m[sel] ** 2) / 2
                                 / n_eff))
            sd_psi = float(np.sqrt(np.nanmean(tr.sd_psi_rad[psi_ok] ** 2) / n_eff))
            nav0 = np.array([p[0], p[1], 0.0, 0.0, _circmean(tr.psi_rad[psi_ok])])
            return Alignment(nav0, i0, np.array([sd_p, sd_p, 0.0, 0.0, sd_psi]),
                             f"{ALIGNED_AT_REST}, {int(np.count_nonzero(sel))} epochs of "
                             f"Q={best_q}")
    # no rest phase, no GPS at rest or no baseline heading there: align in motion
    course = tr.ant2_ned_m is None  # one antenna: the heading is the course over ground
    speed = np.full(tr.t_gps_s.size, np.inf)
    if course:
        speed = np.where(ok, np.hypot(*_track_velocities(tr).T), 0.0)
    after = ok & np.isfinite(tr.psi_rad) & (tr.t_gps_s >= t_end) & (speed >= ALIGN_MIN_SPEED_M_S)
    after &= tr.t_gps_s >= pre.t_gps_s[0]
    if not np.any(after):
        where = "after the rest phase" if found else "in the recording"
        raise ProcessingError(f"no GPS epoch with a heading {where}"
                              + (f" at a speed above {ALIGN_MIN_SPEED_M_S:g} m/s" if course
                                 else "") + ": cannot align")
    k = int(np.argmax(after))
    i = int(np.searchsorted(pre.t_gps_s, tr.t_gps_s[k]))
    v = _epoch_velocity(tr, k)
    dt = pre.t_gps_s[i] - tr.t_gps_s[k]
    p = tr.p_ned_m[k, :2] + v * dt
    sd_p = float(np.hypot(tr.sd_n_m[k], tr.sd_e_m[k]) / np.sqrt(2))
    sd_v = 2.0 * sd_p / step
    sd_psi = float(tr.sd_psi_rad[k]) if np.isfinite(tr.sd_psi_rad[k]) else 0.1
    what = "course" if course else "baseline heading"
    why = "after the rest phase" if found else "no rest phase"
    return Alignment(np.array([p[0], p[1], v[0], v[1], tr.psi_rad[k]]), i,
                     np.array([sd_p, sd_p, sd_v, sd_v, sd_psi]),
                     f"{ALIGNED_IN_MOTION} ({why}): GPS position, velocity and {what} at "
                     f"{float(np.hypot(*v)):.1f} m/s")


def interval_means(f_b: FloatArray, omega: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Trapezoidal inputs: the value held over [k, k+1] is the mean of samples k and k+1.

    Holding sample k's rate over the interval delays the heading by half a sample in turns
    (20 ms at 25 Hz: about 0.3 deg RMS on the shared sample).
    """
    f2, w2 = f_b.copy(), omega.copy()
    if omega.size > 1:
        f2[:-1] = 0.5 * (f_b[:-1] + f_b[1:])
        w2[:-1] = 0.5 * (omega[:-1] + omega[1:])
    return f2, w2


def initial_covariance(cfg: FilterConfig, align: Alignment) -> FloatArray:
    """P0 diagonal (5,) of the nav error states: the configured sigmas, at least the
    alignment's own uncertainty when ``use_reported_sd``."""
    nz = cfg.noise
    return np.maximum(np.array([nz.p0_position_m, nz.p0_position_m, nz.p0_velocity_m_s,
                                nz.p0_velocity_m_s, nz.p0_heading_rad]),
                      np.nan_to_num(align.sd) if cfg.use_reported_sd else 0.0) ** 2


def lkf_qc(cfg: FilterConfig) -> FloatArray:
    """Continuous process noise diagonal (5,) of the paper's LKF (section V)."""
    nz = cfg.noise
    return np.array([nz.q_position_m, nz.q_position_m, nz.q_velocity_m_s,
                     nz.q_velocity_m_s, nz.q_heading_rad]) ** 2


def effective_config(pre: Preprocessed, cfg: FilterConfig
                     ) -> tuple[FilterConfig, dict[str, Any]]:
    """The configuration the filter runs with: the augmented settings raised to the floors
    from the recording's rest phase (``fusion.nav.models.rest_floors``) unless turned off.

    Returns it and {"floors", "basis", "raised"} ({} when nothing applies).
    """
    return Preparation(pre).effective(cfg)


# --------------------------------------------------------------------------- platform


def platform_config(pre: Preprocessed, cfg: FilterConfig) -> tuple[FilterConfig, str | None]:
    """The non-holonomic constraint holds for vehicles only: off for a pedestrian recording
    (``pre.report["platform"]``, given or detected by the IMU-log format), with a note."""
    plat = pre.report.get("platform")
    name = plat.get("platform") if isinstance(plat, dict) else None
    if name != "pedestrian" or cfg.model != "augmented" or not cfg.augmented.nhc:
        return cfg, None
    how = plat.get("source", "given") if isinstance(plat, dict) else "given"
    note = (f"non-holonomic constraint off: the platform is a pedestrian ({how}); a person "
            "walking or a hand-held device moves sideways, zero-velocity updates stay on")
    return dataclasses.replace(cfg, augmented=dataclasses.replace(cfg.augmented, nhc=False)), note


# --------------------------------------------------------------------------- window


def window_t_gps_s(pre: Preprocessed, window_gps_sow: tuple[float, float]) -> tuple[float, float]:
    """``window_gps_sow`` (seconds of the recording's first GPS week, like outages_gps_sow)
    as t_gps_s; a window before the start is taken in the next week."""
    from fusion.timing.timebase import t_gps_s_to_week_sow, week_sow_to_t_gps_s

    t0 = float(pre.t_gps_s[0])
    week0, _ = t_gps_s_to_week_sow(t0)
    a = float(week_sow_to_t_gps_s(week0, window_gps_sow[0]))
    b = float(week_sow_to_t_gps_s(week0, window_gps_sow[1]))
    if b < t0:  # the run crossed into the next week
        a, b = a + 604800.0, b + 604800.0
    return a, b


def _cut_arrays(obj: Any, sel: npt.NDArray[np.int64], n: int) -> dict[str, Any]:
    """Fields of a dataclass whose arrays run along the n samples/epochs, indexed by sel."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        if isinstance(v, np.ndarray) and v.ndim >= 1 and v.shape[0] == n:
            out[f.name] = v[sel]
    return out


def window_cut(pre: Preprocessed, window_gps_sow: tuple[float, float]
               ) -> tuple[Preprocessed, str]:
    """The recording limited to a GPS-time window: IMU samples, GPS tracks and series inside
    [start, end]; the calibration (turn-on biases from the whole recording's rest phase) is
    kept. The rest phase is kept where the window holds it (a start inside it shortens it);
    a window that starts after it has none (``found`` False: the alignment is in motion).
    ``ConfigError("window_gps_sow")`` when the window leaves no data.
    """
    from fusion.errors import ConfigError

    a, b = window_t_gps_s(pre, window_gps_sow)
    t = pre.t_gps_s
    keep = np.flatnonzero((t >= a) & (t <= b))
    t_a, t_b = float(t[0]), float(t[-1])
    from fusion.timing.timebase import t_gps_s_to_week_sow

    sow_a, sow_b = t_gps_s_to_week_sow(t_a)[1], t_gps_s_to_week_sow(t_b)[1]
    if keep.size < 2:
        raise ConfigError("window_gps_sow", f"[{window_gps_sow[0]:g}, {window_gps_sow[1]:g}] "
                          f"leaves no IMU data: the recording covers {sow_a:.1f}..{sow_b:.1f} "
                          "s of week")
    tracks = {}
    for kind, tr in pre.tracks.items():
        sel = np.flatnonzero((tr.t_gps_s >= a) & (tr.t_gps_s <= b))
        tracks[kind] = dataclasses.replace(tr, **_cut_arrays(tr, sel, tr.t_gps_s.size))
    if not any(np.any(np.isfinite(tr.p_ned_m[:, 0])) for tr in tracks.values()):
        raise ConfigError("window_gps_sow", f"[{window_gps_sow[0]:g}, {window_gps_sow[1]:g}] "
                          "leaves no GPS epoch to align and update with")
    i_a, n_new = int(keep[0]), int(keep.size)
    rest = pre.imu.rest
    start = min(max(rest.start_idx - i_a, 0), n_new - 1)
    end = min(max(rest.end_idx - i_a, 0), n_new - 1)
    found = bool(getattr(rest, "found", True)) and end > start
    if not found:
        start = end = 0
    rest_kw: dict[str, Any] = {"start_idx": start, "end_idx": end,
                               "duration_s": float(t[keep][end] - t[keep][start])}
    if hasattr(rest, "found"):
        rest_kw["found"] = found
        if not found and rest.end_idx > rest.start_idx:
            rest_kw["reason"] = "the window starts after the recording's rest phase"
    imu = dataclasses.replace(pre.imu, rest=dataclasses.replace(rest, **rest_kw),
                              **_cut_arrays(pre.imu, keep, t.size))
    series: dict[str, dict[str, FloatArray]] = {}
    for name, cols in pre.series.items():
        tt = cols.get("t_gps_s")
        if tt is None:
            series[name] = cols
            continue
        sel = np.flatnonzero((tt >= a) & (tt <= b))
        series[name] = {k: (v[sel] if isinstance(v, np.ndarray) and v.shape[:1] == tt.shape
                            else v) for k, v in cols.items()}
    wa, wb = float(t[keep][0]), float(t[keep][-1])
    note = (f"window_gps_sow [{window_gps_sow[0]:g}, {window_gps_sow[1]:g}]: processed "
            f"{wb - wa:.1f} s of the recording's {t_b - t_a:.1f} s ({n_new} IMU samples), "
            + ("with " + f"{rest_kw['duration_s']:.1f} s of its rest phase" if found else
               "starting after the rest phase (aligned in motion)")
            + "; the turn-on biases are those of the whole recording's rest phase")
    report = dict(pre.report)
    report["window"] = {"window_gps_sow": list(window_gps_sow), "start_t_gps_s": wa,
                        "end_t_gps_s": wb, "n_samples": n_new, "rest_in_window": found,
                        "note": note}
    return dataclasses.replace(pre, t_gps_s=t[keep], imu=imu, tracks=tracks, report=report,
                               series=series), note
