"""A Griffe extension of the API reference site: Sphinx roles in docstrings become links.

softmpc's docstrings name other objects with Sphinx roles (``:class:`SoftArm```,
``:func:`~softmpc.simulate```, ``:mod:`.dp5```), which Markdown would print verbatim. Once
the package is loaded, each role is resolved the way Python would look the name up from
where the docstring is (the object's scope, its module's imports; a leading dot is
relative to the package) and replaced by an optional cross-reference: a link where the
target is on the site, plain code where it is not (a private helper, a NumPy name). A
``~`` shows the last component only, as in Sphinx.

Loaded by mkdocstrings (mkdocs.yml, ``extensions:``); nothing in softmpc imports it.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from functools import partial
from typing import Any

import griffe

ROLE = re.compile(
    r":(?:py:)?(?:class|func|data|mod|meth|attr|exc|obj|const):`(?P<tilde>~?)(?P<target>[^`]+)`"
)
"""A Sphinx cross-reference role, with an optional ``~`` (show the last component)."""


class SphinxRoles(griffe.Extension):
    """Rewrite the Sphinx roles of every docstring of a loaded package as cross-references."""

    def on_package(self, *, pkg: griffe.Module, **kwargs: Any) -> None:
        """Run once the whole package is loaded, so imports and re-exports resolve."""
        for obj in _objects(pkg):
            if obj.docstring is not None:
                obj.docstring.value = ROLE.sub(
                    partial(_reference, obj=obj, pkg=pkg), obj.docstring.value
                )


def _objects(obj: griffe.Object) -> Iterator[griffe.Object]:
    yield obj
    for member in obj.members.values():
        if not member.is_alias:
            yield from _objects(member)  # type: ignore[arg-type]


def _reference(match: re.Match[str], obj: griffe.Object, pkg: griffe.Module) -> str:
    target = match["target"].strip().removesuffix("()")
    title = target.rsplit(".", 1)[-1] if match["tilde"] else target
    path = _resolve(target, obj, pkg)
    if path is None:
        return f"`{title}`"
    return f'<autoref identifier="{path}" optional>`{title}`</autoref>'


def _resolve(target: str, obj: griffe.Object, pkg: griffe.Module) -> str | None:
    """The full path of ``target`` as seen from ``obj``, if it is an object of ``pkg``."""
    module = obj if obj.is_module else obj.module
    if target.startswith("."):
        package = module if module.is_init_module or module.parent is None else module.parent
        candidates = [module.path + target, package.path + target]
    elif target.split(".", 1)[0] == pkg.name:
        candidates = [target]
    else:
        first, _, rest = target.partition(".")
        try:
            scoped = obj.resolve(first)
        except griffe.NameResolutionError:
            return None
        candidates = [f"{scoped}.{rest}" if rest else scoped]
    for candidate in candidates:
        found = _lookup(candidate, pkg)
        if found is not None:
            return found
    return None


def _lookup(path: str, pkg: griffe.Module) -> str | None:
    if path == pkg.name:
        return path
    if not path.startswith(pkg.name + "."):
        return None
    try:
        found = pkg[path.removeprefix(pkg.name + ".")]
    except (KeyError, griffe.AliasResolutionError, griffe.CyclicAliasError):
        return None
    if found.is_alias:
        try:
            return str(found.final_target.path)
        except (griffe.AliasResolutionError, griffe.CyclicAliasError):
            return str(found.path)
    return str(found.path)
