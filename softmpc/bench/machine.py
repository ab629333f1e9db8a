"""The machine a bench ran on: figures from different machines or loads do not compare."""

from __future__ import annotations

import os
import platform
import sys
from pathlib import Path
from typing import Any

import numpy as np

from softmpc.model.backends import backend_status

__all__ = ["machine_info"]


def _cpu_model() -> str:
    """The CPU's model name from /proc/cpuinfo, else what :mod:`platform` knows."""
    try:
        for line in Path("/proc/cpuinfo").read_text(encoding="utf-8").splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine_info() -> dict[str, Any]:
    """What the figures depend on besides the code.

    Returns:
        ``nproc``, ``cpu`` (model name), ``load_average_1min`` (None where the platform has
        none), ``python``, ``numpy``, ``pinocchio`` (versions), ``platform``,
        ``openblas_coretype`` and ``blas_threads`` (the environment variables
        ``OPENBLAS_CORETYPE``, ``OPENBLAS_NUM_THREADS`` and ``OMP_NUM_THREADS``, None where
        unset: the BLAS calls of the NumPy paths depend on them) and ``compiled_core``
        (whether the compiled dynamics core is installed).
    """
    import pinocchio as pin

    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    return {
        "nproc": os.cpu_count(),
        "cpu": _cpu_model(),
        "load_average_1min": load,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "pinocchio": pin.__version__,
        "platform": sys.platform,
        "openblas_coretype": os.environ.get("OPENBLAS_CORETYPE"),
        "blas_threads": {
            name: os.environ.get(name) for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")
        },
        "compiled_core": backend_status()[0],
    }
