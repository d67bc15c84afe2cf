"""A sweep's tables and figure: ``runs.parquet`` (one row per run), ``summary.csv`` (per
variant and metric: mean, std, median and a 95% bootstrap interval of the mean),
``paired.csv`` (each variant minus the paper's, seed by seed) and ``comparison.png`` (box
plots per variant); ``hetcov sweep --compare`` prints the tables."""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from robotarium_shim.app.atomic import replacing

#: Per-step lists and text that have no column (the cost is in ``final_cost``).
NOT_COLUMNS = ("cost", "robotarium_report", "scenario", "seed", "steps", "lost_robots")
#: Columns that vary from run to run of the same task: timings and where it ran.
TIMING_COLUMNS = ("seconds", "worker", "step_time_ms.median", "step_time_ms.p95",
                  "step_time_ms.max")  # fmt: skip
#: The metrics of comparison.png and of the terminal table: column, title, reference line.
#: Titles name their window as ``{final}`` / ``{nees}``: the runs' own (metric_windows).
HEADLINE = (
    ("final_rmse.mean", "final RMSE (m), {final}", None),
    ("nees.mean", "position NEES, {nees} (2 = consistent)", 2.0),
    ("within_2sigma.mean", "share within ±2σ, {nees} (0.954 = consistent)", 0.954),
    ("final_cost", "cost (17), mean of the {final}", None),
    ("safety_filter.barrier_steps", "safety-filter interventions (steps a barrier binds)", None),
    ("min_pairwise_distance", "closest pair of points over the run (m)", None),
)
#: The variant the others are compared with, seed by seed, in ``paired.csv``.
BASELINE = "paper"
BOOTSTRAP_RESAMPLES = 2000
BOOTSTRAP_SEED = 0
SUMMARY_FIELDS = ("scenario", "variant", "parameters", "metric", "n", "mean", "std", "median",
                  "ci_low", "ci_high")  # fmt: skip


def flatten_metrics(metrics: Mapping[str, Any]) -> dict[str, Any]:
    """One row of a run's ``metrics.json``: scalars as they are, tables of scalars as
    ``table.key``, per-target lists as ``name.t1, name.t2, ...`` and their ``name.mean``,
    per-robot records as ``per_robot.r1.field``, ``lost_robots`` as a count."""
    row: dict[str, Any] = {}
    for key, value in metrics.items():
        if key == "lost_robots":
            row["lost_robots"] = len(value)
        elif key in NOT_COLUMNS:
            continue
        elif key == "per_robot":
            for robot in value:
                for field, v in robot.items():
                    if field != "robot":
                        row[f"per_robot.r{robot['robot']}.{field}"] = v
        elif isinstance(value, Mapping):
            row |= {f"{key}.{k}": v for k, v in value.items()}
        elif isinstance(value, list):
            row |= {f"{key}.t{n + 1}": v for n, v in enumerate(value)}
            numbers = [v for v in value if isinstance(v, (int, float))]
            row[f"{key}.mean"] = float(np.mean(numbers)) if numbers else None
        else:
            row[key] = value
    return row


def collect_rows(out: Path, tasks: Iterable) -> list[dict[str, Any]]:
    """The rows of the tasks that have a record in ``out/runs``, in task order."""
    rows = []
    for task in tasks:
        folder = out / "runs" / task.run_id
        try:
            record = json.loads((folder / "run.json").read_text(encoding="utf-8"))
        except (OSError, ValueError):
            continue
        try:
            metrics = json.loads((folder / "metrics.json").read_text(encoding="utf-8"))
        except (OSError, ValueError):
            metrics = {}
        record.pop("traceback", None)
        rows.append(record | flatten_metrics(metrics) | {"error": record.get("error")})
    return rows


def write_parquet(path: Path, rows: Sequence[Mapping[str, Any]]) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    columns = list(dict.fromkeys(k for row in rows for k in row))
    mixed = set()  # columns whose values Arrow cannot hold in one type (a grid of "auto", 0.8)
    for column in columns:
        kinds = {type(row.get(column)) for row in rows} - {type(None)}
        if len(kinds) > 1 and not kinds <= {int, float}:
            mixed.add(column)
    table = pa.Table.from_pylist(
        [{k: _text(row.get(k)) if k in mixed else row.get(k) for k in columns} for row in rows]
    )
    with replacing(path) as tmp:
        pq.write_table(table, tmp)


def _text(v: Any) -> str | None:
    return None if v is None else str(v)


def bootstrap_interval(
    values: Sequence[float], rng: np.random.Generator, resamples: int = BOOTSTRAP_RESAMPLES
) -> tuple[float, float]:
    """The 95% percentile-bootstrap interval of the mean of ``values``."""
    x = np.asarray(values, dtype=np.float64)
    means = x[rng.integers(0, x.size, size=(resamples, x.size))].mean(axis=1)
    low, high = np.percentile(means, [2.5, 97.5])
    return float(low), float(high)


def group_label(row: Mapping[str, Any]) -> tuple[str, str, str]:
    """(scenario, variant, parameters) of a row; parameters as ``key=value`` text."""
    params = " ".join(f"{k[6:]}={row[k]}" for k in sorted(row) if k.startswith("param."))
    return str(row["scenario"]), str(row["variant"]), params


def summarize(rows: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """One summary line per group and numeric metric, over the group's completed runs."""
    groups: dict[tuple[str, str, str], list[Mapping[str, Any]]] = {}
    for row in rows:
        groups.setdefault(group_label(row), []).append(row)
    skip = {"run_id", "scenario", "variant", "seed", "steps", "completed", *TIMING_COLUMNS}
    lines = []
    for (scenario, variant, params), members in groups.items():
        done = [r for r in members if r.get("completed")]
        columns = dict.fromkeys(k for r in done for k in r if k not in skip)
        lines.append(_line(scenario, variant, params, "runs_failed", [len(members) - len(done)]))
        for column in columns:
            values = [r.get(column) for r in done]
            numbers = [float(v) for v in values if _is_number(v)]
            if numbers:
                lines.append(_line(scenario, variant, params, column, numbers))
    return lines


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v)


def _line(scenario: str, variant: str, params: str, metric: str, values: list[float]) -> dict:
    x = np.asarray(values)
    low, high = bootstrap_interval(x, np.random.default_rng(BOOTSTRAP_SEED))
    return {
        "scenario": scenario, "variant": variant, "parameters": params, "metric": metric,
        "n": int(x.size), "mean": float(x.mean()),
        "std": float(x.std(ddof=1)) if x.size > 1 else 0.0,
        "median": float(np.median(x)), "ci_low": low, "ci_high": high,
    }  # fmt: skip


def paired_differences(
    rows: Sequence[Mapping[str, Any]], baseline: str = BASELINE
) -> list[dict[str, Any]]:
    """For each group but the baseline variant's and each headline metric: the mean, std,
    median and bootstrap interval of ``value - baseline value`` over the seeds where the
    group and the baseline variant (same scenario, same parameters) both completed. A seed
    draws the same target paths and prior for every variant (``world_streams``), so pairing
    removes most of the seed-to-seed spread."""
    done = [r for r in rows if r.get("completed")]
    base = {(group_label(r)[0], group_label(r)[2], r["seed"]): r for r in done
            if r["variant"] == baseline}  # fmt: skip
    groups: dict[tuple[str, str, str], list[Mapping[str, Any]]] = {}
    for row in done:
        if row["variant"] != baseline:
            groups.setdefault(group_label(row), []).append(row)
    lines = []
    for (scenario, variant, params), members in groups.items():
        for column, _, _ in HEADLINE:
            diffs = [
                float(r[column]) - float(b[column])
                for r in members
                if (b := base.get((scenario, params, r["seed"]))) is not None
                and _is_number(r.get(column))
                and _is_number(b.get(column))
            ]
            if diffs:
                lines.append(_line(scenario, variant, params, column, diffs))
    return lines


def write_summary_csv(path: Path, lines: Sequence[Mapping[str, Any]]) -> None:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=SUMMARY_FIELDS, lineterminator="\n")
    writer.writeheader()
    for line in lines:
        writer.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in line.items()})
    with replacing(path) as tmp:
        tmp.write_text(buffer.getvalue(), encoding="utf-8")


def read_summary_csv(path: Path) -> list[dict[str, Any]]:
    with path.open(encoding="utf-8", newline="") as f:
        lines = list(csv.DictReader(f))
    for line in lines:
        line["n"] = int(line["n"])
        for k in ("mean", "std", "median", "ci_low", "ci_high"):
            line[k] = float(line[k])
    return lines


def write_comparison_figure(path: Path, rows: Sequence[Mapping[str, Any]]) -> None:
    """:func:`comparison_figure` written to ``path`` (atomically)."""
    import matplotlib.pyplot as plt

    fig = comparison_figure(rows)
    with replacing(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)


def comparison_figure(rows: Sequence[Mapping[str, Any]]):
    """Box plots of the headline metrics, one box per group (variant), over its completed
    runs; each box's run count under its label; each title names the steps it was taken
    over (the runs' own windows, :func:`headline_windows`)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    done = [r for r in rows if r.get("completed")]
    labels = list(dict.fromkeys(_short(group_label(r)) for r in rows))
    windows = headline_windows(done)
    fig, axes = plt.subplots(2, 3, figsize=(15, 8.5), layout="constrained")
    for ax, (column, title, reference) in zip(axes.flat, HEADLINE, strict=True):
        title = title.format(**windows)
        data = [
            [float(r[column]) for r in done if _short(group_label(r)) == g and _is_number(r.get(column))]
            for g in labels
        ]  # fmt: skip
        positions = [k for k, d in enumerate(data) if d]
        if positions:
            ax.boxplot([data[k] for k in positions], positions=positions, widths=0.6,
                       medianprops={"color": "#c0392b"})  # fmt: skip
        ax.set_xticks(range(len(labels)))
        ax.set_xticklabels([f"{g}\n(n={len(d)})" for g, d in zip(labels, data, strict=True)],
                           rotation=35, ha="right", fontsize=8)  # fmt: skip
        if reference is not None:
            ax.axhline(reference, color="#555", ls="--", lw=1)
        if column == "nees.mean" and positions:
            ax.set_yscale("log")
        ax.set_title(title, fontsize=10)
        ax.grid(axis="y", alpha=0.3)
    fig.suptitle(f"{len(done)} completed runs ({len(rows) - len(done)} failed)")
    return fig


def headline_windows(rows: Sequence[Mapping[str, Any]]) -> dict[str, str]:
    """The windows the headline metrics of ``rows`` were taken over (``metric_windows`` of
    their steps; several, joined, when the runs differ in length)."""
    from robotarium_shim.app.experiment import metric_windows

    lengths = sorted({int(r["steps"]) for r in rows if _is_number(r.get("steps"))})
    found = [metric_windows(k) for k in lengths] or [metric_windows(FULL_LENGTH)]
    return {key: " or ".join(dict.fromkeys(w[key] for w in found)) for key in found[0]}


#: The run length the titles assume when no run finished (the shipped specs' 1000 steps).
FULL_LENGTH = 1000


def _short(label: tuple[str, str, str]) -> str:
    """A group's name in the figure and the table (the paper scenario's name left out)."""
    scenario, variant, params = label
    return " ".join(x for x in (scenario if scenario != "paper" else "", variant, params) if x)


def write_outputs(out: Path, tasks: Iterable) -> list[dict[str, Any]]:
    """``runs.parquet``, ``summary.csv`` and ``comparison.png`` from the run folders."""
    rows = collect_rows(out, tasks)
    if not rows:
        return rows
    write_parquet(out / "runs.parquet", rows)
    write_summary_csv(out / "summary.csv", summarize(rows))
    write_summary_csv(out / "paired.csv", paired_differences(rows))
    write_comparison_figure(out / "comparison.png", rows)
    return rows


def comparison_table(lines: Sequence[Mapping[str, Any]]) -> str:
    """The headline metrics per group as plain text: mean [95% interval]."""
    groups = list(dict.fromkeys((ln["scenario"], ln["variant"], ln["parameters"]) for ln in lines))
    present = {ln["metric"] for ln in lines}
    metrics = [m for m in ("runs_failed", *(c for c, _, _ in HEADLINE)) if m in present]
    cells = {(g, m): "" for g in groups for m in metrics}
    counts: dict[tuple[str, str, str], int] = {}
    for ln in lines:
        g = (ln["scenario"], ln["variant"], ln["parameters"])
        if ln["metric"] == "runs_failed":
            cells[(g, "runs_failed")] = f"{ln['mean']:.0f}"
        elif ln["metric"] in metrics:
            cells[(g, ln["metric"])] = _cell(ln)
            counts[g] = max(counts.get(g, 0), ln["n"])
    header = ["group", "runs", *metrics]
    table = [header] + [
        [_short(g), str(counts.get(g, 0)), *(cells[(g, m)] for m in metrics)] for g in groups
    ]
    widths = [max(len(row[k]) for row in table) for k in range(len(header))]
    text = [" | ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)) for row in table]
    text.insert(1, "-+-".join("-" * w for w in widths))
    return "\n".join(text)


def _cell(line: Mapping[str, Any]) -> str:
    return f"{_fmt(line['mean'])} [{_fmt(line['ci_low'])}, {_fmt(line['ci_high'])}]"


def _fmt(v: float) -> str:
    return f"{v:.3g}" if abs(v) < 1000 else f"{v:.0f}"
