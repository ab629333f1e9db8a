"""The optional libraries of a sweep (Dask, PyArrow, Matplotlib), imported where they are used.

Importing :mod:`softmpc.studies.sweep` imports none of them: reading and validating a
study, and running it serially, need only NumPy and softmpc. Each function that needs one
calls :func:`require` on first use.
"""

from __future__ import annotations

import importlib
from types import ModuleType

from softmpc.errors import MissingDependencyError

__all__ = ["require"]

INSTALL_HINT = "pip install 'softmpc[sweep]'"
"""How to install every optional library of a sweep."""


def require(module: str, purpose: str) -> ModuleType:
    """Import ``module`` (``"distributed"``, ``"pyarrow.parquet"``, ``"matplotlib.figure"``).

    Args:
        module: the dotted module name.
        purpose: what needs it, for the message (``"a sweep on a Dask cluster"``).

    Returns:
        The module.

    Raises:
        MissingDependencyError: the module is not installed.
    """
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise MissingDependencyError(
            f"{purpose} needs {module.split('.')[0]}, which is not installed ({exc}): "
            f"{INSTALL_HINT}"
        ) from exc
