"""How long each measurement of ``softmpc bench`` runs: the full bench and ``--quick``."""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

from softmpc._validation import positive, positive_int

__all__ = ["BenchSettings", "settings_for"]


@dataclass(frozen=True)
class BenchSettings:
    """How long each measurement runs.

    Attributes:
        repeats: timed repeats of each per-call figure (the median is reported).
        min_loop_time: each repeat's loop of calls runs at least this long [s].
        controller_steps: individual controller calls timed for the median and p99.
        scenario_time: simulated time of the ramp scenario [s] (the paper's 3 s); the
            accuracy of a run is measured over all of it.
        scenario_repeats: timed runs of each compiled-backend scenario (median wall time);
            the NumPy-backend scenario runs once.
        sweep: also measure the sweep throughput (starts a 2-worker local Dask cluster).
        identification: also time ``softmpc.fit`` against a finite-difference fit over the
            NumPy backend (:mod:`softmpc.bench.identification`; minutes).

    Raises:
        InvalidParameterError: a count below 1 or a time that is not > 0.
    """

    repeats: int = 7
    min_loop_time: float = 0.02
    controller_steps: int = 2000
    scenario_time: float = 3.0
    scenario_repeats: int = 3
    sweep: bool = False
    identification: bool = False

    def __post_init__(self) -> None:
        for name in ("repeats", "controller_steps", "scenario_repeats"):
            positive_int(getattr(self, name), name)
        positive(self.min_loop_time, "min_loop_time", "s")
        positive(self.scenario_time, "scenario_time", "s")

    @classmethod
    def quick(cls) -> BenchSettings:
        """Short settings (a few seconds in all): for smoke tests and ``--quick``."""
        return cls(
            repeats=3,
            min_loop_time=0.005,
            controller_steps=300,
            scenario_time=0.3,
            scenario_repeats=1,
        )

    def as_dict(self) -> dict[str, object]:
        """The settings as a JSON-ready dict (field name -> value)."""
        return {field.name: getattr(self, field.name) for field in fields(self)}


def settings_for(
    quick: bool = False,
    repeats: int | None = None,
    sweep: bool = False,
    identification: bool = False,
) -> BenchSettings:
    """The settings of ``softmpc bench [--quick] [--repeats N] [--sweep] [--identification]``.

    Raises:
        InvalidParameterError: ``repeats`` < 1.
    """
    base = BenchSettings.quick() if quick else BenchSettings()
    if repeats is not None:
        base = replace(base, repeats=repeats)
    return replace(base, sweep=sweep, identification=identification)
