"""The API reference site (mkdocs.yml, docs/api/): every name of every ``__all__`` in the
package is on a reference page, has a docstring, and is an anchor of the built site.

The names are read from the repository's sources (``ast``, nothing imported), which is
what mkdocstrings renders, so a new module or subpackage is covered without editing this
file. Building the site needs the ``docs`` extra; ``.ci/run`` builds it with ``mkdocs build
--strict`` and passes the folder in ``SOFTMPC_SITE_DIR``, so it is not built twice.
"""

from __future__ import annotations

import ast
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SOURCES = ROOT / "softmpc"
API_PAGES = ROOT / "docs" / "api"
BUILD_TIMEOUT = 300  # [s] about 15-20 s on an idle 2-core machine

NO_DOCSTRING_NEEDED = {"softmpc.__version__"}
"""Public names whose meaning is their name (checked to be on the site, not for a docstring)."""


def public_modules() -> dict[str, list[str]]:
    """Dotted name -> its ``__all__``, for every public module of the sources with one."""
    found: dict[str, list[str]] = {}
    for path in sorted(SOURCES.rglob("*.py")):
        parts = path.relative_to(ROOT).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        if any(part.startswith("_") for part in parts):
            continue  # private modules (and __main__) are not part of the reference
        for node in ast.parse(path.read_text(encoding="utf-8")).body:
            if isinstance(node, ast.Assign) and len(node.targets) == 1:
                target, value = node.targets[0], node.value
            elif isinstance(node, ast.AnnAssign) and node.value is not None:
                target, value = node.target, node.value
            else:
                continue
            if isinstance(target, ast.Name) and target.id == "__all__":
                found[".".join(parts)] = list(ast.literal_eval(value))
    return found


def public_names() -> list[str]:
    return [f"{module}.{name}" for module, names in public_modules().items() for name in names]


def directives() -> dict[str, bool]:
    """``::: identifier`` of every API page -> whether it renders its submodules too."""
    found: dict[str, bool] = {}
    for page in sorted(API_PAGES.glob("*.md")):
        for block in re.finditer(
            r"^::: *(\S+)\n((?:[ \t]+\S.*\n?)*)", page.read_text(encoding="utf-8"), re.M
        ):
            found[block[1]] = "show_submodules: false" not in block[2]
    return found


def test_public_modules_are_found() -> None:
    """The scan sees the package root and the subpackages' re-exports (it can fail)."""
    modules = public_modules()
    assert "softmpc" in modules
    assert "softmpc.controllers" in modules
    assert "AnalyticMPC" in modules["softmpc"]
    assert not any(part.startswith("_") for m in modules for part in m.split("."))


def test_every_public_module_is_on_an_api_page() -> None:
    covered = directives()

    def on_a_page(module: str) -> bool:
        return any(
            module == target or (submodules and module.startswith(target + "."))
            for target, submodules in covered.items()
        )

    missing = [m for m in public_modules() if not on_a_page(m)]
    assert missing == [], (
        f"modules with an __all__ on no page of docs/api/: {missing}; add a page "
        "`::: softmpc.<subpackage>` and its line in mkdocs.yml's nav"
    )


def test_every_api_page_is_in_the_nav() -> None:
    nav = (ROOT / "mkdocs.yml").read_text(encoding="utf-8")
    pages = [f"api/{page.name}" for page in sorted(API_PAGES.glob("*.md"))]
    assert pages, "no API pages found"
    assert [p for p in pages if p not in nav] == []


def test_every_public_name_has_a_docstring() -> None:
    """Through Griffe, as mkdocstrings reads them (a re-export: its definition's docstring)."""
    griffe = pytest.importorskip("griffe", reason="needs the docs extra: pip install '.[docs]'")
    package = griffe.load("softmpc", search_paths=[str(ROOT)], allow_inspection=False)
    undocumented = []
    for path in public_names():
        if path in NO_DOCSTRING_NEEDED:
            continue
        obj = package[path.removeprefix("softmpc.")]
        target = obj.final_target if obj.is_alias else obj
        if not target.docstring:
            undocumented.append(f"{path} (defined as {target.path})")
    assert undocumented == []


@pytest.fixture(scope="module")
def site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The built site: SOFTMPC_SITE_DIR if set (CI built it), else built here, strictly."""
    given = os.environ.get("SOFTMPC_SITE_DIR")
    if given:
        return Path(given)
    pytest.importorskip("mkdocs", reason="needs the docs extra: pip install '.[docs]'")
    pytest.importorskip("mkdocstrings_handlers.python", reason="needs the docs extra")
    out = tmp_path_factory.mktemp("site")
    proc = subprocess.run(
        # not --quiet: strict mode counts the warnings it logs, and --quiet logs none
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(out)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=BUILD_TIMEOUT,
        check=False,
        env={**os.environ, "NO_MKDOCS_2_WARNING": "1"},
    )
    assert proc.returncode == 0, proc.stderr
    return out


REEXPORT = re.compile(r"Re-exported from <code><a [^>]*>(softmpc[^<]*)</a></code>")
"""The link of a re-exported name to its definition (scripts/tools/mkdocs/templates/)."""


def _api_html(site: Path) -> str:
    return "\n".join(p.read_text(encoding="utf-8") for p in sorted((site / "api").rglob("*.html")))


@pytest.mark.timeout(BUILD_TIMEOUT + 60)
def test_every_public_name_is_an_anchor_of_the_site(site: Path) -> None:
    anchors = set(re.findall(r'\bid="(softmpc[^"]*)"', _api_html(site)))
    assert "softmpc.simulate" in anchors, f"no API anchors under {site / 'api'}"
    missing = [name for name in public_names() if name not in anchors]
    assert missing == [], f"public names not in the API reference: {missing}"


@pytest.mark.timeout(BUILD_TIMEOUT + 60)
def test_every_reexport_links_to_its_documented_definition(site: Path) -> None:
    """``softmpc.PID`` is a short entry linking to ``softmpc.controllers.pid.PID``, which is
    documented in full (without that anchor, the link would silently point at itself)."""
    html = _api_html(site)
    anchors = set(re.findall(r'\bid="(softmpc[^"]*)"', html))
    targets = set(REEXPORT.findall(html))
    assert "softmpc.controllers.pid.PID" in targets
    assert sorted(targets - anchors) == []
