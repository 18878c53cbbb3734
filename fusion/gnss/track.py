"""DGPS processing of the rover antennas (paper section IV, Fig. 8, Fig. 9, eq. (6)).

- Local NED about the reference receiver ``base_llh`` (pymap3d, WGS84).
- Two antennas: the trajectory of the IMU is the midpoint of the two antennas, the heading the
  azimuth of the antenna 1 -> antenna 2 vector minus its azimuth in the body frame, and the
  measured baseline length against the nominal 1.40 m shows the solution's quality (Fig. 9).
- One antenna: heading from the direction of the velocity where the vehicle moves.
- Velocities: eq. (6) backward differences as the paper writes them (tagged at the later epoch,
  so they lag half an interval), central differences, and the derivative of a smoothing spline
  ("the time derivatives of the smoothly interpolated trajectory").

Solutions are duck-typed: anything with arrays ``t_gps_s, lat_deg, lon_deg, h_m, q, sd_n_m,
sd_e_m, sd_u_m`` (and optionally ``v_n_m_s, v_e_m_s, v_u_m_s``), as fusion.io.pos.PosSolution.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import pymap3d
from numpy.typing import ArrayLike, NDArray

from fusion.errors import ProcessingError

F64 = NDArray[np.float64]
VelocityMethod = Literal["spline", "central", "backward", "none"]

Q_FIX = 1
Q_FLOAT = 2
JOIN_TOLERANCE_S = 1e-3
TWO_PI = 2.0 * math.pi


def to_local_ned(
    lat_deg: ArrayLike, lon_deg: ArrayLike, h_m: ArrayLike, base_llh: Sequence[float]
) -> F64:
    """Geodetic WGS84 (deg, deg, ellipsoidal m) -> local NED about ``base_llh``, shape (n, 3)."""
    lat0, lon0, h0 = (float(x) for x in base_llh)
    n, e, d = pymap3d.geodetic2ned(
        np.asarray(lat_deg, dtype=np.float64),
        np.asarray(lon_deg, dtype=np.float64),
        np.asarray(h_m, dtype=np.float64),
        lat0,
        lon0,
        h0,
    )
    return np.column_stack([np.atleast_1d(n), np.atleast_1d(e), np.atleast_1d(d)])


# --- velocities -------------------------------------------------------------------------------


def _nominal_interval_s(t: F64) -> float:
    d = np.diff(t)
    d = d[d > 0]
    return float(np.median(d)) if d.size else float("nan")


def _segments(t: F64, max_gap_s: float | None) -> list[slice]:
    """Runs of epochs without a gap longer than ``max_gap_s`` (default 1.5 x nominal)."""
    if t.size == 0:
        return []
    gap = 1.5 * _nominal_interval_s(t) if max_gap_s is None else float(max_gap_s)
    if not math.isfinite(gap):
        return [slice(0, t.size)]
    cut = np.flatnonzero(np.diff(t) > gap) + 1
    bounds = np.concatenate([[0], cut, [t.size]])
    return [slice(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:], strict=True)]


def _as_2d(t: ArrayLike, p: ArrayLike) -> tuple[F64, F64]:
    tt = np.asarray(t, dtype=np.float64).ravel()
    pp = np.asarray(p, dtype=np.float64)
    if pp.ndim == 1:
        pp = pp[:, None]
    if pp.shape[0] != tt.size:
        raise ValueError(f"t has {tt.size} epochs but p has {pp.shape[0]} rows")
    if tt.size > 1 and np.any(np.diff(tt) <= 0):
        raise ValueError("t must increase strictly")
    return tt, pp


def velocity_backward_difference(
    t: ArrayLike, p: ArrayLike, *, max_gap_s: float | None = None
) -> F64:
    """eq. (6): v_k = (x_k - x_{k-1}) / (t_k - t_{k-1}), tagged at the later epoch t_k.

    This is the mean velocity over the interval, i.e. the velocity at its middle: tagged at t_k
    it lags half an interval (in a turn at 5 m/s on an 8 m radius, about 1.5 m/s of error at
    1 Hz). NaN at the first epoch of every segment.
    """
    tt, pp = _as_2d(t, p)
    v = np.full_like(pp, np.nan)
    for s in _segments(tt, max_gap_s):
        ts, ps = tt[s], pp[s]
        if ts.size >= 2:
            v[s][1:] = np.diff(ps, axis=0) / np.diff(ts)[:, None]
    return v


def velocity_central_difference(
    t: ArrayLike, p: ArrayLike, *, max_gap_s: float | None = None
) -> F64:
    """Second-order central difference at each epoch (non-uniform spacing allowed).

    v_k = (h1^2 (x_{k+1} - x_k) + h2^2 (x_k - x_{k-1})) / (h1 h2 (h1 + h2)) with
    h1 = t_k - t_{k-1}, h2 = t_{k+1} - t_k; NaN at the ends of every segment.
    """
    tt, pp = _as_2d(t, p)
    v = np.full_like(pp, np.nan)
    for s in _segments(tt, max_gap_s):
        ts, ps = tt[s], pp[s]
        if ts.size >= 3:
            h1 = (ts[1:-1] - ts[:-2])[:, None]
            h2 = (ts[2:] - ts[1:-1])[:, None]
            num = h1**2 * (ps[2:] - ps[1:-1]) + h2**2 * (ps[1:-1] - ps[:-2])
            v[s][1:-1] = num / (h1 * h2 * (h1 + h2))
    return v


def velocity_spline(
    t: ArrayLike,
    p: ArrayLike,
    *,
    smoothing: float | None = None,
    sd_m: ArrayLike | None = None,
    max_gap_s: float | None = None,
    min_points: int = 5,
    cv: Literal["reinsch", "bspline"] = "reinsch",
) -> F64:
    """Derivative of a cubic smoothing spline of each coordinate (scipy make_smoothing_spline).

    ``smoothing`` is the spline's lambda (None: chosen by cross-validation per segment and
    coordinate, see ``_cv_lambda``; ``cv="bspline"`` makes the same choice with scipy's fits,
    ``_cv_lambda_bspline``, the slower reference); ``sd_m`` (scalar or per epoch) weights the
    epochs by 1/sd^2.
    Segments are split at gaps (default 1.5 x the nominal interval); segments shorter than
    ``min_points`` get central differences.
    """
    from scipy.interpolate import make_smoothing_spline  # here: slow to import

    tt, pp = _as_2d(t, p)
    v = np.full_like(pp, np.nan)
    w_all = None
    if sd_m is not None:
        sd = np.broadcast_to(np.asarray(sd_m, dtype=np.float64), tt.shape)
        w_all = 1.0 / np.maximum(sd, 1e-6) ** 2
    choose = _cv_lambda if cv == "reinsch" else _cv_lambda_bspline
    for s in _segments(tt, max_gap_s):
        ts, ps = tt[s], pp[s]
        if ts.size < max(min_points, 5):
            v[s] = velocity_central_difference(ts, ps, max_gap_s=math.inf)
            continue
        w = None if w_all is None else w_all[s] / np.mean(w_all[s])
        x = ts - ts[0]  # well-conditioned abscissa
        for c in range(ps.shape[1]):
            lam = smoothing if smoothing is not None else choose(x, ps[:, c], w)
            spl = make_smoothing_spline(x, ps[:, c], w=w, lam=lam)
            v[s, c] = spl.derivative()(x)
    return v


_CV_CHUNK = 240
_CV_LAMBDAS = np.logspace(-4.0, 3.0, 8)


def _cv_lambda(x: F64, y: F64, w: F64 | None, folds: int = 3) -> float | None:
    """Smoothing lambda by k-fold cross-validation on a chunk of the segment.

    scipy's own GCV (``lam=None``) does O(n) Python work per trial lambda, seconds for a
    1-hour 1 Hz session. Here a chunk of ``_CV_CHUNK`` epochs from the middle of the segment
    leaves every ``folds``-th epoch out in turn, and the lambda of least held-out error on a
    log grid is used for the whole segment. The trial fits are the same cubic smoothing
    splines as scipy's ``make_smoothing_spline`` (sum w (y - f)^2 + lam int f''^2), solved in
    their Reinsch form (``_reinsch_fit``: one banded solve per lambda instead of a B-spline
    set-up); ``_cv_lambda_bspline`` is the same choice through scipy, kept as the reference.
    """
    n = x.size
    if n < 8 * folds:
        return None  # short segment: scipy's GCV on the whole of it is cheap
    xc, yc, wc = _cv_chunk(x, y, w)
    err = np.zeros(_CV_LAMBDAS.size)
    for train, test in _cv_folds(xc.size, folds):
        xt, yt, wt = xc[train], yc[train], wc[train]
        for k, lam in enumerate(_CV_LAMBDAS):
            g, gam = _reinsch_fit(xt, yt, wt, float(lam))
            f = _natural_cubic_eval(xt, g, gam, xc[test])
            err[k] += float(np.sum(wc[test] * (f - yc[test]) ** 2))
    return float(_CV_LAMBDAS[int(np.argmin(err))])


def _cv_lambda_bspline(x: F64, y: F64, w: F64 | None, folds: int = 3) -> float | None:
    """``_cv_lambda`` with scipy's ``make_smoothing_spline`` for every trial fit (reference).

    The same chunk, folds and grid; about 25x slower (24 scipy fits per coordinate).
    """
    if x.size < 8 * folds:
        return None
    from scipy.interpolate import make_smoothing_spline

    xc, yc, wc = _cv_chunk(x, y, w)
    err = np.zeros(_CV_LAMBDAS.size)
    for train, test in _cv_folds(xc.size, folds):
        for k, lam in enumerate(_CV_LAMBDAS):
            spl = make_smoothing_spline(xc[train], yc[train], w=wc[train], lam=float(lam))
            err[k] += float(np.sum(wc[test] * (spl(xc[test]) - yc[test]) ** 2))
    return float(_CV_LAMBDAS[int(np.argmin(err))])


def _cv_chunk(x: F64, y: F64, w: F64 | None) -> tuple[F64, F64, F64]:
    n = x.size
    a = 0 if n <= _CV_CHUNK else (n - _CV_CHUNK) // 2
    sl = slice(a, min(a + _CV_CHUNK, n))
    wc = np.ones(sl.stop - a) if w is None else w[sl]
    return x[sl] - x[a], y[sl], wc


def _cv_folds(n: int, folds: int) -> list[tuple[NDArray[np.bool_], NDArray[np.bool_]]]:
    out = []
    for f in range(folds):
        test = np.zeros(n, dtype=bool)
        test[f::folds] = True
        test[0] = test[-1] = False  # keep the ends: no extrapolation
        out.append((~test, test))
    return out


def _reinsch_fit(x: F64, y: F64, w: F64, lam: float) -> tuple[F64, F64]:
    """Cubic smoothing spline minimising sum w (y - f(x))^2 + lam int f''^2 (natural ends).

    Reinsch form (Green & Silverman, Nonparametric Regression and GLMs, sec. 2.3):
    (R + lam Q^T W^-1 Q) gamma = Q^T y, g = y - lam W^-1 Q gamma, with Q the n x (n-2)
    second-difference and R the (n-2) x (n-2) tridiagonal matrix of the knot spacings; the
    pentadiagonal system is one banded Cholesky solve. Returns the fitted values ``g`` at the
    knots and the second derivatives ``gamma`` there (zero at both ends).
    """
    from scipy.linalg import solveh_banded

    h = np.diff(x)
    ih = 1.0 / h
    a = ih[:-1]  # Q[j-1, j]
    b = -(ih[:-1] + ih[1:])  # Q[j, j]
    c = ih[1:]  # Q[j+1, j]
    d = 1.0 / w
    m = x.size - 2
    ab = np.zeros((3, m))
    ab[2] = (h[:-1] + h[1:]) / 3.0 + lam * (a * a * d[:-2] + b * b * d[1:-1] + c * c * d[2:])
    ab[1, 1:] = h[1:-1] / 6.0 + lam * (b[:-1] * a[1:] * d[1:-2] + c[:-1] * b[1:] * d[2:-1])
    ab[0, 2:] = lam * c[:-2] * a[2:] * d[2:-2]
    qty = a * y[:-2] + b * y[1:-1] + c * y[2:]
    gam_in = solveh_banded(ab, qty, check_finite=False)
    qg = np.zeros(x.size)
    qg[:-2] += a * gam_in
    qg[1:-1] += b * gam_in
    qg[2:] += c * gam_in
    gam = np.zeros(x.size)
    gam[1:-1] = gam_in
    return y - lam * d * qg, gam


def _natural_cubic_eval(x: F64, g: F64, gam: F64, t: F64) -> F64:
    """Value at ``t`` (inside [x0, x_end]) of the cubic spline with knot values ``g`` and
    second derivatives ``gam``."""
    i = np.clip(np.searchsorted(x, t, side="right") - 1, 0, x.size - 2)
    h = x[i + 1] - x[i]
    a = (x[i + 1] - t) / h
    bb = 1.0 - a
    curv = ((a**3 - a) * gam[i] + (bb**3 - bb) * gam[i + 1]) * h * h / 6.0
    return a * g[i] + bb * g[i + 1] + curv


def _velocity(method: VelocityMethod, t: F64, p: F64, sd_m: F64 | None) -> F64 | None:
    if method == "none":
        return None
    if method == "backward":
        return velocity_backward_difference(t, p)
    if method == "central":
        return velocity_central_difference(t, p)
    if method == "spline":
        return velocity_spline(t, p, sd_m=sd_m)
    raise ValueError(f"velocity method must be spline, central, backward or none, got {method!r}")


# --- tracks -----------------------------------------------------------------------------------


@dataclass(frozen=True)
class GpsTrack:
    """GPS reference of the IMU at the GPS epochs, in the run's local NED frame.

    ``p_ned_m`` is the antenna centre (two antennas) or the antenna; ``psi_rad`` the body
    heading in [0, 2 pi) (NaN where unknown); ``baseline_error_m`` the measured minus nominal
    antenna distance (Fig. 9); ``q`` the worse RTKLIB Q of the two antennas; ``sd_*`` standard
    deviations of the centre and of the heading; ``v_ned_m_s`` the velocity (or None).
    """

    t_gps_s: F64
    p_ned_m: F64
    psi_rad: F64
    ant1_ned_m: F64
    ant2_ned_m: F64 | None
    baseline_length_m: F64 | None
    baseline_error_m: F64 | None
    q: NDArray[np.int64]
    sd_n_m: F64
    sd_e_m: F64
    sd_psi_rad: F64
    fixed: NDArray[np.bool_]
    v_ned_m_s: F64 | None = None
    nominal_baseline_m: float | None = None
    velocity_method: str = "none"

    @property
    def n_epochs(self) -> int:
        return int(self.t_gps_s.size)

    def nominal_interval_s(self) -> float:
        return _nominal_interval_s(self.t_gps_s)

    def outages(self, factor: float = 1.5) -> list[list[float]]:
        """[last epoch before, first epoch after] of every gap > factor x nominal interval."""
        t = self.t_gps_s
        if t.size < 2:
            return []
        gap = factor * self.nominal_interval_s()
        i = np.flatnonzero(np.diff(t) > gap)
        return [[float(t[j]), float(t[j + 1])] for j in i]

    def to_dict(self) -> dict[str, Any]:
        t = self.t_gps_s
        out: dict[str, Any] = {
            "epochs": self.n_epochs,
            "start_t_gps_s": float(t[0]) if t.size else None,
            "end_t_gps_s": float(t[-1]) if t.size else None,
            "nominal_interval_s": self.nominal_interval_s() if t.size > 1 else None,
            "n_fixed": int(np.count_nonzero(self.q == Q_FIX)),
            "n_float": int(np.count_nonzero(self.q == Q_FLOAT)),
            "n_other": int(np.count_nonzero((self.q != Q_FIX) & (self.q != Q_FLOAT))),
            "q_counts": {str(int(k)): int(c) for k, c in zip(*np.unique(self.q, return_counts=True),
                                                              strict=True)},
            "outages": self.outages(),
            "two_antennas": self.ant2_ned_m is not None,
            "n_heading": int(np.count_nonzero(np.isfinite(self.psi_rad))),
            "velocity_method": self.velocity_method,
        }
        be = self.baseline_error_m
        if be is not None and be.size:
            out["nominal_baseline_m"] = self.nominal_baseline_m
            out["baseline_error_rms_m"] = float(np.sqrt(np.mean(be**2)))
            out["baseline_error_max_abs_m"] = float(np.max(np.abs(be)))
            fx = be[self.fixed]
            out["baseline_error_fixed_rms_m"] = float(np.sqrt(np.mean(fx**2))) if fx.size else None
            out["baseline_error_fixed_max_abs_m"] = float(np.max(np.abs(fx))) if fx.size else None
        return out


def _field(sol: Any, name: str, n: int, *, required: bool = True) -> F64 | None:
    val = getattr(sol, name, None)
    if val is None:
        if required:
            raise ProcessingError(f"GPS solution lacks the field {name!r}",
                                  file=getattr(sol, "source", None) or None)
        return None
    arr = np.asarray(val, dtype=np.float64).ravel()
    if arr.size != n:
        raise ProcessingError(f"GPS solution field {name!r} has {arr.size} values, expected {n}",
                              file=getattr(sol, "source", None) or None)
    return arr


def _read(sol: Any) -> dict[str, F64]:
    t = np.asarray(sol.t_gps_s, dtype=np.float64).ravel()
    n = t.size
    out = {"t": t}
    for name in ("lat_deg", "lon_deg", "h_m", "q", "sd_n_m", "sd_e_m", "sd_u_m"):
        f = _field(sol, name, n)
        assert f is not None
        out[name] = f
    order = np.argsort(t, kind="stable")
    return {k: v[order] for k, v in out.items()}


def _join(t1: F64, t2: F64, tol_s: float) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Indices of the epochs common to both (nearest within tol_s)."""
    j = np.clip(np.searchsorted(t2, t1), 1, max(t2.size - 1, 1))
    if t2.size == 1:
        j = np.zeros_like(j)
        best = j
    else:
        left = j - 1
        best = np.where(np.abs(t2[left] - t1) <= np.abs(t2[j] - t1), left, j)
    ok = np.abs(t2[best] - t1) <= tol_s
    i1 = np.flatnonzero(ok)
    i2 = best[ok]
    _, first = np.unique(i2, return_index=True)  # one partner each
    return i1[first], i2[first]


def two_antenna_track(
    sol1: Any,
    sol2: Any,
    base_llh: Sequence[float],
    baseline_m: float,
    azimuth_in_body_deg: float,
    *,
    velocity: VelocityMethod = "spline",
    join_tolerance_s: float = JOIN_TOLERANCE_S,
) -> GpsTrack:
    """Antenna centre, heading and baseline of two rover solutions on their common epochs.

    Heading: psi = azimuth(antenna 1 -> antenna 2 in NED) - ``azimuth_in_body_deg`` (the
    direction 1 -> 2 in the body frame: 0 = antenna 2 ahead of antenna 1, 90 = to the right),
    wrapped to [0, 2 pi). sd of the centre: the mean of two, sqrt(sd1^2 + sd2^2) / 2; sd of the
    heading: the two antennas' horizontal sd across the baseline over its nominal length.
    """
    a, b = _read(sol1), _read(sol2)
    i1, i2 = _join(a["t"], b["t"], join_tolerance_s)
    if i1.size == 0:
        raise ProcessingError("the two antenna solutions have no common epoch (within "
                              f"{join_tolerance_s * 1e3:.0f} ms)")
    t = a["t"][i1]
    p1 = to_local_ned(a["lat_deg"][i1], a["lon_deg"][i1], a["h_m"][i1], base_llh)
    p2 = to_local_ned(b["lat_deg"][i2], b["lon_deg"][i2], b["h_m"][i2], base_llh)
    centre = 0.5 * (p1 + p2)
    d = p2 - p1
    length = np.linalg.norm(d, axis=1)
    az = np.arctan2(d[:, 1], d[:, 0])
    psi = np.mod(az - math.radians(azimuth_in_body_deg), TWO_PI)
    q = np.maximum(a["q"][i1], b["q"][i2]).astype(np.int64)
    sdn1, sde1 = a["sd_n_m"][i1], a["sd_e_m"][i1]
    sdn2, sde2 = b["sd_n_m"][i2], b["sd_e_m"][i2]
    sd_n = np.sqrt(sdn1**2 + sdn2**2) / 2.0
    sd_e = np.sqrt(sde1**2 + sde2**2) / 2.0
    # error across the baseline (direction az + 90 deg) of each antenna
    s, c = np.sin(az), np.cos(az)
    var_perp = (sdn1**2 + sdn2**2) * s**2 + (sde1**2 + sde2**2) * c**2
    sd_psi = np.sqrt(var_perp) / float(baseline_m)
    sd_h = np.hypot(sd_n, sd_e)
    v = _velocity(velocity, t, centre, sd_h)
    return GpsTrack(
        t_gps_s=t,
        p_ned_m=centre,
        psi_rad=psi,
        ant1_ned_m=p1,
        ant2_ned_m=p2,
        baseline_length_m=length,
        baseline_error_m=length - float(baseline_m),
        q=q,
        sd_n_m=sd_n,
        sd_e_m=sd_e,
        sd_psi_rad=sd_psi,
        fixed=q == Q_FIX,
        v_ned_m_s=v,
        nominal_baseline_m=float(baseline_m),
        velocity_method=velocity,
    )


def single_antenna_track(
    sol: Any,
    base_llh: Sequence[float],
    min_speed_m_s: float = 1.0,
    *,
    velocity: VelocityMethod = "spline",
) -> GpsTrack:
    """One antenna: heading psi = atan2(v_e, v_n) where the speed exceeds ``min_speed_m_s``.

    The velocity is the solution's own (``v_n_m_s``, ``v_e_m_s``, ``v_u_m_s``) when it has
    them, else the derivative of the positions by ``velocity`` (spline by default). The heading
    sd is the position sd across the track over the distance of one interval, divided by
    sqrt(2) (a central difference), an approximation.
    """
    a = _read(sol)
    t = a["t"]
    n = t.size
    p = to_local_ned(a["lat_deg"], a["lon_deg"], a["h_m"], base_llh)
    order = np.argsort(np.asarray(sol.t_gps_s, dtype=np.float64).ravel(), kind="stable")
    vn = _field(sol, "v_n_m_s", n, required=False)
    ve = _field(sol, "v_e_m_s", n, required=False)
    vu = _field(sol, "v_u_m_s", n, required=False)
    sd_n, sd_e = a["sd_n_m"], a["sd_e_m"]
    if vn is not None and ve is not None:
        vd = -vu[order] if vu is not None else np.full(n, np.nan)
        v = np.column_stack([vn[order], ve[order], vd])
        method = "solution"
    else:
        if velocity == "none":
            raise ValueError("single_antenna_track needs a velocity for the heading")
        v_opt = _velocity(velocity, t, p, np.hypot(sd_n, sd_e))
        assert v_opt is not None
        v = v_opt
        method = velocity
    speed = np.hypot(v[:, 0], v[:, 1])
    moving = np.isfinite(speed) & (speed > float(min_speed_m_s))
    psi = np.full(n, np.nan)
    psi[moving] = np.mod(np.arctan2(v[moving, 1], v[moving, 0]), TWO_PI)
    dt = _nominal_interval_s(t) if n > 1 else 1.0
    sd_cross = np.hypot(sd_n, sd_e) / math.sqrt(2.0)
    sd_psi = np.full(n, np.nan)
    sd_psi[moving] = sd_cross[moving] / (math.sqrt(2.0) * dt * speed[moving])
    q = a["q"].astype(np.int64)
    return GpsTrack(
        t_gps_s=t,
        p_ned_m=p,
        psi_rad=psi,
        ant1_ned_m=p,
        ant2_ned_m=None,
        baseline_length_m=None,
        baseline_error_m=None,
        q=q,
        sd_n_m=sd_n,
        sd_e_m=sd_e,
        sd_psi_rad=sd_psi,
        fixed=q == Q_FIX,
        v_ned_m_s=v,
        nominal_baseline_m=None,
        velocity_method=method,
    )
