"""`darlei compare`: write the comparison of runs (its figures and its page) into one folder."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from darlei.analysis import compare_html, compare_plots
from darlei.analysis.compare import compare_runs, config_differences
from darlei.analysis.rundata import RunData
from darlei.io import write_text


def build_comparison(runs: Sequence[RunData], out_dir: Path) -> Path:
    """Write out_dir/figures/* and out_dir/index.html comparing `runs`; the page's path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    compared = compare_runs(runs)
    figures = compare_plots.write_figures(compared, out)
    page = compare_html.page(compared, config_differences(runs), figures)
    return write_text(out / "index.html", page)
