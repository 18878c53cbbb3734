from __future__ import annotations

import numpy as np
import pytest

from fusion.evaluation.metrics import error_metrics, wrap_pi


def test_wrap_pi():
    np.testing.assert_allclose(wrap_pi([0.0, np.pi, -np.pi, 3 * np.pi / 2, 7.0]),
                               [0.0, -np.pi, -np.pi, -np.pi / 2, 7.0 - 2 * np.pi])


def test_error_metrics_closed_form():
    n = 1000
    t = np.arange(n) * 0.1
    ref = np.zeros((n, 4))
    fused = np.zeros((n, 5))
    fused[:, 0] = 3.0
    fused[:, 1] = 4.0  # 5 m everywhere
    fused[500:, 1] = 0.0
    fused[500:, 0] = 0.0
    fused[600, 0] = 10.0
    ins = fused.copy()
    mask = np.ones(n, bool)
    m = error_metrics(fused=fused, ins=ins, ref=ref, ref_psi=np.zeros(n), mask=mask,
                      t_gps_s=t, outages=[(10.0, 20.0)])
    expected_rms = np.sqrt((500 * 25 + 100) / n)
    assert m["horizontal_rms_m"] == pytest.approx(expected_rms)
    assert m["horizontal_max_m"] == 10.0
    assert m["outages"][0]["max_error_m"] == 5.0
    assert m["outages"][0]["end_error_m"] == 5.0
