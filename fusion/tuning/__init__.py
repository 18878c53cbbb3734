"""Sweeps over filter configurations and likelihood autotuning.

``space`` parses a sweep (the grid of settings and its limits), ``evaluate`` runs many
configurations on one recording from the shared preparation stage (``PreparedRecording``), and
``autotune`` holds ``sweep`` and ``autotune``.
"""

from __future__ import annotations

from fusion.tuning.autotune import (
    DEFAULT_TUNE_PARAMS,
    MAX_RUNS,
    SweepResult,
    SweepRow,
    TuneResult,
    autotune,
    check_autotune,
    sweep,
)
from fusion.tuning.evaluate import METRICS, PreparedRecording, innovation_log_likelihood
from fusion.tuning.space import SweepSpace, parse_sweep

__all__ = [
    "DEFAULT_TUNE_PARAMS", "MAX_RUNS", "METRICS", "PreparedRecording", "SweepResult", "SweepRow",
    "SweepSpace", "TuneResult", "autotune", "check_autotune", "innovation_log_likelihood",
    "parse_sweep", "sweep",
]
