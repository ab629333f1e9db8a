"""Everything a finished study writes into its output folder besides the journal.

| file | content |
|---|---|
| ``table.csv``, ``table.parquet`` | :func:`~softmpc.studies.sweep.table.write_table` |
| ``summary.json``, ``summary.md`` | :func:`~softmpc.studies.sweep.summary.summarize` |
| ``heatmap.png`` | a 2-D grid: :func:`~softmpc.studies.sweep.plots.plot_heatmap` |
| ``distributions.png`` | Monte Carlo: :func:`~softmpc.studies.sweep.plots.plot_distributions` |
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from os import PathLike
from pathlib import Path
from typing import TYPE_CHECKING, Any

from softmpc._atomic import staged_file
from softmpc.studies.sweep.plots import heatmap_metric, plot_distributions, plot_heatmap
from softmpc.studies.sweep.summary import summarize, summary_markdown
from softmpc.studies.sweep.table import write_table

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from softmpc.studies.sweep.study import Study

__all__ = ["write_outputs"]


def write_outputs(
    study: Study, rows: Sequence[Mapping[str, Any]], out_dir: str | PathLike[str]
) -> dict[str, Path]:
    """Write table (CSV, Parquet), summary (JSON, Markdown) and figures into ``out_dir``.

    Each file is staged and moved into place whole.

    Returns:
        The files written, by kind (``table_csv``, ``table_parquet``, ``summary_json``,
        ``summary_md``, ``heatmap``, ``distributions``).

    Raises:
        MissingDependencyError: pyarrow (the sweep extra) is not installed.
    """
    out = Path(out_dir)
    files = write_table(study, rows, out)
    summary = summarize(study, rows)
    texts = {
        "summary_json": ("summary.json", json.dumps(summary, indent=2) + "\n"),
        "summary_md": ("summary.md", summary_markdown(summary)),
    }
    for kind, (name, text) in texts.items():
        with staged_file(out / name) as tmp:
            tmp.write_text(text, encoding="utf-8")
        files[kind] = out / name
    metric = heatmap_metric(study, rows)
    if len(study.grid) == 2 and metric is not None:
        files["heatmap"] = _save(plot_heatmap(study, rows, metric), out / "heatmap.png")
    if study.samples and metric is not None:
        files["distributions"] = _save(plot_distributions(study, rows), out / "distributions.png")
    return files


def _save(fig: Figure, path: Path) -> Path:
    # Imported here: softmpc.analysis.plots imports matplotlib, which drawing the figure
    # has already required (with the install hint when it is missing).
    from softmpc.analysis.plots import save_figure

    return save_figure(fig, path)
