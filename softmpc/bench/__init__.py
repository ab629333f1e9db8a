"""``softmpc bench``: the performance measurements, their targets and their report.

:func:`run_benchmarks` measures everything in one process and checks :data:`TARGETS`;
:func:`format_table` renders the results as Markdown and :func:`write_json` writes them.
The modules, by concept: :mod:`.settings` (how long to measure), :mod:`.timing` (how a
figure is timed), :mod:`.measurements` (per-call figures), :mod:`.scenarios` (the
closed-loop ramp runs), :mod:`.targets`, :mod:`.report`, :mod:`.machine`,
:mod:`.sympy_baseline` (the closed-form baseline) and :mod:`.runner` (one run).
"""

from softmpc.bench.machine import machine_info
from softmpc.bench.report import format_table, write_json
from softmpc.bench.runner import run_benchmarks
from softmpc.bench.settings import BenchSettings, settings_for
from softmpc.bench.targets import TARGETS, Target
from softmpc.bench.timing import time_call, time_runs, time_steps

__all__ = [
    "TARGETS",
    "BenchSettings",
    "Target",
    "format_table",
    "machine_info",
    "run_benchmarks",
    "settings_for",
    "time_call",
    "time_runs",
    "time_steps",
    "write_json",
]
