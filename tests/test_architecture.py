"""The package's shape: imports only go down the layers, no module (Python or C++) is too
long, no function is too long, and ``import softmpc`` stays light (docs/architecture.md)."""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

import pytest

import softmpc

PACKAGE = Path(softmpc.__file__).resolve().parent

LAYERS: tuple[tuple[str, ...], ...] = (
    ("softmpc.errors", "softmpc._validation", "softmpc._atomic", "softmpc._registry"),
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
"""No module longer than this (one concept per module), Python or C++ (the compiled core's
bindings and its headers)."""

MAX_FUNCTION_LINES = 150
"""No function longer than this, from its ``def`` (or C++ signature) to its last line."""

LONG_FUNCTIONS: dict[str, str] = {}
"""Functions known to be longer than MAX_FUNCTION_LINES, each with the work that shortens it:
the test fails when one of them is no longer long (remove it here) or another one is."""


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


def _cpp_files() -> list[Path]:
    return sorted(p for p in PACKAGE.rglob("*") if p.suffix in (".cpp", ".hpp", ".h"))


@pytest.mark.parametrize("path", _cpp_files(), ids=lambda p: str(p.relative_to(PACKAGE)))
def test_no_cpp_file_is_too_long(path: Path) -> None:
    lines = len(path.read_text(encoding="utf-8").splitlines())
    assert lines <= MAX_LINES, (
        f"{path.relative_to(PACKAGE)} has {lines} lines (more than {MAX_LINES})"
    )


def test_the_compiled_core_is_split_by_concept() -> None:
    """The bindings include one header per concept (CONTRIBUTING.md), each of which exists."""
    core = PACKAGE / "model" / "_dynamics_core.cpp"
    included = re.findall(r'#include "(_core/[a-z0-9_]+\.hpp)"', core.read_text(encoding="utf-8"))
    assert {"_core/dynamics.hpp", "_core/derivatives.hpp", "_core/actuators.hpp"} <= set(included)
    assert {"_core/dp5.hpp", "_core/exprb43.hpp", "_core/layout.hpp"} <= set(included)
    for header in included:
        assert (core.parent / header).is_file(), header


def python_functions(path: Path, module: str) -> list[tuple[str, int]]:
    """(qualified name, lines) of every function and method in the file."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    found: list[tuple[str, int]] = []

    def visit(node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef):
                name = f"{prefix}.{child.name}"
                found.append((name, (child.end_lineno or child.lineno) - child.lineno + 1))
                visit(child, name)
            elif isinstance(child, ast.ClassDef):
                visit(child, f"{prefix}.{child.name}")

    visit(tree, module)
    return found


_CPP_BODY = re.compile(r"\)\s*(const\s*)?(noexcept\s*)?(override\s*)?(->\s*[\w:<>, ]+\s*)?$")


def cpp_functions(text: str) -> list[tuple[int, int]]:
    """(first line, lines) of every C++ function body outside another one: a brace after a
    closing parenthesis (and qualifiers) that no function's brace encloses. Comments and
    strings are blanked first; namespaces, classes and initialisers are not functions."""
    code = re.sub(
        r"//[^\n]*|/\*.*?\*/", lambda m: re.sub(r"[^\n]", " ", m.group()), text, flags=re.S
    )
    code = re.sub(r'"(\\.|[^"\\\n])*"', lambda m: " " * len(m.group()), code)
    found: list[tuple[int, int]] = []
    stack: list[tuple[bool, int]] = []  # (a function's body, its line)
    for index, char in enumerate(code):
        if char == "{":
            inside = any(function for function, _ in stack)
            before = code[:index].rstrip()
            line = code.count("\n", 0, index) + 1
            stack.append((not inside and bool(_CPP_BODY.search(before)), line))
        elif char == "}" and stack:
            function, line = stack.pop()
            if function:
                found.append((line, code.count("\n", 0, index) + 2 - line))
    return found


def test_the_function_checks_have_teeth(tmp_path: Path) -> None:
    """Each check measures what it should: a Python method and a C++ method of known length."""
    source = tmp_path / "long.py"
    source.write_text("class A:\n    def f(self):\n" + "        x = 1\n" * 5, encoding="utf-8")
    assert python_functions(source, "m") == [("m.A.f", 6)]
    cpp = "namespace n {\nclass A {\n  int f(int a) const {\n    if (a) {\n      return 1;\n    }\n"
    cpp += '    return "}";  // }\n  }\n};\n}  // namespace n\n'
    assert cpp_functions(cpp) == [(3, 6)]


def test_no_function_is_too_long() -> None:
    long = {}
    for name, path in _modules():
        for function, lines in python_functions(path, name):
            if lines > MAX_FUNCTION_LINES:
                long[function] = lines
    for path in _cpp_files():
        for line, lines in cpp_functions(path.read_text(encoding="utf-8")):
            if lines > MAX_FUNCTION_LINES:
                long[f"{path.relative_to(PACKAGE)}:{line}"] = lines
    unexpected = {f: n for f, n in long.items() if f not in LONG_FUNCTIONS}
    assert not unexpected, f"functions longer than {MAX_FUNCTION_LINES} lines: {unexpected}"
    shortened = sorted(set(LONG_FUNCTIONS) - set(long))
    assert not shortened, f"no longer too long, remove from LONG_FUNCTIONS: {shortened}"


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
        "mcap",
        "mcap_ros2",
        "rosbags",
        "foxglove",
        "websockets",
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
    assert 25 <= len(softmpc.__all__) <= 50
    with pytest.raises(AttributeError, match="has no attribute 'no_such_name'"):
        _ = softmpc.no_such_name  # type: ignore[attr-defined]


TESTS = Path(__file__).resolve().parent
"""The test tree: ``tests/<package>/`` mirrors ``softmpc/<package>/``."""


def test_the_tests_mirror_the_packages() -> None:
    """Every folder of tests/ (but support/, the shared helpers) is a package of softmpc."""
    folders = {
        path.parent.relative_to(TESTS)
        for path in TESTS.rglob("test_*.py")
        if path.parent != TESTS and "support" not in path.parts
    }
    assert folders, "no test lives in a package folder"
    stray = sorted(str(f) for f in folders if not (PACKAGE / f / "__init__.py").is_file())
    assert not stray, f"test folders that are no package of softmpc: {stray}"
    helpers = sorted(p.name for p in (TESTS / "support").glob("test_*.py"))
    assert not helpers, f"tests among the shared helpers (tests/support/): {helpers}"


def test_no_test_file_imports_another() -> None:
    """What test files share lives in tests/support/, never in another test file."""
    offenders = []
    for path in sorted(TESTS.rglob("test_*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("test_"):
                offenders.append(f"{path.relative_to(TESTS)} imports {node.module}")
            elif isinstance(node, ast.Import):
                offenders += [
                    f"{path.relative_to(TESTS)} imports {alias.name}"
                    for alias in node.names
                    if alias.name.startswith("test_")
                ]
    assert not offenders, offenders
