"""The package's shape: no import cycles in fusion/, each stage imports only its own layer or
the layers below it, and the core imports no web, database, queue or file-store code.

The graph is read from the source with ``ast`` (every ``import`` / ``from ... import``, also
those inside functions and under ``TYPE_CHECKING``), one node per module; ``from fusion.a
import b`` is an edge to ``fusion.a.b`` when that is a module, else to ``fusion.a``.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2] / "fusion"

#: layers from the bottom up; a module belongs to the layer of its longest matching prefix
LAYERS: tuple[tuple[str, ...], ...] = (
    ("fusion", "fusion.errors", "fusion.validation", "fusion.jsonout"),
    ("fusion.io", "fusion.timing"),
    ("fusion.sensors", "fusion.gnss", "fusion.nav", "fusion.config"),
    ("fusion.results",),
    ("fusion.preparation", "fusion.evaluation", "fusion.nav.engine"),
    ("fusion.formats",),
    ("fusion.pipeline", "fusion.tuning", "fusion.simulate", "fusion.report",
     "fusion.warmup"),
    ("fusion.cli", "fusion.__main__"),
)
#: what the numerical core must never import
FORBIDDEN_ROOTS = ("backend", "fastapi", "starlette", "sqlalchemy", "alembic", "celery", "redis",
                   "psycopg", "uvicorn", "boto3", "obstore", "s3fs", "fsspec", "httpx",
                   "requests")


def _module_name(path: Path) -> str:
    rel = path.relative_to(ROOT.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in sorted(ROOT.rglob("*.py"))}


def _imports(path: Path, name: str, known: set[str]) -> list[tuple[str, int]]:
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    is_pkg = path.name == "__init__.py"
    out: list[tuple[str, int]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.extend((a.name, node.lineno) for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base_parts = name.split(".")
                drop = node.level - (1 if is_pkg else 0)
                base_parts = base_parts[: len(base_parts) - drop] if drop else base_parts
                base = ".".join(base_parts + ([node.module] if node.module else []))
            else:
                base = node.module or ""
            for a in node.names:
                sub = f"{base}.{a.name}"
                out.append((sub if sub in known else base, node.lineno))
    return out


def _graph() -> tuple[dict[str, set[str]], dict[tuple[str, str], int], dict[str, list[str]]]:
    mods = _modules()
    known = set(mods)
    edges: dict[str, set[str]] = {m: set() for m in mods}
    lines: dict[tuple[str, str], int] = {}
    external: dict[str, list[str]] = {}
    for m, p in mods.items():
        for target, lineno in _imports(p, m, known):
            if target.startswith("fusion"):
                t = target
                while t not in known and "." in t:
                    t = t.rsplit(".", 1)[0]
                if t != m and t in known:
                    edges[m].add(t)
                    lines.setdefault((m, t), lineno)
            else:
                external.setdefault(m, []).append(target)
    return edges, lines, external


def _layer(module: str) -> int:
    best, best_len = -1, -1
    for i, prefixes in enumerate(LAYERS):
        for pre in prefixes:
            if (module == pre or module.startswith(pre + ".")) and len(pre) > best_len:
                best, best_len = i, len(pre)
    return best


def test_every_module_has_a_layer() -> None:
    missing = [m for m in _modules() if _layer(m) < 0]
    assert not missing, f"modules outside every layer of this test: {missing}"


def test_no_import_cycles() -> None:
    edges, lines, _ = _graph()
    state: dict[str, int] = {}
    stack: list[str] = []
    cycles: list[list[str]] = []

    def visit(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for t in sorted(edges[m]):
            if state.get(t) == 1:
                cycles.append(stack[stack.index(t):] + [t])
            elif t not in state:
                visit(t)
        stack.pop()
        state[m] = 2

    for m in sorted(edges):
        if m not in state:
            visit(m)
    shown = [" -> ".join(c) for c in cycles]
    assert not cycles, "import cycles in fusion/:\n" + "\n".join(shown)


def test_stages_import_only_their_layer_or_below() -> None:
    edges, lines, _ = _graph()
    bad = []
    for m, targets in edges.items():
        for t in targets:
            if _layer(t) > _layer(m):
                bad.append(f"{m} (layer {_layer(m)}) imports {t} (layer {_layer(t)}), "
                           f"line {lines[(m, t)]}")
    assert not bad, "imports of higher layers:\n" + "\n".join(sorted(bad))


def test_the_core_imports_no_web_database_or_queue_code() -> None:
    _, _, external = _graph()
    bad = [f"{m}: {t}" for m, ts in external.items() for t in ts
           if t.split(".")[0] in FORBIDDEN_ROOTS]
    assert not bad, bad


@pytest.mark.parametrize("source", [
    "from fusion.pipeline import solve\n",
    "import fusion.cli\n",
])
def test_the_layer_check_catches_an_orchestration_import(tmp_path: Path, source: str) -> None:
    """The check itself: a stage importing the orchestration is reported."""
    known = set(_modules())
    fake = tmp_path / "stage.py"
    fake.write_text(source)
    (target, _), = _imports(fake, "fusion.nav.strapdown", known)
    assert _layer(target) > _layer("fusion.nav.strapdown")


#: slow to import and needed by a few functions only: imported inside them
LAZY_IMPORTS = ("scipy.interpolate", "scipy.signal", "pandas")


@pytest.mark.parametrize("module", ["fusion", "fusion.pipeline", "fusion.cli"])
def test_importing_the_core_does_not_load_the_slow_modules(module: str) -> None:
    import subprocess
    import sys

    code = (f"import sys, {module}; "
            f"print(','.join(m for m in {LAZY_IMPORTS!r} if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT.parent, capture_output=True,
                         text=True, check=True).stdout.strip()
    assert out == "", f"import {module} loads {out}"
