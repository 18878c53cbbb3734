"""Which GPS epochs update the filter: every N s, random intervals, or all (section V)."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from fusion.config import UpdateSchedule


def select_update_epochs(
    t_gps_s: npt.NDArray[np.float64], usable: npt.NDArray[np.bool_], schedule: UpdateSchedule
) -> npt.NDArray[np.bool_]:
    """Mask of the epochs used as updates.

    * every N s: the first usable epoch, then each usable epoch at least N s after the last
      one used (1 s and 4 s in the paper);
    * random (the paper's "randomly (sigma = 4 s)"): intervals |N(0, sigma^2)| (half-normal,
      mean 0.8 sigma), rounded up to the epoch grid and at least one epoch, seeded so a
      configuration always gives the same updates;
    * all epochs: every usable epoch (for solutions faster than 1 Hz).
    """
    sel = np.zeros(t_gps_s.size, dtype=bool)
    idx = np.flatnonzero(usable)
    if idx.size == 0:
        return sel
    if schedule.all_epochs:
        sel[idx] = True
        return sel
    t = t_gps_s[idx]
    step = float(np.median(np.diff(t))) if t.size > 1 else 1.0
    eps = 1e-3
    if schedule.random_sigma_s is not None:
        rng = np.random.default_rng(schedule.seed)
        target = t[0]
        k = 0
        while k < t.size:
            k = int(np.searchsorted(t, target - eps))
            if k >= t.size:
                break
            sel[idx[k]] = True
            gap = abs(float(rng.normal(0.0, schedule.random_sigma_s)))
            target = t[k] + max(step, float(np.ceil(gap / step - eps)) * step)
        return sel
    every = float(schedule.every_s or step)
    last = -np.inf
    for k in range(t.size):  # epochs are few (1 per second): a plain loop is fine
        if t[k] - last >= every - eps:
            sel[idx[k]] = True
            last = t[k]
    return sel
