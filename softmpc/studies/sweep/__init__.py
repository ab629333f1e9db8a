"""Parameter sweeps and Monte Carlo studies of closed-loop runs, on Dask (``softmpc sweep``).

A :class:`Study` is a base scenario (arm, reference, controllers, integrator, simulated
time) plus axes: a grid over named parameters (:data:`PARAMETERS`) and/or Monte Carlo
draws from stated distributions (:data:`DISTRIBUTIONS`) with a seed. Every point builds
the plant (mismatched against the controllers' nominal model when a ``plant.*`` scale is
not 1), builds its controller through :data:`softmpc.controllers.CONTROLLERS`, runs
:func:`softmpc.simulate` and returns one row: the point's parameters, the metrics of
:func:`softmpc.compute_metrics`, a status (``"ok"`` or ``"failed"``) and the error.

The modules, one concept each:

* :mod:`.parameters`: what a study can vary (plant scales, the simulation's step and
  integrator, every registered controller's real-valued settings);
* :mod:`.distributions`: what Monte Carlo parameters are drawn from;
* :mod:`.study`: the validated study and its points; :mod:`.study_file`: reading it from
  TOML (format in docs/sweeps.md);
* :mod:`.controllers`: a point's controller settings and build, through the registry;
* :mod:`.point`: one simulation, one row; a chunk of points run together (the Dask task);
* :mod:`.runner`: serial, local-cluster and scheduler runs; :mod:`.journal`: resume;
* :mod:`.table`, :mod:`.summary`, :mod:`.plots`, :mod:`.report`: what a study writes;
* :mod:`.throughput`: the serial vs cluster benchmark.

Importing this package imports neither Dask, PyArrow nor Matplotlib: each is imported
by the function that needs it (:mod:`.dependencies`).
"""

from softmpc.studies.sweep.controllers import build_controller, controller_settings
from softmpc.studies.sweep.distributions import DISTRIBUTIONS, Distribution
from softmpc.studies.sweep.journal import JOURNAL_NAME, read_journal
from softmpc.studies.sweep.parameters import PARAMETERS, ParameterValue, SweepParameter
from softmpc.studies.sweep.plots import plot_distributions, plot_heatmap
from softmpc.studies.sweep.point import (
    STATUS_FAILED,
    STATUS_OK,
    SWEEP_METRICS,
    run_point,
    run_points,
)
from softmpc.studies.sweep.report import write_outputs
from softmpc.studies.sweep.runner import (
    SweepOutcome,
    check_scheduler_address,
    check_workers,
    chunk_size,
    iter_rows,
    local_cluster,
    run_study,
)
from softmpc.studies.sweep.study import Study, StudyPoint
from softmpc.studies.sweep.study_file import load_study, study_from_mapping
from softmpc.studies.sweep.summary import summarize, summary_markdown
from softmpc.studies.sweep.table import write_table
from softmpc.studies.sweep.throughput import benchmark_throughput

__all__ = [
    "DISTRIBUTIONS",
    "JOURNAL_NAME",
    "PARAMETERS",
    "STATUS_FAILED",
    "STATUS_OK",
    "SWEEP_METRICS",
    "Distribution",
    "ParameterValue",
    "Study",
    "StudyPoint",
    "SweepOutcome",
    "SweepParameter",
    "benchmark_throughput",
    "build_controller",
    "check_scheduler_address",
    "check_workers",
    "chunk_size",
    "controller_settings",
    "iter_rows",
    "load_study",
    "local_cluster",
    "plot_distributions",
    "plot_heatmap",
    "read_journal",
    "run_point",
    "run_points",
    "run_study",
    "study_from_mapping",
    "summarize",
    "summary_markdown",
    "write_outputs",
    "write_table",
]
