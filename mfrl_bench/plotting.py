"""Figures and tables in the paper's style: mean ± std over seeds, shaded, samples on the x-axis.

Every number a figure shows also goes to a CSV beside it, and ``summary.md`` is written from the
same rounded strings as ``summary.csv``, so the two always agree.
"""

from __future__ import annotations

import csv
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mfrl_bench.tables import markdown_table

__all__ = [
    "on_grid",
    "save",
    "shaded",
    "shaded_ragged",
    "subplots",
    "write_csv",
    "write_summary",
]


def subplots(ncols: int = 1, nrows: int = 1, width: float = 5.0, height: float = 3.4) -> Any:
    """A matplotlib figure on the Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.rcParams.update({"font.size": 8, "axes.grid": True, "grid.alpha": 0.3})
    return plt.subplots(nrows, ncols, figsize=(width * ncols, height * nrows), squeeze=False)


def save(fig: Any, path: Path) -> None:
    """Save a PNG small enough for the docs (< 150 KB) and close the figure."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def on_grid(
    xs: Sequence[NDArray[Any]], ys: Sequence[NDArray[Any]], n: int = 100
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Runs sampled at different x, resampled on one grid (last value held; NaN past a run's end).

    Args:
        xs: Per run, increasing x values (e.g. top-level samples), shape ``(m_r,)``.
        ys: Per run, the values at those x, shape ``(m_r,)``.
        n: Points on the common grid.

    Returns:
        The grid ``(n,)`` and the runs on it ``(runs, n)``.
    """
    x_max = max(float(np.max(x)) for x in xs)
    grid = np.linspace(0.0, x_max, n)
    out = np.full((len(xs), n), np.nan)
    for i, (x, y) in enumerate(zip(xs, ys, strict=True)):
        x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
        # the value at grid point g is the last recorded one with x <= g
        idx = np.searchsorted(x, grid, side="right") - 1
        ok = (idx >= 0) & (grid <= x[-1])
        out[i, ok] = y[idx[ok]]
    return grid, out


def shaded(ax: Any, x: NDArray[Any], runs: NDArray[Any], label: str, **kw: Any) -> None:
    """Plot the mean over runs (rows) with a ±1 std band."""
    with np.errstate(all="ignore"):
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            mean, std = np.nanmean(runs, axis=0), np.nanstd(runs, axis=0)
    (line,) = ax.plot(x, mean, label=f"{label} (n={len(runs)})", **kw)
    ax.fill_between(x, mean - std, mean + std, color=line.get_color(), alpha=0.2, lw=0)


def shaded_ragged(ax: Any, series: list[NDArray[Any]], label: str, **kw: Any) -> None:
    """`shaded` for runs of different lengths, each against its own index ``1, 2, …``; a run
    adds nothing past its end. Nothing is drawn when every run is empty."""
    length = max((len(s) for s in series), default=0)
    if not length:
        return
    runs = np.full((len(series), length), np.nan)
    for i, s in enumerate(series):
        runs[i, : len(s)] = s
    shaded(ax, np.arange(1, length + 1), runs, label, **kw)


def write_csv(
    path: Path, rows: Iterable[dict[str, Any]], fieldnames: Sequence[str] | None = None
) -> None:
    """Write dict rows (header: ``fieldnames``, else the first row's keys)."""
    rows = list(rows)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as f:
        if not rows and fieldnames is None:
            return
        writer = csv.DictWriter(f, fieldnames=list(fieldnames or rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def write_summary(
    out_dir: Path,
    title: str,
    rows: list[dict[str, str]],
    notes: Sequence[str] = (),
    figures: Sequence[str] = (),
    files: Sequence[str] = (),
) -> list[str]:
    """Write ``summary.csv`` and ``summary.md`` (a title, a table of ``rows``, notes, figures).

    ``rows`` hold strings already formatted with :func:`~mfrl_bench.tables.fmt`: both
    files show exactly them.

    Args:
        out_dir: The experiment's folder.
        title: The summary's heading.
        rows: The table.
        notes: Paragraphs after the table (markdown).
        figures: PNGs in ``out_dir`` to show, in order.
        files: The other files the analysis wrote in ``out_dir`` (CSVs).

    Returns:
        What an experiment's analysis returns: ``figures``, ``files``, then ``"summary.md"``.
    """
    write_csv(out_dir / "summary.csv", rows)
    lines = [f"# {title}", ""]
    if rows:
        lines += [markdown_table(rows), ""]
    lines += [f"{n}\n" for n in notes]
    lines += [f"![{Path(f).stem}]({f})\n" for f in figures]
    (out_dir / "summary.md").write_text("\n".join(lines))
    return [*figures, *files, "summary.md"]
