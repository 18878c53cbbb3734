"""The warm-up compiles every kernel a solution needs: a fresh process that solves after it
compiles nothing (numba's cache counters, not a time bound)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

SOLVE = """
import json, sys
from pathlib import Path
from fusion.simulate import SimParams, simulate_run
from fusion.pipeline import load_recording, load_truth, parse_config, preprocess, solve
from fusion.tuning import parse_sweep, sweep
from fusion.warmup import kernel_stats

run = Path(sys.argv[1])
simulate_run(run, SimParams(seed=11, duration_s=240.0, rest0_s=120.0, rest1_s=10.0))
pre = preprocess(load_recording(run))
for cfg in ({"smoother": True}, {"update": {"every_s": 4}, "loop": "open"},
            {"model": "augmented", "smoother": True}):
    solve(pre, parse_config(cfg))
space = parse_sweep({"random": {"noise.r_position_m": {"log_uniform": [0.01, 0.1]}}, "n": 4,
                     "seed": 3})
sweep(pre, None, space, truth=load_truth(run / "truth.csv"))
# two configurations: run_lkf each, scored by fusion.tuning.batch._score_core
sweep(pre, None, parse_sweep({"random": {"noise.r_position_m": {"log_uniform": [0.01, 0.1]}},
                              "n": 2, "seed": 3}), truth=load_truth(run / "truth.csv"))
print(json.dumps([k.__dict__ for k in kernel_stats() if k.signatures]))
"""


def _run(args: list[str], cache: Path) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache), PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, *args], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=900, check=True)


def test_first_solve_after_warmup_compiles_nothing(tmp_path: Path) -> None:
    cache = tmp_path / "numba-cache"
    cache.mkdir()
    warm = _run(["-m", "fusion", "warmup"], cache)
    # the cache was empty: the warm-up compiled (and stored) the kernels itself
    assert "kernels ready" in warm.stdout
    assert "fusion.nav.kalman._lkf_core: 1 compiled" in warm.stdout
    assert any(cache.rglob("*.nbi"))

    solved = _run(["-c", SOLVE, str(tmp_path / "run")], cache)
    stats = {k["name"]: k for k in json.loads(solved.stdout.strip().splitlines()[-1])}
    compiled = {name: k["cache_misses"] for name, k in stats.items() if k["cache_misses"]}
    assert compiled == {}, f"kernels compiled after the warm-up: {compiled}"
    for name in ("fusion.nav.kalman._lkf_core", "fusion.nav.smoother._rts_core",
                 "fusion.nav.models.augmented._aug_core",
                 "fusion.nav.models.augmented._rts_aug_core",
                 "fusion.timing.timesync._chi2_exact", "fusion.nav.lkf_batch._lkf_batch_core",
                 "fusion.tuning.batch._score_core"):
        assert stats[name]["cache_hits"] >= 1, name


def test_warmup_reports_every_kernel_it_called() -> None:
    from fusion.warmup import warmup

    names = {k.name for k in warmup()}
    assert {"fusion.nav.kalman._lkf_core", "fusion.nav.smoother._rts_core",
            "fusion.nav.strapdown._integrate_core", "fusion.nav.models.augmented._aug_core",
            "fusion.nav.models.augmented._rts_aug_core", "fusion.sensors.attitude._propagate",
            "fusion.timing.timesync._chi2_exact", "fusion.nav.lkf_batch._lkf_batch_core",
            "fusion.tuning.batch._score_core"} <= names


def test_a_failing_step_is_reported_not_raised(monkeypatch) -> None:
    """A worker calls warmup() at its start: a broken step must not stop it."""
    import fusion.warmup as wu

    def boom() -> None:
        raise RuntimeError("no such kernel")

    monkeypatch.setattr(wu, "_STEPS", (("broken", boom),))
    failures: list[str] = []
    wu.warmup(failures)
    assert failures == ["broken: RuntimeError: no such kernel"]
