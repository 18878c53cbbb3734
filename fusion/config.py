"""Filter configuration: validated at the boundary, with the paper's values as defaults.

A configuration is a JSON object. Every key is optional; unknown keys are refused by name.

    {
      "gps_solution": "carrier_phase" | "pseudorange",
      "update": {"every_s": 1} | {"random_sigma_s": 4, "seed": 1} | {"all_epochs": true},
      "observations": ["position"] | ["position", "velocity", "heading"] | any subset,
      "outages_gps_sow": [[start, end], ...],
      "window_gps_sow": [start, end] | null,   (process only this GPS-time window)
      "loop": "closed" | "open",
      "velocity_method": "central" | "spline" | "backward",
      "use_reported_sd": true,
      "smoother": false,
      "noise": {q_position_m, q_velocity_m_s, q_heading_rad,      (section V: Q0 "sigmas")
                r_position_m, r_velocity_m_s, r_heading_rad,      (R_k)
                p0_position_m, p0_velocity_m_s, p0_heading_rad}   (P0^-)
    }
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

from fusion.errors import ConfigError
from fusion.nav.models.settings import AugmentedSettings
from fusion.validation import config_number as _num

OBSERVATIONS = ("position", "velocity", "heading")
MODELS = ("paper_lkf", "augmented")
GPS_SOLUTIONS = ("carrier_phase", "pseudorange")
LOOPS = ("closed", "open")
VELOCITY_METHODS = ("central", "spline", "backward")
#: ranges the parser checks: update intervals (0, 3600] s, noise values (0, 1e4], GPS seconds
#: of week [0, 604800]
UPDATE_RANGE_S = (0.0, 3600.0)
NOISE_RANGE = (0.0, 1e4)
SOW_RANGE = (0.0, 604800.0)


@dataclass(frozen=True)
class NoiseConfig:
    # section V: Q0 = diag(5^2, 5^2, 2^2, 2^2, 0.01^2) taken as the continuous spectral density
    q_position_m: float = 5.0
    q_velocity_m_s: float = 2.0
    q_heading_rad: float = 0.01
    # R_k = diag(0.01^2, 0.01^2, 0.01^2, 0.01^2, 0.001^2)
    r_position_m: float = 0.01
    r_velocity_m_s: float = 0.01
    r_heading_rad: float = 0.001
    # P0^- = diag(0.01, 0.01, 0.0001, 0.0001, 0.00001)
    p0_position_m: float = 0.1
    p0_velocity_m_s: float = 0.01
    p0_heading_rad: float = math.sqrt(1e-5)


NOISE_HELP = {
    "q_position_m": "process noise of the position error states (paper: 5 m)",
    "q_velocity_m_s": "process noise of the velocity error states (paper: 2 m/s)",
    "q_heading_rad": "process noise of the heading error state (paper: 0.01 rad)",
    "r_position_m": "GPS position observation sigma (paper: 0.01 m)",
    "r_velocity_m_s": "GPS velocity observation sigma (paper: 0.01 m/s)",
    "r_heading_rad": "GPS baseline heading observation sigma (paper: 0.001 rad)",
    "p0_position_m": "initial position sigma (paper: P0 = 0.01 m^2)",
    "p0_velocity_m_s": "initial velocity sigma (paper: P0 = 0.0001 m^2/s^2)",
    "p0_heading_rad": "initial heading sigma (paper: P0 = 0.00001 rad^2)",
}


@dataclass(frozen=True)
class UpdateSchedule:
    every_s: float | None = 1.0
    random_sigma_s: float | None = None
    seed: int = 1
    all_epochs: bool = False

    def to_dict(self) -> dict[str, Any]:
        if self.all_epochs:
            return {"all_epochs": True}
        if self.random_sigma_s is not None:
            return {"random_sigma_s": self.random_sigma_s, "seed": self.seed}
        return {"every_s": self.every_s}


def _default_augmented() -> AugmentedSettings:
    return AugmentedSettings()


@dataclass(frozen=True)
class FilterConfig:
    model: str = "paper_lkf"
    gps_solution: str = "carrier_phase"
    update: UpdateSchedule = field(default_factory=UpdateSchedule)
    observations: tuple[str, ...] = ("position",)
    outages_gps_sow: tuple[tuple[float, float], ...] = ()
    #: process only this window of GPS seconds of week (fusion.preparation.window_cut)
    window_gps_sow: tuple[float, float] | None = None
    loop: str = "closed"
    velocity_method: str = "central"
    use_reported_sd: bool = True
    smoother: bool = False
    interval_mean_inputs: bool = True
    noise: NoiseConfig = field(default_factory=NoiseConfig)
    augmented: AugmentedSettings = field(default_factory=_default_augmented)

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {
            "model": self.model,
            "gps_solution": self.gps_solution,
            "update": self.update.to_dict(),
            "observations": list(self.observations),
            "outages_gps_sow": [list(o) for o in self.outages_gps_sow],
            "loop": self.loop,
            "velocity_method": self.velocity_method,
            "use_reported_sd": self.use_reported_sd,
            "smoother": self.smoother,
            "interval_mean_inputs": self.interval_mean_inputs,
            "noise": asdict(self.noise),
        }
        if self.window_gps_sow is not None:  # only when set: older solutions' configs unchanged
            d["window_gps_sow"] = list(self.window_gps_sow)
        if self.model == "augmented":  # its settings only where they apply
            d["augmented"] = self.augmented.to_dict()
        return d


TOP_KEYS = set(FilterConfig.__dataclass_fields__)


def _parse_update(doc: Any) -> UpdateSchedule:
    if not isinstance(doc, dict):
        raise ConfigError("update", f"must be an object, got {doc!r}")
    allowed = {"every_s", "random_sigma_s", "seed", "all_epochs"}
    for k in doc:
        if k not in allowed:
            raise ConfigError(f"update.{k}", f"unknown key (allowed: {', '.join(sorted(allowed))})")
    kinds = [k for k in ("every_s", "random_sigma_s", "all_epochs") if k in doc]
    if len(kinds) != 1:
        raise ConfigError("update", "give exactly one of every_s, random_sigma_s, all_epochs")
    if "every_s" in doc:
        if "seed" in doc:
            raise ConfigError("update.seed", "only with random_sigma_s")
        return UpdateSchedule(every_s=_num("update.every_s", doc["every_s"], *UPDATE_RANGE_S))
    if "random_sigma_s" in doc:
        seed = doc.get("seed", 1)
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ConfigError("update.seed", f"must be a non-negative integer, got {seed!r}")
        return UpdateSchedule(
            every_s=None,
            random_sigma_s=_num("update.random_sigma_s", doc["random_sigma_s"], *UPDATE_RANGE_S),
            seed=seed,
        )
    if doc["all_epochs"] is not True:
        raise ConfigError("update.all_epochs", "must be true when given")
    return UpdateSchedule(every_s=None, all_epochs=True)


def parse_config(doc: dict[str, Any] | None) -> FilterConfig:
    """Validate a configuration document; defaults are the paper's values."""
    if doc is None:
        return FilterConfig()
    if not isinstance(doc, dict):
        raise ConfigError("config", f"must be a JSON object, got {type(doc).__name__}")
    for k in doc:
        if k not in TOP_KEYS:
            raise ConfigError(k, f"unknown key (allowed: {', '.join(sorted(TOP_KEYS))})")
    kw: dict[str, Any] = {}
    if "model" in doc:
        if doc["model"] not in MODELS:
            raise ConfigError("model", f"must be one of {MODELS}, got {doc['model']!r}")
        kw["model"] = doc["model"]
    if "gps_solution" in doc:
        if doc["gps_solution"] not in GPS_SOLUTIONS:
            raise ConfigError("gps_solution", f"must be one of {GPS_SOLUTIONS}, got "
                              f"{doc['gps_solution']!r}")
        kw["gps_solution"] = doc["gps_solution"]
    if "update" in doc:
        kw["update"] = _parse_update(doc["update"])
    if "observations" in doc:
        obs = doc["observations"]
        if not isinstance(obs, list) or not obs:
            raise ConfigError("observations", "must be a non-empty list")
        for o in obs:
            if o not in OBSERVATIONS:
                raise ConfigError("observations", f"unknown observation {o!r} "
                                  f"(allowed: {', '.join(OBSERVATIONS)})")
        if len(set(obs)) != len(obs):
            raise ConfigError("observations", "duplicated entries")
        kw["observations"] = tuple(o for o in OBSERVATIONS if o in obs)
    if "outages_gps_sow" in doc:
        outs = doc["outages_gps_sow"]
        if not isinstance(outs, list):
            raise ConfigError("outages_gps_sow", "must be a list of [start, end] pairs")
        parsed = []
        for i, o in enumerate(outs):
            key = f"outages_gps_sow[{i}]"
            if not isinstance(o, list | tuple) or len(o) != 2:
                raise ConfigError(key, f"must be [start, end], got {o!r}")
            a = _num(key, o[0], *SOW_RANGE, lo_open=False)
            b = _num(key, o[1], *SOW_RANGE, lo_open=False)
            if b <= a:
                raise ConfigError(key, f"end {b:g} must be after start {a:g}")
            parsed.append((a, b))
        kw["outages_gps_sow"] = tuple(parsed)
    if doc.get("window_gps_sow") is not None:
        w = doc["window_gps_sow"]
        if not isinstance(w, list | tuple) or len(w) != 2:
            raise ConfigError("window_gps_sow", f"must be [start, end] in GPS seconds of week, "
                                                f"got {w!r}")
        a = _num("window_gps_sow", w[0], 0.0, 604800.0, lo_open=False)
        b = _num("window_gps_sow", w[1], 0.0, 604800.0, lo_open=False)
        if b <= a:
            raise ConfigError("window_gps_sow", f"end {b:g} must be after start {a:g}")
        kw["window_gps_sow"] = (a, b)
    if "loop" in doc:
        if doc["loop"] not in LOOPS:
            raise ConfigError("loop", f"must be 'closed' or 'open', got {doc['loop']!r}")
        kw["loop"] = doc["loop"]
    if "velocity_method" in doc:
        if doc["velocity_method"] not in VELOCITY_METHODS:
            raise ConfigError("velocity_method", "must be 'central', 'spline' or 'backward'")
        kw["velocity_method"] = doc["velocity_method"]
    for key in ("use_reported_sd", "smoother", "interval_mean_inputs"):
        if key in doc:
            if not isinstance(doc[key], bool):
                raise ConfigError(key, f"must be true or false, got {doc[key]!r}")
            kw[key] = doc[key]
    if "noise" in doc:
        nd = doc["noise"]
        if not isinstance(nd, dict):
            raise ConfigError("noise", "must be an object")
        nk: dict[str, float] = {}
        for k, v in nd.items():
            if k not in NOISE_HELP:
                raise ConfigError(f"noise.{k}", f"unknown key (allowed: {', '.join(NOISE_HELP)})")
            nk[k] = _num(f"noise.{k}", v, *NOISE_RANGE)
        kw["noise"] = NoiseConfig(**nk)
    if "augmented" in doc:
        ad = doc["augmented"]
        if not isinstance(ad, dict):
            raise ConfigError("augmented", "must be an object")
        for k in ("smoother", "interval_mean_inputs"):
            if k in ad:
                raise ConfigError(f"augmented.{k}", f"use the top-level '{k}' key")
        try:
            kw["augmented"] = AugmentedSettings.from_dict(ad)
        except ConfigError as exc:
            key = exc.key if exc.key.startswith("augmented.") else f"augmented.{exc.key}"
            raise ConfigError(key, exc.message) from exc
    return FilterConfig(**kw)


def default_config_dict() -> dict[str, Any]:
    """The default configuration with a description of each noise value (for the UI)."""
    d = FilterConfig().to_dict()
    d["augmented"] = AugmentedSettings().to_dict()  # the defaults used when "model" is "augmented"
    d["window_gps_sow"] = None  # the whole recording
    d["_help"] = {
        "gps_solution": "which DGPS solution aids the filter",
        "update": "every_s: N seconds; random_sigma_s: random intervals |N(0, sigma^2)| "
        "rounded up to whole epochs, seeded; all_epochs: every GPS epoch",
        "observations": "position (the paper's CUPT), velocity, heading (two antennas)",
        "outages_gps_sow": "GPS masked in these [start, end] seconds-of-week windows",
        "window_gps_sow": "[start, end] GPS seconds of week: process only this window (IMU, "
        "GPS updates, alignment, metrics and series all cut to it; the calibration and the "
        "rest-phase floors stay those of the whole recording); null: the whole recording",
        "loop": "closed: corrections fed back into the strapdown; open: INS left free",
        "velocity_method": "GPS velocity: central differences, spline derivative, or eq. (6) "
        "backward differences",
        "use_reported_sd": "R = max(configured sigma, the solution's reported sd)^2",
        "smoother": "Rauch-Tung-Striebel smoothing after the forward filter (post-processing)",
        "model": "paper_lkf: the paper's 5-state LKF (section V); augmented: + accelerometer "
        "and gyro bias states (Gauss-Markov), non-holonomic and zero-velocity updates, "
        "lever arm (the paper's conclusion)",
        "interval_mean_inputs": "strapdown inputs held over each sample interval are the "
        "interval means (trapezoidal); false: the sample value (rectangular)",
        "augmented": "settings of the augmented model (see fusion/nav/models/settings.py)",
        **{f"noise.{k}": v for k, v in NOISE_HELP.items()},
    }
    return d


def config_schema() -> list[dict[str, Any]]:
    """Every configuration key (dotted): type, default, choices or range (the ones
    ``parse_config`` checks) and description, for forms. ``parse_config`` stays the judge."""
    d = default_config_dict()
    help_ = d.pop("_help")
    dflt = FilterConfig()

    def num(key: str, default: Any, lo: float, hi: float, *, lo_open: bool = True,
            kind: str = "number") -> dict[str, Any]:
        return {"key": key, "type": kind, "default": default, "minimum": lo, "maximum": hi,
                "exclusive_minimum": lo_open, "description": help_.get(key, "")}

    def choice(key: str, choices: tuple[str, ...], default: Any) -> dict[str, Any]:
        return {"key": key, "type": "choice", "choices": list(choices), "default": default,
                "description": help_.get(key, "")}

    def boolean(key: str) -> dict[str, Any]:
        return {"key": key, "type": "boolean", "default": d[key],
                "description": help_.get(key, "")}

    upd = help_.get("update", "")
    out: list[dict[str, Any]] = [
        choice("model", MODELS, dflt.model),
        choice("gps_solution", GPS_SOLUTIONS, dflt.gps_solution),
        {"key": "update", "type": "one_of", "choices": ["every_s", "random_sigma_s",
                                                        "all_epochs"],
         "default": d["update"], "description": upd},
        {**num("update.every_s", dflt.update.every_s, *UPDATE_RANGE_S), "description": upd},
        {**num("update.random_sigma_s", 4.0, *UPDATE_RANGE_S), "description": upd},
        {"key": "update.seed", "type": "integer", "default": 1, "minimum": 0,
         "exclusive_minimum": False, "description": "seed of the random update intervals"},
        {"key": "update.all_epochs", "type": "boolean", "default": False, "description": upd},
        {"key": "observations", "type": "multichoice", "choices": list(OBSERVATIONS),
         "default": d["observations"], "description": help_.get("observations", "")},
        {**num("outages_gps_sow", None, *SOW_RANGE, lo_open=False, kind="intervals"),
         "default": d["outages_gps_sow"]},
        choice("loop", LOOPS, dflt.loop),
        choice("velocity_method", VELOCITY_METHODS, dflt.velocity_method),
        boolean("use_reported_sd"), boolean("smoother"), boolean("interval_mean_inputs"),
    ]
    out += [num(f"noise.{k}", v, *NOISE_RANGE) for k, v in d["noise"].items()]
    out += [{**e, "key": f"augmented.{e['key']}"} for e in AugmentedSettings.schema()]
    shown = {e["key"].split(".")[0] for e in out}
    for k, v in d.items():  # keys without a form type of their own: JSON
        if k not in shown:
            out.append({"key": k, "type": "json", "default": v, "description": help_.get(k, "")})
    return out
