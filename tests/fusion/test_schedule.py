from __future__ import annotations

import numpy as np

from fusion.config import UpdateSchedule
from fusion.nav.schedule import select_update_epochs


def test_every_4_s_on_1_hz_epochs():
    t = np.arange(1000.0, 1100.0)
    sel = select_update_epochs(t, np.ones(t.size, bool), UpdateSchedule(every_s=4.0))
    assert np.all(np.diff(t[sel]) == 4.0)
    assert t[sel][0] == 1000.0


def test_every_n_skips_unusable_epochs_without_losing_the_rhythm():
    t = np.arange(0.0, 40.0)
    usable = np.ones(t.size, bool)
    usable[8:12] = False
    sel = select_update_epochs(t, usable, UpdateSchedule(every_s=4.0))
    assert not np.any(sel & ~usable)
    assert 12.0 in t[sel]


def test_random_schedule_is_seeded_with_the_requested_spread():
    t = np.arange(0.0, 20000.0)
    s1 = select_update_epochs(t, np.ones(t.size, bool),
                              UpdateSchedule(every_s=None, random_sigma_s=4.0, seed=1))
    s2 = select_update_epochs(t, np.ones(t.size, bool),
                              UpdateSchedule(every_s=None, random_sigma_s=4.0, seed=1))
    s3 = select_update_epochs(t, np.ones(t.size, bool),
                              UpdateSchedule(every_s=None, random_sigma_s=4.0, seed=2))
    assert np.array_equal(s1, s2) and not np.array_equal(s1, s3)
    gaps = np.diff(t[s1])
    assert gaps.min() >= 1.0
    # half-normal of sigma 4 s, rounded up to whole epochs (at least 1): mean ~ 3.7 s
    assert 3.3 < gaps.mean() < 4.1
    assert 2.0 < gaps.std() < 3.0
    assert gaps.max() < 4.0 * 5


def test_all_epochs():
    t = np.arange(0.0, 10.0, 0.25)
    usable = np.ones(t.size, bool)
    usable[3] = False
    sel = select_update_epochs(t, usable, UpdateSchedule(every_s=None, all_epochs=True))
    assert np.array_equal(sel, usable)
