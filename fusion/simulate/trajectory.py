"""The true 2-D trajectory: a closed circuit driven with a smooth speed profile.

Everything is analytic in time except the circuit's position along its arc length, which is
integrated once per lap with 3-point Gauss-Legendre on a 5 cm grid and read back by cubic
Hermite interpolation with the exact tangent (error far below a micrometre).

Frames (``fusion`` contract): n = local NED about the base, heading psi from north toward east;
the vehicle has no side slip, so its velocity is along its heading.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from fusion.errors import ConfigError
from fusion.simulate.params import SimParams

FloatArray = npt.NDArray[np.float64]

_GL3_NODES = np.array([0.5 - 0.5 * math.sqrt(0.6), 0.5, 0.5 + 0.5 * math.sqrt(0.6)])
_GL3_WEIGHTS = np.array([5.0, 8.0, 5.0]) / 18.0


def _smooth_step(x: FloatArray, width: float) -> FloatArray:
    """Raised-cosine step from 0 to 1 over [-width/2, width/2] (a unit step if width == 0)."""
    if width <= 0.0:
        return (x >= 0.0).astype(np.float64)
    u = np.clip(x / width + 0.5, 0.0, 1.0)
    return 0.5 * (1.0 - np.cos(np.pi * u))


def _smooth_step_derivative(x: FloatArray, width: float) -> FloatArray:
    if width <= 0.0:
        return np.zeros_like(x)
    u = x / width + 0.5
    inside = (u > 0.0) & (u < 1.0)
    return np.where(inside, 0.5 * np.pi / width * np.sin(np.pi * np.clip(u, 0.0, 1.0)), 0.0)


def _smooth_step_integral(x: FloatArray, width: float) -> FloatArray:
    """Integral of _smooth_step from -inf to x; equals max(x, 0) outside the ramp."""
    if width <= 0.0:
        return np.maximum(x, 0.0)
    xa = np.clip(x, -0.5 * width, 0.5 * width)
    inner = 0.5 * (xa + 0.5 * width) - width / (2.0 * np.pi) * np.sin(
        np.pi * (xa + 0.5 * width) / width
    )
    return np.where(x > 0.5 * width, x, inner)


@dataclass(frozen=True)
class Circuit:
    """Rounded rectangle, arc length s from the middle of the first l1 straight."""

    perimeter_m: float
    junction_s_m: FloatArray  # arc length of each curvature change within one lap
    dkappa_1_m: FloatArray  # curvature change at each junction
    transition_m: float
    psi0_rad: float
    turn_rad: float  # heading change per lap (+-2 pi)
    start_ne_m: FloatArray
    grid_s_m: FloatArray
    grid_ne_m: FloatArray  # (n, 2) position relative to the start along one lap
    lap_ne_m: FloatArray  # displacement after one lap (zero up to rounding, by symmetry)

    @classmethod
    def from_params(cls, p: SimParams) -> Circuit:
        kappa_arc = p.turn / p.radius_m
        arc = 0.5 * math.pi * p.radius_m
        pieces = [
            (0.5 * p.l1_m, 0.0),
            (arc, kappa_arc),
            (p.l2_m, 0.0),
            (arc, kappa_arc),
            (p.l1_m, 0.0),
            (arc, kappa_arc),
            (p.l2_m, 0.0),
            (arc, kappa_arc),
            (0.5 * p.l1_m, 0.0),
        ]
        pieces = [(length, k) for length, k in pieces if length > 0.0]
        junctions: list[float] = []
        dkappa: list[float] = []
        s = 0.0
        for (length, k), (_, k_next) in zip(pieces[:-1], pieces[1:], strict=True):
            s += length
            if k_next != k:
                junctions.append(s)
                dkappa.append(k_next - k)
        perimeter = sum(length for length, _ in pieces)
        c = cls(
            perimeter_m=perimeter,
            junction_s_m=np.array(junctions),
            dkappa_1_m=np.array(dkappa),
            transition_m=p.transition_m,
            psi0_rad=math.radians(p.psi0_deg),
            turn_rad=2.0 * math.pi * p.turn,
            start_ne_m=np.array([p.start_north_m, p.start_east_m]),
            grid_s_m=np.zeros(0),
            grid_ne_m=np.zeros((0, 2)),
            lap_ne_m=np.zeros(2),
        )
        n_cells = max(int(math.ceil(perimeter / 0.05)), 16)
        grid = np.linspace(0.0, perimeter, n_cells + 1)
        h = grid[1] - grid[0]
        nodes = grid[:-1, None] + h * _GL3_NODES[None, :]
        psi_nodes = c._psi_lap(nodes.ravel()).reshape(nodes.shape)
        dn = h * (np.cos(psi_nodes) @ _GL3_WEIGHTS)
        de = h * (np.sin(psi_nodes) @ _GL3_WEIGHTS)
        ne = np.zeros((n_cells + 1, 2))
        ne[1:, 0] = np.cumsum(dn)
        ne[1:, 1] = np.cumsum(de)
        object.__setattr__(c, "grid_s_m", grid)
        object.__setattr__(c, "grid_ne_m", ne)
        object.__setattr__(c, "lap_ne_m", ne[-1].copy())
        return c

    # --- within one lap, 0 <= s <= perimeter -------------------------------------------------
    def _psi_lap(self, s: FloatArray) -> FloatArray:
        x = s[..., None] - self.junction_s_m
        return self.psi0_rad + _smooth_step_integral(x, self.transition_m) @ self.dkappa_1_m

    def _kappa_lap(self, s: FloatArray) -> FloatArray:
        x = s[..., None] - self.junction_s_m
        return _smooth_step(x, self.transition_m) @ self.dkappa_1_m

    def _dkappa_ds_lap(self, s: FloatArray) -> FloatArray:
        x = s[..., None] - self.junction_s_m
        return _smooth_step_derivative(x, self.transition_m) @ self.dkappa_1_m

    def _ne_lap(self, s: FloatArray) -> FloatArray:
        grid = self.grid_s_m
        h = grid[1] - grid[0]
        i = np.clip(np.floor(s / h).astype(np.int64), 0, len(grid) - 2)
        t = ((s - grid[i]) / h)[:, None]
        p0 = self.grid_ne_m[i]
        p1 = self.grid_ne_m[i + 1]
        psi0 = self._psi_lap(grid[i])
        psi1 = self._psi_lap(grid[i + 1])
        d0 = np.stack([np.cos(psi0), np.sin(psi0)], axis=1)
        d1 = np.stack([np.cos(psi1), np.sin(psi1)], axis=1)
        t2 = t * t
        t3 = t2 * t
        return (
            (2 * t3 - 3 * t2 + 1) * p0
            + (t3 - 2 * t2 + t) * h * d0
            + (-2 * t3 + 3 * t2) * p1
            + (t3 - t2) * h * d1
        )

    # --- any s >= 0 (laps repeat) ------------------------------------------------------------
    def evaluate(self, s_m: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Position (n, 2), heading psi (unwrapped), curvature and d curvature / ds at s."""
        s = np.asarray(s_m, dtype=np.float64)
        lap = np.floor(s / self.perimeter_m)
        r = s - lap * self.perimeter_m
        ne = self.start_ne_m + lap[:, None] * self.lap_ne_m + self._ne_lap(r)
        psi = self._psi_lap(r) + lap * self.turn_rad
        return ne, psi, self._kappa_lap(r), self._dkappa_ds_lap(r)


@dataclass(frozen=True)
class Phase:
    """One piece of the speed profile: constant speed, or a raised-cosine change v_a -> v_b."""

    tau0_s: float
    duration_s: float
    v_a_m_s: float
    v_b_m_s: float
    s0_m: float
    # a gait on a constant-speed phase: + osc_amp (1 - cos(2 pi osc_hz t)), whole periods
    osc_amp_m_s: float = 0.0
    osc_hz: float = 0.0

    @property
    def end_s(self) -> float:
        return self.tau0_s + self.duration_s

    @property
    def distance_m(self) -> float:
        return (0.5 * (self.v_a_m_s + self.v_b_m_s) + self.osc_amp_m_s) * self.duration_s


@dataclass(frozen=True)
class SpeedProfile:
    phases: tuple[Phase, ...]
    motion_start_s: float
    motion_end_s: float
    duration_s: float
    distance_m: float

    @classmethod
    def from_params(cls, p: SimParams, perimeter_m: float) -> SpeedProfile:
        v = p.speed_m_s
        t_a = p.accel_time_s
        n_legs = p.stops + 1
        if p.duration_s is not None:
            drive_s = p.duration_s - p.rest0_s - p.rest1_s - p.stops * p.stop_s
            if drive_s < n_legs * 2.0 * t_a:
                raise ConfigError(
                    "duration_s",
                    f"{p.duration_s} s leaves {drive_s:.1f} s of driving after the rests and "
                    f"stops; {n_legs} legs need at least {n_legs * 2.0 * t_a:.1f} s",
                )
            cruise_s = drive_s / n_legs - 2.0 * t_a
        else:
            leg_m = p.laps * perimeter_m / n_legs
            cruise_s = (leg_m - v * t_a) / v
            if cruise_s < 0.0:
                raise ConfigError("laps", f"{p.laps} laps too short for {n_legs} legs at {v} m/s")
        phases: list[Phase] = []
        tau = 0.0
        s = 0.0

        def add(duration: float, v_a: float, v_b: float) -> None:
            nonlocal tau, s
            ph = Phase(tau, duration, v_a, v_b, s)
            phases.append(ph)
            tau += duration
            s += ph.distance_m

        def cruise(duration: float) -> None:
            """Constant speed, or the gait: whole steps (the step rate rounded to fit)."""
            nonlocal tau, s
            hz = 0.0
            if p.step_hz > 0.0 and p.step_speed_amp_m_s > 0.0 and duration > 0.0:
                hz = max(round(p.step_hz * duration), 1) / duration
            amp = p.step_speed_amp_m_s if hz > 0.0 else 0.0
            ph = Phase(tau, duration, v, v, s, amp, hz)
            phases.append(ph)
            tau += duration
            s += ph.distance_m

        if not p.start_at_speed:
            add(p.rest0_s, 0.0, 0.0)
        for leg in range(n_legs):
            if leg > 0:
                add(p.stop_s, 0.0, 0.0)
            if leg == 0 and p.start_at_speed:
                # already at speed: the start's acceleration time is driven at speed
                cruise(cruise_s + (t_a if p.duration_s is not None else 0.5 * t_a))
            else:
                add(t_a, 0.0, v)
                cruise(cruise_s)
            add(t_a, v, 0.0)
        motion_end = tau
        rest1 = p.rest1_s if p.duration_s is None else p.duration_s - tau
        add(max(rest1, 0.0), 0.0, 0.0)
        phases = [ph for ph in phases if ph.duration_s > 0.0]
        return cls(tuple(phases), 0.0 if p.start_at_speed else p.rest0_s, motion_end, tau, s)

    def evaluate(self, tau_s: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Arc length s, speed v, acceleration dv/dt and jerk at times tau (s since start)."""
        tau = np.asarray(tau_s, dtype=np.float64)
        starts = np.array([ph.tau0_s for ph in self.phases])
        idx = np.clip(np.searchsorted(starts, tau, side="right") - 1, 0, len(self.phases) - 1)
        s = np.empty_like(tau)
        v = np.empty_like(tau)
        a = np.empty_like(tau)
        j = np.empty_like(tau)
        for k, ph in enumerate(self.phases):
            m = idx == k
            if not np.any(m):
                continue
            dt = tau[m] - ph.tau0_s
            dv = ph.v_b_m_s - ph.v_a_m_s
            if dv == 0.0 and ph.osc_amp_m_s > 0.0:
                om = 2.0 * np.pi * ph.osc_hz
                A = ph.osc_amp_m_s
                s[m] = ph.s0_m + ph.v_a_m_s * dt + A * (dt - np.sin(om * dt) / om)
                v[m] = ph.v_a_m_s + A * (1.0 - np.cos(om * dt))
                a[m] = A * om * np.sin(om * dt)
                j[m] = A * om * om * np.cos(om * dt)
                continue
            if dv == 0.0:
                s[m] = ph.s0_m + ph.v_a_m_s * dt
                v[m] = ph.v_a_m_s
                a[m] = 0.0
                j[m] = 0.0
                continue
            T = ph.duration_s
            dt_in = np.clip(dt, 0.0, T)
            u = dt_in / T
            w = 2.0 * np.pi * u
            v[m] = ph.v_a_m_s + dv * (u - np.sin(w) / (2.0 * np.pi))
            a[m] = dv / T * (1.0 - np.cos(w))
            j[m] = dv / T**2 * 2.0 * np.pi * np.sin(w)
            s[m] = (
                ph.s0_m
                + ph.v_a_m_s * dt_in
                + dv * T * (0.5 * u * u + (np.cos(w) - 1.0) / (4.0 * np.pi**2))
                + ph.v_b_m_s * (dt - dt_in)
            )
        return s, v, a, j


@dataclass(frozen=True)
class Kinematics:
    """True 2-D state of the IMU (= antenna-baseline centre) at times tau_s."""

    tau_s: FloatArray
    p_ne_m: FloatArray  # (n, 2) north, east
    v_ne_m_s: FloatArray  # (n, 2)
    a_ne_m_s2: FloatArray  # (n, 2), including the centripetal part v^2 kappa
    psi_rad: FloatArray  # unwrapped heading
    omega_z_rad_s: FloatArray  # d psi / dt = v kappa
    speed_m_s: FloatArray
    s_m: FloatArray


@dataclass(frozen=True)
class Trajectory:
    circuit: Circuit
    profile: SpeedProfile

    @classmethod
    def from_params(cls, p: SimParams) -> Trajectory:
        circuit = Circuit.from_params(p)
        return cls(circuit, SpeedProfile.from_params(p, circuit.perimeter_m))

    def evaluate(self, tau_s: FloatArray) -> Kinematics:
        tau = np.asarray(tau_s, dtype=np.float64)
        s, v, a, _ = self.profile.evaluate(tau)
        ne, psi, kappa, _ = self.circuit.evaluate(s)
        c, sn = np.cos(psi), np.sin(psi)
        tangent = np.stack([c, sn], axis=1)
        normal = np.stack([-sn, c], axis=1)  # to the right of the heading
        v_ne = v[:, None] * tangent
        a_ne = a[:, None] * tangent + (v * v * kappa)[:, None] * normal
        return Kinematics(tau, ne, v_ne, a_ne, psi, v * kappa, v, s)
