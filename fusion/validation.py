"""Checks of configuration values at the boundary, shared by every settings parser."""

from __future__ import annotations

import math
from typing import Any

from fusion.errors import ConfigError


def config_number(key: str, v: Any, lo: float, hi: float, *, lo_open: bool = True) -> float:
    """A finite number in (lo, hi] (or [lo, hi] with ``lo_open=False``), else ConfigError(key)."""
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise ConfigError(key, f"must be a number, got {v!r}")
    x = float(v)
    if not math.isfinite(x):
        raise ConfigError(key, f"must be finite, got {v!r}")
    if (x <= lo if lo_open else x < lo) or x > hi:
        bracket = "(" if lo_open else "["
        raise ConfigError(key, f"must be in {bracket}{lo:g}, {hi:g}], got {x:g}")
    return x
