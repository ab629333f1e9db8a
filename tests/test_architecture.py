"""The package's shape: imports only go down the layers, no module is too long, and
``import softmpc`` stays light (docs/architecture.md)."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

import softmpc

PACKAGE = Path(softmpc.__file__).resolve().parent

LAYERS: tuple[tuple[str, ...], ...] = (
    ("softmpc.errors", "softmpc._validation", "softmpc._atomic"),
    ("softmpc.model",),
    ("softmpc.controllers", "softmpc.references"),
    ("softmpc.sim", "softmpc.realtime"),
    ("softmpc.analysis", "softmpc.io", "softmpc.ident", "softmpc.estimators"),
    ("softmpc.viz",),
    ("softmpc.studies", "softmpc.bench", "softmpc.envs"),
    ("softmpc.cli",),
)
"""The layers, lowest first: a module may import its own layer and the ones below."""

MAX_LINES = 600
"""No module longer than this (one concept per module)."""


def _modules() -> list[tuple[str, Path]]:
    found = []
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        found.append((name, path))
    return found


def layer_of(module: str) -> int | None:
    """The layer index of ``softmpc.x.y`` (None for the package root and ``__main__``)."""
    for index, prefixes in enumerate(LAYERS):
        if any(module == p or module.startswith(p + ".") for p in prefixes):
            return index
    return None


def _imports(path: Path, module: str) -> list[tuple[int, str]]:
    """Every softmpc module ``path`` imports (anywhere in the file, lazily too)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found: list[tuple[int, str]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names if a.name.startswith("softmpc")]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                target = ".".join([*base, node.module] if node.module else base)
            else:
                target = node.module or ""
            if target == "softmpc":  # from softmpc import x: x is a subpackage or a name
                found += [(node.lineno, f"softmpc.{a.name}") for a in node.names]
            elif target.startswith("softmpc"):
                found.append((node.lineno, target))
    return found


def test_every_module_belongs_to_a_layer() -> None:
    for name, path in _modules():
        if name in ("softmpc", "softmpc.__main__"):
            continue
        assert layer_of(name) is not None, f"{path}: {name} is in no layer of LAYERS"


def test_imports_only_go_down_the_layers() -> None:
    upward = []
    for name, path in _modules():
        own = layer_of(name)
        if own is None:  # the root (lazy) and __main__ sit above every layer
            continue
        for line, target in _imports(path, name):
            other = layer_of(target)
            if other is not None and other > own:
                upward.append(f"{path.relative_to(PACKAGE.parent)}:{line}: {name} -> {target}")
    assert not upward, "imports going up the layers:\n" + "\n".join(upward)


def test_the_layer_check_catches_an_upward_import(tmp_path: Path) -> None:
    """The check has teeth: a model module importing the simulation is found."""
    bad = tmp_path / "bad.py"
    bad.write_text("def f():\n    from softmpc.sim.loop import simulate\n", encoding="utf-8")
    imports = _imports(bad, "softmpc.model.bad")
    assert imports == [(2, "softmpc.sim.loop")]
    assert layer_of("softmpc.sim.loop") > layer_of("softmpc.model.bad")  # type: ignore[operator]


@pytest.mark.parametrize(("name", "path"), _modules(), ids=lambda v: str(v))
def test_no_module_is_too_long(name: str, path: Path) -> None:
    lines = len(path.read_text(encoding="utf-8").splitlines())
    assert lines <= MAX_LINES, f"{name} has {lines} lines (more than {MAX_LINES})"


def test_import_softmpc_is_light() -> None:
    """`import softmpc` and its curated names' lookup table load no optional library."""
    heavy = (
        "dask",
        "distributed",
        "pyarrow",
        "matplotlib",
        "meshcat",
        "sympy",
        "casadi",
        "proxsuite",
        "gymnasium",
        "imageio_ffmpeg",
        "pandas",
    )
    code = f"import sys, softmpc; print(','.join(m for m in {heavy!r} if m in sys.modules))"
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=60
    ).stdout.strip()
    assert out == "", f"import softmpc imported {out}"


def test_top_level_names_resolve() -> None:
    """Every name of softmpc.__all__ loads, and the list is the curated size."""
    for name in softmpc.__all__:
        assert getattr(softmpc, name) is not None
    assert 25 <= len(softmpc.__all__) <= 45
    with pytest.raises(AttributeError, match="has no attribute 'no_such_name'"):
        _ = softmpc.no_such_name  # type: ignore[attr-defined]
