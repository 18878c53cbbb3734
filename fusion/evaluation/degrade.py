"""Degraded copies of a recording for evaluation (noisier GPS positions)."""

import dataclasses

import numpy as np
import numpy.typing as npt

from fusion.results import Preprocessed

FloatArray = npt.NDArray[np.float64]
G_M_S2 = 9.80665

# --------------------------------------------------------------------------- evaluation


def with_noisy_track(pre: Preprocessed, sigma_m: float, seed: int = 1,
                     kind: str = "carrier_phase") -> Preprocessed:
    """A copy of ``pre`` whose track positions carry white noise (sigma_m per axis, seeded).

    The velocity is left as it was (only the positions are degraded); the reported sd becomes
    at least sigma_m.
    """
    tr = pre.tracks[kind]
    rng = np.random.default_rng(seed)
    p = tr.p_ned_m.copy()
    p[:, :2] += rng.normal(0.0, sigma_m, (p.shape[0], 2))
    noisy = dataclasses.replace(tr, p_ned_m=p, sd_n_m=np.maximum(tr.sd_n_m, sigma_m),
                                sd_e_m=np.maximum(tr.sd_e_m, sigma_m))
    tracks = dict(pre.tracks)
    tracks[kind] = noisy
    report = dict(pre.report)
    report["degraded"] = {"track": kind, "position_noise_sigma_m": sigma_m, "seed": seed}
    return dataclasses.replace(pre, tracks=tracks, report=report)


