"""Studies built on the library (layer 7): one folder per study, one registry, one reproduction.

Every study is a folder (``paper/``, ``extended/``, ``actuation/``, ``nmpc/``, ``hybrid/``,
``tendons/``)
that registers itself in :data:`STUDIES` (``registry``); :func:`reproduce`
(``reproduction``) runs the chosen ones into one folder, as ``softmpc reproduce`` does.
``grid`` holds the one timed run grid and the runs a reproduction's studies share; ``run``
one closed-loop run by name (``softmpc run``); ``sweep/`` parameter sweeps (``softmpc
sweep``), outside the registry.

The imports below register the studies in the order ``softmpc reproduce`` runs them and
``metrics.md`` shows them; a new study is its folder and one import at the end.
"""

# isort: off
from softmpc.studies import paper  # noqa: F401  (registers the study)
from softmpc.studies import extended  # noqa: F401
from softmpc.studies import actuation  # noqa: F401
from softmpc.studies import nmpc  # noqa: F401
from softmpc.studies import hybrid  # noqa: F401
from softmpc.studies import tendons  # noqa: F401

# isort: on
from softmpc.studies.registry import (
    REPRODUCE,
    STUDIES,
    Study,
    StudyContext,
    StudyRegistry,
    StudySettings,
)
from softmpc.studies.reproduction import ReproductionReport, chosen_studies, reproduce, step_count

__all__ = [
    "REPRODUCE",
    "STUDIES",
    "ReproductionReport",
    "Study",
    "StudyContext",
    "StudyRegistry",
    "StudySettings",
    "chosen_studies",
    "reproduce",
    "step_count",
]
