"""MkDocs hooks of the API reference site (mkdocs.yml ``hooks:``).

CONTRIBUTING.md lives at the top of the repository, where GitHub and a clone show it, and
the docs pages link to it as ``../CONTRIBUTING.md``; the site has no page above docs/. These
hooks add it to the site as ``contributing.md`` and point those links (and its own links
into ``docs/``) at the site's pages, so the sources keep working links in both places.
They also render the tables' escaped pipes in code spans as GitHub does.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

from mkdocs.structure.files import File, Files

ROOT = Path(__file__).resolve().parents[3]
CONTRIBUTING = "contributing.md"


def on_files(files: Files, config: Any) -> Files:
    """Add the top-level CONTRIBUTING.md as the site's ``contributing.md``."""
    files.append(File.generated(config, CONTRIBUTING, abs_src_path=str(ROOT / "CONTRIBUTING.md")))
    return files


def on_page_markdown(markdown: str, page: Any, config: Any, files: Files) -> str:
    """Rewrite the links that cross docs/'s boundary into links between the site's pages."""
    if page.file.src_uri == CONTRIBUTING:
        return re.sub(r"\]\(docs/", "](", markdown)
    depth = page.file.src_uri.count("/")
    return markdown.replace("](../CONTRIBUTING.md", "](" + "../" * depth + CONTRIBUTING)


_CODE = re.compile(r"<code>(.*?)</code>", re.S)


def on_page_content(html: str, page: Any, config: Any, files: Files) -> str:
    r"""Show ``\|`` in code spans as ``|``, as GitHub does.

    A table cell escapes a pipe as ``\|``; GitHub drops the backslash inside code spans too,
    Python-Markdown keeps it there (``|q\|`` instead of ``|q|``).
    """
    return _CODE.sub(lambda m: "<code>" + m[1].replace("\\|", "|") + "</code>", html)
