"""frontend/src/api/openapi.json (the source of the frontend's generated API types) must be the
OpenAPI document of the current backend; after a backend change run `cd frontend && npm run
gen:api` (scripts/dump_openapi.py + openapi-typescript)."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path
from types import ModuleType

ROOT = Path(__file__).resolve().parents[2]
SNAPSHOT = ROOT / "frontend" / "src" / "api" / "openapi.json"
FIX = "cd frontend && npm run gen:api"


def _dump_module() -> ModuleType:
    script = ROOT / "scripts" / "dump_openapi.py"
    spec = importlib.util.spec_from_file_location("dump_openapi", script)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _diff_paths(a: object, b: object, where: str = "") -> list[str]:
    """JSON pointers where a and b differ (first level of difference), for the failure message."""
    if isinstance(a, dict) and isinstance(b, dict):
        out: list[str] = []
        for k in sorted(set(a) | set(b)):
            if k not in a or k not in b:
                out.append(f"{where}/{k} ({'added' if k in a else 'removed'})")
            else:
                out += _diff_paths(a[k], b[k], f"{where}/{k}")
        return out
    return [] if a == b else [where or "/"]


def test_openapi_snapshot_is_current() -> None:
    dump = _dump_module()
    current = dump.openapi_document()
    assert SNAPSHOT.exists(), f"{SNAPSHOT.relative_to(ROOT)} missing: run `{FIX}`"
    stored = json.loads(SNAPSHOT.read_text(encoding="utf-8"))
    differ = _diff_paths(current, stored)
    assert not differ, (
        f"{SNAPSHOT.relative_to(ROOT)} is out of date with the backend ({len(differ)} places, "
        f"e.g. {differ[:5]}): run `{FIX}` and commit openapi.json and schema.d.ts")
    # the file is exactly what the script writes (sorted keys, indent 1): no hand edits
    assert SNAPSHOT.read_text(encoding="utf-8") == dump.render(current), (
        f"{SNAPSHOT.relative_to(ROOT)} is not formatted as scripts/dump_openapi.py writes it: "
        f"run `{FIX}`")


def test_snapshot_has_the_client_schemas() -> None:
    """The schemas src/api/types.ts derives from are present (renaming one breaks the client)."""
    stored = json.loads(SNAPSHOT.read_text(encoding="utf-8"))
    names = set(stored["components"]["schemas"])
    for n in ("RecordingPublic", "SolutionPublic", "JobPublic", "ComparisonPublic", "SweepPublic",
              "Series", "Page_RecordingPublic_", "ErrorBody", "SharedObject", "Info"):
        assert n in names, f"schema {n} missing from {SNAPSHOT.name}"
