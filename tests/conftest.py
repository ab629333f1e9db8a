"""Shared fixtures."""

import os
import tempfile
from pathlib import Path

# The suite's matrices are tiny (at most 40 x 40): a multi-threaded BLAS only adds thread
# hand-offs (SciPy's expm of exprb43's 20 x 20 matrix took ~10 ms instead of ~40 µs on a
# loaded 2-core machine). Set before NumPy loads its BLAS; a caller's setting wins.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

# Hypothesis keeps its cache under the working folder it was imported in (the checkout):
# give it a folder of its own, so that no test writes into the checkout.
os.environ.setdefault(
    "HYPOTHESIS_STORAGE_DIRECTORY", tempfile.mkdtemp(prefix="softmpc-tests-hypothesis-")
)

import numpy as np
import pytest

CHECKOUT = Path(__file__).resolve().parent.parent
"""The clone the tests live in: no test may read from or write into its working folder."""

_NOT_WATCHED = {
    ".git",
    "build",
    "dist",
    "__pycache__",
    ".pytest_cache",
    ".mypy_cache",
    ".ruff_cache",
    ".hypothesis",  # Hypothesis keeps its examples and the constants of changed sources here
}
"""Folders of the checkout that tools write while the suite runs (git, the build, caches;
Hypothesis adds to its constants cache when the sources' literals change)."""


def _checkout_entries() -> set[str]:
    """Every file and folder of the checkout, relative to it (tools' own folders left out).

    It runs twice per test, so it lists folders with ``os.scandir`` and builds each
    relative path by concatenation; like ``os.walk``, it lists a symbolic link to a folder
    without entering it.
    """
    entries = set()
    pending = [("", os.fspath(CHECKOUT))]
    while pending:
        base, folder = pending.pop()
        with os.scandir(folder) as listing:
            for entry in listing:
                if entry.is_dir():
                    if entry.name in _NOT_WATCHED or entry.name.endswith(".egg-info"):
                        continue
                    if not entry.is_symlink():
                        pending.append((base + entry.name + os.sep, entry.path))
                entries.add(base + entry.name)
    return entries


@pytest.fixture(scope="session", autouse=True)
def _session_working_folder(tmp_path_factory: pytest.TempPathFactory) -> object:
    """The session's fixtures (module- and session-scoped ones run before a test's own
    folder exists) also run outside the checkout, and the whole run leaves it unchanged."""
    start = os.getcwd()
    os.chdir(tmp_path_factory.mktemp("session-cwd"))
    before = _checkout_entries()
    yield
    os.chdir(start)
    added = sorted(_checkout_entries() - before)
    assert not added, f"the test session left files in the checkout {CHECKOUT}: {added[:10]}"


@pytest.fixture(autouse=True)
def _own_working_folder(
    tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch
) -> object:
    """Each test runs in an empty working folder of its own, and leaves the checkout as it was.

    The README's quick start runs ``softmpc reproduce`` (which leaves ``results/``) and then
    the tests in the same clone, so a test must not depend on what the working folder holds
    (it starts in a new empty one) nor write into the checkout (it fails if it added a file
    or folder there). Tests reach the repository's files from their own path
    (``Path(__file__).resolve().parents[2]`` from a test in tests/<package>/).
    """
    monkeypatch.chdir(tmp_path_factory.mktemp("cwd"))
    before = _checkout_entries()
    yield
    added = sorted(_checkout_entries() - before)
    assert not added, f"the test left files in the checkout {CHECKOUT}: {added[:10]}"


def pytest_runtest_setup(item: pytest.Item) -> None:
    """Skip a ``wall_clock`` test when other processes already hold every core.

    Such a test runs a real-time loop against the simulated device in wall-clock time; its
    deadlines are only meaningful when the machine has a core for it (the 1-minute load
    average, the test run itself included, at most the number of cores). Set
    ``SOFTMPC_WALL_CLOCK_ANYWAY=1`` to run them regardless.
    """
    if item.get_closest_marker("wall_clock") is None:
        return
    load, cores = os.getloadavg()[0], os.cpu_count() or 1
    if load > cores and not os.environ.get("SOFTMPC_WALL_CLOCK_ANYWAY"):
        pytest.skip(
            f"real-time test on an overloaded machine: load average {load:.2f} > {cores} cores"
        )


@pytest.fixture
def rng() -> np.random.Generator:
    """A seeded random generator, so random cases are reproducible."""
    return np.random.default_rng(20261212)


def _is_resource_tracker(proc) -> bool:
    # multiprocessing starts one resource tracker per interpreter, on first use, and keeps
    # it (idle, shared by every later cluster) until the interpreter exits: it is not part
    # of any cluster.
    import psutil

    try:
        return "multiprocessing.resource_tracker" in " ".join(proc.cmdline())
    except psutil.NoSuchProcess:
        return False


def _running_children() -> set[int]:
    import psutil

    alive = set()
    for proc in psutil.Process().children(recursive=True):
        try:
            if proc.status() != psutil.STATUS_ZOMBIE and not _is_resource_tracker(proc):
                alive.add(proc.pid)
        except psutil.NoSuchProcess:
            pass
    return alive


@pytest.fixture
def no_leftover_processes():
    """Every process a test starts (cluster workers, nannies) has ended after the test.

    Use with ``pytestmark = pytest.mark.usefixtures("no_leftover_processes")``.
    """
    import time

    before = _running_children()
    yield
    deadline = time.monotonic() + 10.0
    while (extra := _running_children() - before) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert extra == set(), f"processes left running: {sorted(extra)}"
