"""Draw and tabulate bench/step.py's JSON: the controller step against the team size.

Interface (what docs/regenerate.py calls)::

    python bench/step.py --json-out step.json
    python bench/plot_step.py step.json docs/step_scaling.png   # prints the table

``plot_step.py JSON PNG`` writes the figure (log-log: step median and p95 and the coverage
median per target count, the Robotarium's 33 ms control period, and the rps certificate
alone, the bench's anchor) and prints the README's scaling table as Markdown on stdout
(one row per (N, targets), times in ms, as bench/step.py measured them); ``--no-figure``
prints the table only.  The same two things are importable: :func:`draw` and
:func:`markdown_table` take the JSON's ``results`` rows.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

PERIOD_MS = 33.0
COLUMNS = (
    ("N", "n"),
    ("targets", "targets"),
    ("step median", "step_median_ms"),
    ("step p95", "step_p95_ms"),
    ("Kalman", "kalman_median_ms"),
    ("coverage", "coverage_median_ms"),
    ("QP", "qp_median_ms"),
    ("rps certificate (anchor)", "anchor_median_ms"),
)


def _cell(value: object) -> str:
    if value is None:
        return "not timed"
    if isinstance(value, int):
        return str(value)
    v = float(value)  # type: ignore[arg-type]
    return f"{v:.2f}" if v < 10 else f"{v:.1f}"


def markdown_table(rows: list[dict]) -> str:
    """The README's scaling table: one row per (N, targets), sorted, times in ms."""
    lines = ["| " + " | ".join(h for h, _ in COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    for r in sorted(rows, key=lambda r: (r["n"], r["targets"])):
        lines.append("| " + " | ".join(_cell(r[k]) for _, k in COLUMNS) + " |")
    return "\n".join(lines)


def draw(rows: list[dict], png: Path, note: str = "") -> None:
    """The log-log figure of the module docstring, written to ``png`` (``note``: added to
    the title, e.g. the machine's load during the run)."""
    fig, ax = plt.subplots(figsize=(7, 4.5), dpi=150)
    markers = {2: "o", 10: "s"}
    for m in sorted({r["targets"] for r in rows}):
        sel = sorted((r for r in rows if r["targets"] == m), key=lambda r: r["n"])
        n = np.array([r["n"] for r in sel])
        mk = markers.get(m, "^")
        ax.plot(n, [r["step_median_ms"] for r in sel], "-" + mk, label=f"step median, {m} targets")
        ax.plot(
            n, [r["step_p95_ms"] for r in sel], ":" + mk, alpha=0.6, label=f"step p95, {m} targets"
        )
        ax.plot(n, [r["coverage_median_ms"] for r in sel], "--" + mk, alpha=0.6, lw=0.8,
                label=f"coverage (16)-(38) median, {m} targets")  # fmt: skip
    first = min(r["targets"] for r in rows)
    anchor = sorted(
        {
            (r["n"], r["anchor_median_ms"])
            for r in rows
            if r["targets"] == first and r["anchor_median_ms"] is not None
        }
    )
    if anchor:
        ax.plot([a[0] for a in anchor], [a[1] for a in anchor], "k-x", lw=1,
                label="rps barrier certificate alone (anchor)")  # fmt: skip
    ax.axhline(PERIOD_MS, color="r", lw=1)
    ax.set_xscale("log")
    ax.set_yscale("log")
    x0 = min(r["n"] for r in rows)
    ax.text(x0 * 1.15, PERIOD_MS * 1.08, "33 ms: one Robotarium period", color="r", fontsize=8)
    ax.set_xlabel("robots N")
    ax.set_ylabel("time per control step (ms)")
    title = "CoverageTracker.step in closed loop on the swarm scenarios (bench/step.py)"
    ax.set_title(title + (f"\n{note}" if note else ""), fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("json", type=Path, help="bench/step.py's output (--json-out)")
    parser.add_argument("png", type=Path, nargs="?", default=Path("docs/step_scaling.png"),
                        help="the figure to write (default docs/step_scaling.png)")  # fmt: skip
    parser.add_argument("--no-figure", action="store_true", help="print the table only")
    args = parser.parse_args(argv)
    data = json.loads(args.json.read_text())
    rows = data["results"]
    if not rows:
        print(f"{args.json}: no results", file=sys.stderr)
        return 1
    if not args.no_figure:
        load = data.get("load_before")
        note = f"{data.get('date', '')}, 1-minute load {load[0]:.1f} before the run" if load else ""
        draw(rows, args.png, note)
        print(f"wrote {args.png}", file=sys.stderr)
    print(markdown_table(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
