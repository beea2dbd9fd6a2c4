"""A sweep's summary: per group (the spec's group_by axes), the number of runs, the share that left
the lane (metrics.json `left_lane`) and the share of each status (completed, off_road, diverged,
timeout, interrupted, controller_failed, and error for a row that could not run), and mean, std
(sample, n - 1), min and max of each listed metric over the runs that produced it; as summary.csv
and summary.md. Figures (matplotlib, Agg): a metric's mean ± std against one axis with one line per
controller, and a metric's mean as a heat map over two axes with one panel per controller.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path as FilePath
from typing import Any

import numpy as np

from rcvsim.loop.metrics import STATUSES
from rcvsim.studies.sweep.spec import Figure, SweepSpec
from rcvsim.studies.sweep.table import csv_text
from rcvsim.util.files import save_figure_atomic, write_text_atomic
from rcvsim.util.provenance import provenance_line

STATS = ("mean", "std", "min", "max")
# Every run status (rcvsim.loop.metrics.STATUSES, then a row that could not run: error) has its own
# column, so the status columns of a group add up to 100 %; left_lane is not a status (a run can
# complete and still have left its lane) and sits beside completed.
STATUS_SHARES = (*STATUSES, "error")
SHARES = ("completed", "left_lane", *(s for s in STATUS_SHARES if s != "completed"))


def summarise(lines: Sequence[dict], *, spec: SweepSpec) -> list[dict[str, Any]]:
    """One dict per group, groups in order of their first row; lines: rcvsim.studies.sweep.table.table_rows."""
    groups: dict[tuple, list[dict]] = {}
    for line in lines:
        groups.setdefault(tuple(_key(line[a]) for a in spec.group_by), []).append(line)
    out = []
    for lines in groups.values():
        n = len(lines)
        summary = {a: lines[0][a] for a in spec.group_by}
        summary["runs"] = n
        for share in SHARES:
            summary[f"{share}_share"] = (sum(bool(line["left_lane"]) for line in lines) / n if share == "left_lane"
                                         else sum(line["status"] == share for line in lines) / n)
        for metric in spec.metrics:
            values = _values(lines, metric)
            summary.update(zip((f"{metric}_{s}" for s in STATS), _stats(values)))
            summary[f"{metric}_n"] = len(values)
        out.append(summary)
    return out


def _key(value: Any) -> Any:
    return repr(value) if isinstance(value, (list, dict)) else value


def _finite(values) -> np.ndarray:
    numbers = np.array([float(v) for v in values if v is not None], dtype=float)
    return numbers[np.isfinite(numbers)]


def _stats(values: np.ndarray) -> tuple[float | None, ...]:
    if not len(values):
        return (None,) * 4
    std = float(np.std(values, ddof=1)) if len(values) > 1 else None
    return float(np.mean(values)), std, float(np.min(values)), float(np.max(values))


def summary_columns(spec: SweepSpec) -> list[str]:
    columns = [*spec.group_by, "runs", *(f"{s}_share" for s in SHARES)]
    for metric in spec.metrics:
        columns += [f"{metric}_{s}" for s in STATS] + [f"{metric}_n"]
    return columns


def summary_csv(summary: Sequence[dict], *, spec: SweepSpec) -> str:
    return csv_text(summary_columns(spec), summary)


def _fmt(value: Any, digits: int = 4) -> str:
    if value is None:
        return "–"
    if isinstance(value, float):
        return f"{value:.{digits}g}"
    return str(value)


def summary_markdown(summary: Sequence[dict], *, spec: SweepSpec, total: int, provenance: str) -> str:
    """summary.md; provenance: its provenance line (sweep_provenance)."""
    lines = [f"# Sweep of {FilePath(spec.scenario).name}", "", provenance, "",
             f"{total} runs; axes: {', '.join(f'{n} ({len(v)})' for n, v in spec.axes)}; "
             f"grouped by {', '.join(spec.group_by) or 'nothing (one group)'}. "
             f"Per status the share of the group's runs (the status columns add up to 100 %; "
             f"left lane: ε beyond the lane, whatever the status). "
             f"Each metric: mean ± std (sample) [min, max] over the runs that produced it.", ""]
    head = [*spec.group_by, "runs", *(s.replace("_", " ") for s in SHARES), *spec.metrics]
    lines.append("| " + " | ".join(head) + " |")
    lines.append("|" + "---|" * len(head))
    for group in summary:
        cells = [_fmt(group[a]) for a in spec.group_by] + [str(group["runs"])]
        cells += [f"{100 * group[f'{s}_share']:.0f} %" for s in SHARES]
        for metric in spec.metrics:
            mean, std, low, high = (group[f"{metric}_{s}"] for s in STATS)
            cells.append("–" if mean is None else
                         f"{_fmt(mean)} ± {_fmt(std)} [{_fmt(low)}, {_fmt(high)}]")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def sweep_provenance(*, spec: SweepSpec, out_dir: FilePath) -> str:
    """summary.md's provenance line: the sweep's command line, the commit (two git calls), the
    versions. run_sweep makes it before the rows, while the workers' fork server still imports,
    not after the last row, where the whole command waited for git."""
    return provenance_line(f"python -m rcvsim sweep {_shown_path(spec.source)} --out {_shown_path(out_dir)}")


def write_report(lines: Sequence[dict], *, spec: SweepSpec, out_dir: FilePath, provenance: str) -> list[str]:
    """Write summary.csv, summary.md and the spec's figures from the table's lines
    (rcvsim.studies.sweep.table.table_rows, one a row); return the names written.
    provenance: summary.md's provenance line (sweep_provenance)."""
    summary = summarise(lines, spec=spec)
    write_text_atomic(out_dir / "summary.csv", summary_csv(summary, spec=spec))
    write_text_atomic(out_dir / "summary.md",
                      summary_markdown(summary, spec=spec, total=len(lines), provenance=provenance))
    written = ["summary.csv", "summary.md"]
    for figure in spec.figures:
        name = (f"heat_{figure.metric}_{figure.x}_{figure.y}.png" if figure.y
                else f"{figure.metric}_vs_{figure.x}.png")
        write_figure(lines, figure, out_dir / name, spec=spec)
        written.append(name)
    return written


def _shown_path(path: FilePath) -> str:
    """The path relative to the working directory where it lies below it (as a user typed it)."""
    try:
        return str(FilePath(path).resolve().relative_to(FilePath.cwd()))
    except ValueError:
        return str(path)


def _controllers(lines: Sequence[dict], spec: SweepSpec) -> list[str]:
    if "controller" not in spec.axis_names:
        return [spec.controller]
    return list(dict.fromkeys(line["controller"] for line in lines))


def _controller_of(line: dict, spec: SweepSpec) -> str:
    return line.get("controller", spec.controller)


def _axis_order(spec: SweepSpec, name: str) -> list:
    values = list(dict(spec.axes)[name])
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        return sorted(values)
    return values


def _values(lines: Sequence[dict], metric: str) -> np.ndarray:
    return _finite([line[metric] for line in lines if line["status"] != "error"])


def _cells(lines: Sequence[dict], figure: Figure, spec: SweepSpec) -> dict[tuple, list[dict]]:
    """The lines by (controller, x, y) (y None for a line figure), each cell's in table order."""
    cells: dict[tuple, list[dict]] = {}
    for line in lines:
        y = None if figure.y is None else _key(line[figure.y])
        cells.setdefault((_controller_of(line, spec), _key(line[figure.x]), y), []).append(line)
    return cells


def write_figure(lines: Sequence[dict], figure: Figure, path: FilePath, *, spec: SweepSpec) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    controllers = _controllers(lines, spec)
    xs = _axis_order(spec, figure.x)
    numeric_x = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in xs)
    positions = xs if numeric_x else list(range(len(xs)))
    cells = _cells(lines, figure, spec)
    if figure.y is None:
        fig, ax = plt.subplots(figsize=(7, 4.5), constrained_layout=True)
        for i, controller in enumerate(controllers):
            means, stds = [], []
            for x in xs:
                values = _values(cells.get((controller, _key(x), None), []), figure.metric)
                means.append(float(np.mean(values)) if len(values) else math.nan)
                stds.append(float(np.std(values, ddof=1)) if len(values) > 1 else 0.0)
            ax.errorbar(positions, means, yerr=stds, marker="o", capsize=3, color=f"C{i}", label=controller)
        if not numeric_x:
            ax.set_xticks(positions, [str(x) for x in xs])
        ax.set_xlabel(figure.x)
        ax.set_ylabel(f"{figure.metric} (mean ± std)")
        ax.grid(alpha=0.3)
        ax.legend()
    else:
        ys = _axis_order(spec, figure.y)
        fig, axes = plt.subplots(1, len(controllers), figsize=(4.5 * len(controllers) + 1, 4),
                                 constrained_layout=True, squeeze=False)
        grids = []
        for controller in controllers:
            grid = np.full((len(ys), len(xs)), math.nan)
            for r, y in enumerate(ys):
                for c, x in enumerate(xs):
                    values = _values(cells.get((controller, _key(x), _key(y)), []), figure.metric)
                    if len(values):
                        grid[r, c] = float(np.mean(values))
            grids.append(grid)
        finite = np.concatenate([g[np.isfinite(g)] for g in grids]) if grids else np.zeros(0)
        vmin, vmax = (float(finite.min()), float(finite.max())) if len(finite) else (0.0, 1.0)
        for ax, controller, grid in zip(axes[0], controllers, grids):
            image = ax.imshow(grid, origin="lower", aspect="auto", vmin=vmin, vmax=vmax, cmap="viridis")
            ax.set_xticks(range(len(xs)), [_fmt(x, 3) for x in xs], rotation=45)
            ax.set_yticks(range(len(ys)), [_fmt(y, 3) for y in ys])
            ax.set_xlabel(figure.x)
            ax.set_ylabel(figure.y)
            ax.set_title(controller)
        fig.colorbar(image, ax=axes[0].tolist(), label=f"{figure.metric} (mean)")
    fig.suptitle(f"{FilePath(spec.scenario).name}: {figure.metric}")
    save_figure_atomic(fig, path, dpi=110)
    plt.close(fig)
