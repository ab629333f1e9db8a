"""Build of softmpc's compiled dynamics core (softmpc/model/_dynamics_core.cpp, the bindings,
and the headers of softmpc/model/_core/ it includes); the rest of the project's metadata is
in pyproject.toml.

The core is optional: where it cannot be compiled (no C++ compiler, e.g. ``CC=false
CXX=false pip install .``), the install goes on without it and softmpc runs on its NumPy
backend (``softmpc info`` says which backend runs and why).

The core includes Pinocchio's C++ headers (its crba and rnea templates; nothing is linked),
with Eigen and Boost's headers, all from PyPI packages that pyproject.toml's
[build-system] installs: libpinocchio, cmeel-eigen and cmeel-boost (cmeel's packages keep
their headers under <site-packages>/cmeel.prefix/include).
"""

from __future__ import annotations

import sys
from importlib.metadata import PackageNotFoundError, distribution
from pathlib import Path

from pybind11.setup_helpers import Pybind11Extension, build_ext
from setuptools import setup


def _include(package: str, subdirectory: str = "") -> str:
    """The cmeel include folder that `package` installed (a clear error if it did not)."""
    try:
        path = distribution(package).locate_file(f"cmeel.prefix/include/{subdirectory}")
    except PackageNotFoundError as exc:
        raise RuntimeError(
            f"building softmpc's dynamics core needs the PyPI package {package} "
            "(a build requirement in pyproject.toml)"
        ) from exc
    return str(path)


# The core's headers, one concept each, and the binding's fragments: listed so that a change
# to one rebuilds the core (`python setup.py build_ext --inplace`) and so that the source
# distribution carries them.
HEADERS = sorted(
    p.as_posix()
    for folder in ("softmpc/model/_core", "softmpc/model/_bindings")
    for p in Path(folder).glob("*.hpp")
)

core = Pybind11Extension(
    "softmpc.model._dynamics_core",
    ["softmpc/model/_dynamics_core.cpp"],
    depends=HEADERS,
    include_dirs=[
        _include("libpinocchio"),
        _include("cmeel-eigen", "eigen3"),
        _include("cmeel-boost"),
    ],
    # Pinocchio's joint variant has more alternatives than Boost.MPL's default limits;
    # these are the definitions Pinocchio's own CMake exports to its users.
    define_macros=[
        ("BOOST_MPL_LIMIT_LIST_SIZE", "30"),
        ("BOOST_MPL_LIMIT_VECTOR_SIZE", "30"),
        ("BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS", None),
        ("BOOST_FUSION_INVOKE_MAX_ARITY", "12"),
        ("NDEBUG", None),
    ],
    cxx_std=17,
    # -O3, portable (no -march): Pinocchio's crba runs 2x faster here than at -O2 (0.44 vs
    # 0.94 us for the paper's 8-joint chain); rnea ~10 % faster.
    extra_compile_args=["-O3", "-g0"],
)


class OptionalBuildExt(build_ext):  # type: ignore[misc]
    """build_ext that warns and goes on when the core cannot be compiled."""

    def run(self) -> None:
        try:
            super().run()
        except Exception as exc:
            self._skip(exc)

    def build_extension(self, ext: Pybind11Extension) -> None:
        try:
            super().build_extension(ext)
        except Exception as exc:
            self._skip(exc)

    @staticmethod
    def _skip(exc: Exception) -> None:
        print(
            "softmpc: the compiled dynamics core could not be built "
            f"({type(exc).__name__}: {exc}); installing without it, softmpc will run on "
            "its NumPy backend",
            file=sys.stderr,
        )


setup(ext_modules=[core], cmdclass={"build_ext": OptionalBuildExt})
