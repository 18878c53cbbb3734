"""Shared test fixtures: the (optional) shared field data, found through ``FIELD_DATA_DIR``
(``tests/field_data.py``)."""

from __future__ import annotations

from pathlib import Path

import pytest
from field_data import FIELD_DATA, field_data_path  # noqa: F401  (the one FIELD_DATA_DIR)


@pytest.fixture(scope="session")
def sample_run_dir() -> Path:
    """The shared simulated sample run with its truth (skips when absent)."""
    return field_data_path("samples", "theresienwiese-1998")


@pytest.fixture(scope="session")
def real_drive_dir() -> Path:
    """The shared real drive (drive_0708, BSD-3, see its LICENSE; skips when absent)."""
    return field_data_path("real", "drive_0708")


# --------------------------------------------------------------------------- strict JSON
#
# Every JSON file the CLI writes (an output folder: one holding metrics.json or fused.csv)
# under a test's tmp paths is parsed with a strict parser (no NaN / Infinity, complete), after
# the test (its tmp_path) and at the end of the session (every tmp path, session-scoped ones
# too). API responses: ``strict_json(response_text)`` in the tests that read them.

_OUTPUT_MARKERS = ("metrics.json", "fused.csv")


def _strict_constant(name: str) -> None:
    raise ValueError(f"{name} is not JSON")


def strict_json(text: str | bytes) -> object:
    """Parse JSON strictly: NaN, Infinity and -Infinity are refused (ValueError)."""
    import json

    return json.loads(text, parse_constant=_strict_constant)


def output_json_problems(root: Path) -> list[str]:
    """'<file>: <error>' for every JSON file in a CLI output folder under ``root`` that does
    not parse strictly."""
    problems = []
    if not root.is_dir():
        return problems
    folders = {p.parent for m in _OUTPUT_MARKERS for p in root.rglob(m)}
    for folder in sorted(folders):
        for f in sorted(folder.glob("*.json")):
            try:
                strict_json(f.read_bytes())
            except ValueError as exc:
                problems.append(f"{f}: {exc}")
    return problems


@pytest.fixture(autouse=True)
def _strict_json_outputs(request: pytest.FixtureRequest):
    """After each test that used tmp_path: its CLI output JSON files parse strictly."""
    yield
    tmp = request.node.funcargs.get("tmp_path") if hasattr(request.node, "funcargs") else None
    if isinstance(tmp, Path):
        problems = output_json_problems(tmp)
        if problems:
            pytest.fail("output JSON that does not parse strictly:\n" + "\n".join(problems))


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    """Every tmp path of the session (session-scoped ones too): CLI output JSON strict."""
    factory = getattr(session.config, "_tmp_path_factory", None)
    if factory is None:
        return
    try:
        base = factory.getbasetemp()
    except (OSError, ValueError):
        return
    problems = output_json_problems(Path(base))
    if problems:
        reporter = session.config.pluginmanager.get_plugin("terminalreporter")
        text = "output JSON that does not parse strictly:\n" + "\n".join(problems)
        if reporter is not None:
            reporter.write_line(text, red=True)
        session.exitstatus = pytest.ExitCode.TESTS_FAILED


@pytest.fixture
def json_output_problems():
    """``output_json_problems(root)`` for tests of the check itself."""
    return output_json_problems


@pytest.fixture(scope="session")
def real_walk_dir() -> Path:
    """The shared real handheld walk (walk_0827, BSD-3, see its LICENSE; files as the logger
    wrote them: partial first and last lines, a 'TIMETAG RTKLIB EX' tag; skips when absent)."""
    return field_data_path("real", "walk_0827")
