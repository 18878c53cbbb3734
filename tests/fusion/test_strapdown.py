"""Closed-form and convergence tests of the 2-D mechanisation (eq. 3, Fig. 6)."""

from __future__ import annotations

import numpy as np
import pytest
from field_data import field_data_path
from scipy.integrate import solve_ivp

from fusion.nav.strapdown import body_acceleration, integrate, mechanise_step


def _circle_errors(dt_s: float, duration_s: float = 60.0) -> tuple[float, float]:
    """Constant-speed circle: f_y = v omega (centripetal), omega constant.

    Returns (max |radius error|, max |position error|) against the exact circle.
    """
    v, w = 7.0, 0.3
    n = int(round(duration_s / dt_s)) + 1
    f_b = np.zeros((n, 2))
    f_b[:, 1] = v * w
    omega = np.full(n, w)
    dt = np.full(n, dt_s)
    nav = integrate(np.array([0.0, 0.0, v, 0.0, 0.0]), f_b, omega, dt)
    t = np.arange(n) * dt_s
    radius = v / w
    # heading 0 (north), turning right: the centre is east of the start
    p_n_true = radius * np.sin(w * t)
    p_e_true = radius * (1.0 - np.cos(w * t))
    r_err = np.abs(np.hypot(nav[:, 0], nav[:, 1] - radius) - radius).max()
    p_err = np.hypot(nav[:, 0] - p_n_true, nav[:, 1] - p_e_true).max()
    # heading is integrated exactly for constant omega
    np.testing.assert_allclose(nav[:, 4], w * t, atol=1e-9)
    return float(r_err), float(p_err)


def test_constant_acceleration_straight_line_is_exact() -> None:
    rng = np.random.default_rng(1)
    n = 2000
    dt = 0.04 + 0.002 * rng.standard_normal(n)  # jittered sampling
    a_x, v0, psi0 = 0.8, 3.0, 0.7
    f_b = np.zeros((n, 2))
    f_b[:, 0] = a_x
    omega = np.zeros(n)
    nav0 = np.array([10.0, -5.0, v0 * np.cos(psi0), v0 * np.sin(psi0), psi0])
    nav = integrate(nav0, f_b, omega, dt)
    t = np.concatenate([[0.0], np.cumsum(dt[:-1])])
    s = v0 * t + 0.5 * a_x * t**2
    np.testing.assert_allclose(nav[:, 0], 10.0 + s * np.cos(psi0), atol=1e-9)
    np.testing.assert_allclose(nav[:, 1], -5.0 + s * np.sin(psi0), atol=1e-9)
    np.testing.assert_allclose(nav[:, 2], (v0 + a_x * t) * np.cos(psi0), atol=1e-9)
    np.testing.assert_allclose(nav[:, 3], (v0 + a_x * t) * np.sin(psi0), atol=1e-9)
    np.testing.assert_allclose(nav[:, 4], psi0, atol=0.0)


def test_start_rows_before_start_are_at_rest() -> None:
    n, start = 50, 20
    f_b = np.ones((n, 2))
    omega = np.full(n, 0.1)
    dt = np.full(n, 0.04)
    nav0 = np.array([1.0, 2.0, 0.0, 0.0, 0.3])
    nav = integrate(nav0, f_b, omega, dt, start=start)
    np.testing.assert_array_equal(nav[: start + 1], np.tile(nav0, (start + 1, 1)))
    assert np.all(nav[start + 1 :, 2] != 0.0)
    # the same as stepping by hand
    ref = nav0.copy()
    for k in range(start, n - 1):
        mechanise_step(ref, f_b[k, 0], f_b[k, 1], omega[k], dt[k])
    np.testing.assert_allclose(nav[-1], ref, atol=1e-12)


def test_circle_stays_on_circle_and_converges_at_second_order() -> None:
    r1, p1 = _circle_errors(0.04)
    r2, p2 = _circle_errors(0.02)
    r3, p3 = _circle_errors(0.01)
    # within integration error at 25 Hz over a minute (~3 turns)
    assert r1 < 0.02 and p1 < 0.05
    # second order: halving dt divides the error by ~4
    for coarse, fine in ((r1, r2), (r2, r3), (p1, p2), (p2, p3)):
        assert 3.6 < coarse / fine < 4.4


def _inputs(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    f_x = 0.6 * np.sin(0.3 * t) + 0.2
    f_y = 1.5 * np.cos(0.45 * t)
    w = 0.25 * np.cos(0.5 * t) + 0.05
    return f_x, f_y, w


def _body_frame_reference(t_end: float, y0: np.ndarray) -> np.ndarray:
    """Eq. (3) integrated in the body frame (v^b with the centripetal term), then rotated."""

    def rhs(t: float, y: np.ndarray) -> np.ndarray:
        f_x, f_y, w = _inputs(np.array([t]))
        v_b = y[2:4]
        a_b = body_acceleration(np.array([[f_x[0], f_y[0]]]), w, v_b[None, :])[0]
        c, s = np.cos(y[4]), np.sin(y[4])
        return np.array([c * v_b[0] - s * v_b[1], s * v_b[0] + c * v_b[1], a_b[0], a_b[1], w[0]])

    sol = solve_ivp(rhs, (0.0, t_end), y0, method="DOP853", rtol=1e-12, atol=1e-12)
    return sol.y[:, -1]


def test_equivalent_to_body_frame_eq3_integration() -> None:
    t_end = 40.0
    v_b0 = np.array([4.0, 0.5])
    psi0 = 0.4
    y_ref = _body_frame_reference(t_end, np.array([0.0, 0.0, v_b0[0], v_b0[1], psi0]))
    c, s = np.cos(y_ref[4]), np.sin(y_ref[4])
    v_n_ref = np.array([c * y_ref[2] - s * y_ref[3], s * y_ref[2] + c * y_ref[3]])
    c0, s0 = np.cos(psi0), np.sin(psi0)
    nav0 = np.array([0.0, 0.0, c0 * v_b0[0] - s0 * v_b0[1], s0 * v_b0[0] + c0 * v_b0[1], psi0])
    errs = []
    for dt_s in (0.04, 0.02):
        n = int(round(t_end / dt_s)) + 1
        t_mid = (np.arange(n) + 0.5) * dt_s  # inputs at mid-interval: 2nd-order quadrature
        f_x, f_y, w = _inputs(t_mid)
        nav = integrate(nav0, np.column_stack([f_x, f_y]), w, np.full(n, dt_s))
        e = np.concatenate([nav[-1, :2] - y_ref[:2], nav[-1, 2:4] - v_n_ref,
                            [nav[-1, 4] - y_ref[4]]])
        errs.append(np.abs(e))
    assert errs[0][:2].max() < 0.01 and errs[0][2:4].max() < 1e-3 and errs[0][4] < 1e-5
    # both converge to the same motion at second order
    ratio = errs[0][:4].max() / errs[1][:4].max()
    assert 3.5 < ratio < 4.5


def test_body_acceleration_removes_centripetal_part() -> None:
    # steady circle: constant body velocity, so eq. (3)'s a^b is zero
    v, w = 7.0, 0.3
    a_b = body_acceleration(np.array([[0.0, v * w]]), np.array([w]), np.array([[v, 0.0]]))
    np.testing.assert_allclose(a_b, 0.0, atol=1e-15)
    a_b = body_acceleration(np.array([[1.0, 2.0]]), np.array([0.5]), np.array([[3.0, -1.0]]))
    np.testing.assert_allclose(a_b, [[1.0 - 0.5, 2.0 - 1.5]])


def test_shape_errors_name_the_argument() -> None:
    with pytest.raises(ValueError, match="f_b_m_s2"):
        integrate(np.zeros(5), np.zeros((10, 3)), np.zeros(10), np.zeros(10))
    with pytest.raises(ValueError, match="dt_s"):
        integrate(np.zeros(5), np.zeros((10, 2)), np.zeros(10), np.zeros(9))


# ---------------------------------------------------------------------------------------------
# the shared simulated sample (skipped when FIELD_DATA_DIR holds none)
# ---------------------------------------------------------------------------------------------



@pytest.fixture
def sample_truth() -> np.ndarray:
    """truth.csv of the shared sample as (t_gps_s, p_n, p_e, v_n, v_e, psi_rad unwrapped)."""
    path = field_data_path("samples", "theresienwiese-1998", "truth.csv")
    a = np.genfromtxt(path, delimiter=",", names=True)
    t = a["gps_week"] * 604800.0 + a["gps_sow"]
    return np.column_stack([t, a["north_m"], a["east_m"], a["v_north_m_s"], a["v_east_m_s"],
                            np.unwrap(np.deg2rad(a["heading_deg"]))])


def test_mechanisation_reproduces_the_sample_truth(sample_truth: np.ndarray) -> None:
    t, nav_true = sample_truth[:, 0], sample_truth[:, 1:]
    dt = np.diff(t, append=t[-1] + 0.04)
    moving = np.hypot(nav_true[:, 2], nav_true[:, 3]) > 1.0
    # the contract's heading convention: psi = atan2(v_e, v_n) when driving forward
    d_psi = np.angle(np.exp(1j * (np.arctan2(nav_true[moving, 3], nav_true[moving, 2])
                                  - nav_true[moving, 4])))
    assert np.abs(d_psi).max() < 0.01
    # body specific force and yaw rate that produce the truth's velocity and heading steps
    omega = np.zeros(len(t))
    omega[:-1] = np.diff(nav_true[:, 4]) / dt[:-1]
    a_n = np.zeros((len(t), 2))
    a_n[:-1] = np.diff(nav_true[:, 2:4], axis=0) / dt[:-1, None]
    psi_mid = nav_true[:, 4] + 0.5 * omega * dt
    c, s = np.cos(psi_mid), np.sin(psi_mid)
    f_b = np.column_stack([c * a_n[:, 0] + s * a_n[:, 1], -s * a_n[:, 0] + c * a_n[:, 1]])
    assert 2.0 < np.abs(f_b[:, 1]).max() < 5.0  # centripetal ~ v^2 / r in the circuit's bends
    nav = integrate(nav_true[0], f_b, omega, dt)
    # 12 minutes, 18,000 steps: only the truth file's 0.1 mm rounding and its integration remain
    assert np.hypot(*(nav[:, :2] - nav_true[:, :2]).T).max() < 5e-3
    np.testing.assert_allclose(nav[:, 2:], nav_true[:, 2:], atol=1e-9)
