"""Sweep specifications: a grid or a seeded random set of configuration values.

A sweep document is a JSON object::

    {"base": {...configuration...},                      # optional, fusion.config document
     "grid": {"noise.q_position_m": [0.1, 1, 5], "update.every_s": [1, 4]}}
    {"base": {...},
     "random": {"noise.q_position_m": {"log_uniform": [0.01, 10]},
                "noise.r_position_m": {"uniform": [0.005, 0.05]},
                "observations": {"choice": [["position"], ["position", "heading"]]}},
     "n": 50, "seed": 1}

Keys of ``grid``/``random`` are dotted paths into the configuration document
(``noise.q_position_m``, ``update.every_s``, ``augmented.nhc_sigma_m_s``, ``model``, ...).
Setting one kind of update schedule (``update.every_s``, ``update.random_sigma_s``,
``update.all_epochs``) replaces the base's kind. Every combination is validated by
``fusion.config.parse_config``; errors are ``ConfigError`` whose key names the place in the sweep
document (``grid.noise.q_foo``, ``random.noise.q_position_m``, ``base.noise``, ``n``).
"""

from __future__ import annotations

import copy
import itertools
import math
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from fusion.config import NOISE_HELP, TOP_KEYS, FilterConfig, parse_config
from fusion.errors import ConfigError
from fusion.nav.models.settings import AugmentedSettings

__all__ = ["MAX_RUNS", "SweepSpace", "config_value", "expand", "parse_sweep", "set_dotted"]

#: the largest number of configurations one sweep may hold
MAX_RUNS = 500

SWEEP_KEYS = ("base", "grid", "random", "n", "seed", "max_runs")
UPDATE_KEYS = ("every_s", "random_sigma_s", "seed", "all_epochs")
UPDATE_KINDS = ("every_s", "random_sigma_s", "all_epochs")
AUGMENTED_KEYS = tuple(f.name for f in fields(AugmentedSettings))
DISTRIBUTIONS = ("log_uniform", "uniform", "int_uniform", "choice")


def check_key(key: Any, where: str) -> str:
    """A dotted configuration path, or ConfigError naming ``where.key``."""
    if not isinstance(key, str) or not key:
        raise ConfigError(where, f"keys must be non-empty strings, got {key!r}")
    name = f"{where}.{key}"
    parts = key.split(".")
    top = parts[0]
    if top not in TOP_KEYS:
        raise ConfigError(name, f"unknown configuration key {top!r} (allowed: "
                          f"{', '.join(sorted(TOP_KEYS))})")
    sub = {"noise": tuple(NOISE_HELP), "update": UPDATE_KEYS, "augmented": AUGMENTED_KEYS}
    if len(parts) == 1:
        return key
    if top not in sub or len(parts) != 2:
        raise ConfigError(name, f"{top!r} has no sub-key {'.'.join(parts[1:])!r}")
    if parts[1] not in sub[top]:
        raise ConfigError(name, f"unknown key {parts[1]!r} in {top!r} (allowed: "
                          f"{', '.join(sub[top])})")
    return key


def set_dotted(doc: dict[str, Any], key: str, value: Any) -> None:
    """Set ``doc[a][b] = value`` for ``key = "a.b"`` (in place; creates the section).

    An update kind replaces the other kinds of the base schedule (they are exclusive).
    """
    parts = key.split(".")
    if len(parts) == 1:
        doc[key] = copy.deepcopy(value)
        return
    top, sub = parts
    section = doc.get(top)
    section = dict(section) if isinstance(section, dict) else {}
    if top == "update" and sub in UPDATE_KINDS:
        for other in UPDATE_KINDS:
            if other != sub:
                section.pop(other, None)
        if sub != "random_sigma_s":
            section.pop("seed", None)
    section[sub] = copy.deepcopy(value)
    doc[top] = section


def config_value(cfg_doc: dict[str, Any], key: str) -> Any:
    """The value at a dotted path of a configuration dict (``FilterConfig.to_dict()``)."""
    cur: Any = cfg_doc
    for p in key.split("."):
        if not isinstance(cur, dict) or p not in cur:
            return None
        cur = cur[p]
    return cur


def _plain(v: Any) -> Any:
    """numpy scalars -> Python (JSON-safe, and accepted by parse_config)."""
    if isinstance(v, np.bool_):
        return bool(v)
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, np.floating):
        return float(v)
    return v


@dataclass(frozen=True)
class SweepSpace:
    """The expanded sweep: one entry per configuration, all validated."""

    base: dict[str, Any]
    kind: str  # "grid" | "random"
    params: tuple[str, ...]
    points: tuple[dict[str, Any], ...]  # the varied values of each configuration
    docs: tuple[dict[str, Any], ...]  # the configuration documents
    configs: tuple[FilterConfig, ...]
    seed: int | None = None

    def __len__(self) -> int:
        return len(self.configs)

    def rebase(self, base: FilterConfig | dict[str, Any]) -> SweepSpace:
        """The same varied values applied onto another base configuration."""
        doc = base.to_dict() if isinstance(base, FilterConfig) else base
        return expand(doc, self.kind, self.params, list(self.points), self.seed)

    def to_dict(self) -> dict[str, Any]:
        return {"base": copy.deepcopy(self.base), "kind": self.kind, "params": list(self.params),
                "n_runs": len(self.configs), "seed": self.seed}


def _random_values(key: str, spec: Any, n: int, rng: np.random.Generator) -> list[Any]:
    name = f"random.{key}"
    if not isinstance(spec, dict) or len(spec) != 1:
        raise ConfigError(name, "must be one of {\"log_uniform\": [lo, hi]}, {\"uniform\": "
                          "[lo, hi]}, {\"int_uniform\": [lo, hi]}, {\"choice\": [...]}")
    (dist, arg), = spec.items()
    if dist not in DISTRIBUTIONS:
        raise ConfigError(f"{name}.{dist}", f"unknown distribution (allowed: "
                          f"{', '.join(DISTRIBUTIONS)})")
    if dist == "choice":
        if not isinstance(arg, list) or not arg:
            raise ConfigError(f"{name}.choice", "must be a non-empty list")
        return [copy.deepcopy(arg[int(i)]) for i in rng.integers(0, len(arg), n)]
    ok = (isinstance(arg, list) and len(arg) == 2
          and all(isinstance(a, int | float) and not isinstance(a, bool) for a in arg)
          and all(math.isfinite(a) for a in arg) and arg[0] <= arg[1])
    if not ok:
        raise ConfigError(f"{name}.{dist}", f"must be [lo, hi] with lo <= hi, got {arg!r}")
    lo, hi = float(arg[0]), float(arg[1])
    if dist == "log_uniform":
        if lo <= 0.0:
            raise ConfigError(f"{name}.{dist}", f"needs lo > 0, got {lo:g}")
        return [float(x) for x in np.exp(rng.uniform(np.log(lo), np.log(hi), n))]
    if dist == "uniform":
        return [float(x) for x in rng.uniform(lo, hi, n)]
    return [int(x) for x in rng.integers(int(math.ceil(lo)), int(math.floor(hi)) + 1, n)]


def _int_field(doc: dict[str, Any], key: str, default: int, lo: int, hi: int) -> int:
    v = doc.get(key, default)
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        raise ConfigError(key, f"must be an integer in [{lo}, {hi}], got {v!r}")
    return v


def parse_sweep(doc: dict[str, Any], max_runs: int = MAX_RUNS) -> SweepSpace:
    """Validate and expand a sweep document (see the module docstring)."""
    if not isinstance(doc, dict):
        raise ConfigError("sweep", f"must be a JSON object, got {type(doc).__name__}")
    for k in doc:
        if k not in SWEEP_KEYS:
            raise ConfigError(k, f"unknown sweep key (allowed: {', '.join(SWEEP_KEYS)})")
    cap = _int_field(doc, "max_runs", max_runs, 1, max_runs)
    base = doc.get("base") or {}
    if not isinstance(base, dict):
        raise ConfigError("base", "must be a configuration object")
    try:
        parse_config(base)
    except ConfigError as exc:
        raise ConfigError(f"base.{exc.key}", exc.message) from exc
    kinds = [k for k in ("grid", "random") if k in doc]
    if len(kinds) != 1:
        raise ConfigError("sweep", "give exactly one of 'grid' and 'random'")
    kind = kinds[0]
    space = doc[kind]
    if not isinstance(space, dict) or not space:
        raise ConfigError(kind, "must be a non-empty object of dotted configuration keys")
    params = tuple(check_key(k, kind) for k in space)
    seed: int | None = None
    if kind == "grid":
        for k in ("n", "seed"):
            if k in doc:
                raise ConfigError(k, "only with 'random' (a grid runs every combination)")
        for k, vals in space.items():
            if not isinstance(vals, list) or not vals:
                raise ConfigError(f"grid.{k}", f"must be a non-empty list of values, got {vals!r}")
        total = math.prod(len(v) for v in space.values())
        if total > cap:
            raise ConfigError("grid", f"{total} combinations exceed the cap of {cap} runs")
        points = [dict(zip(params, combo, strict=True))
                  for combo in itertools.product(*space.values())]
    else:
        if "n" not in doc:
            raise ConfigError("n", "a random sweep needs the number of runs n")
        n = _int_field(doc, "n", 0, 1, cap)
        seed = _int_field(doc, "seed", 1, 0, 2**63 - 1)
        rng = np.random.default_rng(seed)
        cols = {k: _random_values(k, spec, n, rng) for k, spec in space.items()}
        points = [{k: cols[k][i] for k in params} for i in range(n)]
    return expand(base, kind, params, points, seed)


def expand(base: dict[str, Any], kind: str, params: tuple[str, ...],
           points: list[dict[str, Any]], seed: int | None = None) -> SweepSpace:
    """Apply each point's values onto ``base`` and validate every configuration."""
    docs, configs = [], []
    for p in points:
        d = copy.deepcopy(base)
        for k, v in p.items():
            set_dotted(d, k, _plain(v))
        try:
            cfg = parse_config(d)
        except ConfigError as exc:
            varied = exc.key if exc.key in p else next(
                (k for k in p if k.startswith(exc.key + ".") or exc.key.startswith(k)), None)
            where = f"{kind}.{varied}" if varied is not None else f"base.{exc.key}"
            raise ConfigError(where, f"{exc.message} (configuration {exc.key!r} with "
                              f"{p!r})") from exc
        docs.append(d)
        configs.append(cfg)
    return SweepSpace(base=copy.deepcopy(base), kind=kind, params=params,
                      points=tuple({k: _plain(v) for k, v in p.items()} for p in points),
                      docs=tuple(docs), configs=tuple(configs), seed=seed)
