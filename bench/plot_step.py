"""Plot bench/step.py's JSON: the controller step against the team size, log-log, with the
Robotarium's 33 ms control period and the rps certificate (the anchor) alone.

    python bench/step.py > step.json && python bench/plot_step.py step.json docs/step_scaling.png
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


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("json", type=Path, help="bench/step.py's output")
    parser.add_argument("png", type=Path, help="the figure to write")
    args = parser.parse_args(argv)
    rows = json.loads(args.json.read_text())["results"]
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
    anchor = sorted(
        {
            (r["n"], r["anchor_median_ms"])
            for r in rows
            if r["targets"] == rows[0]["targets"] and r["anchor_median_ms"] is not None
        }
    )
    ax.plot([a[0] for a in anchor], [a[1] for a in anchor], "k-x", lw=1,
            label="rps barrier certificate alone (anchor)")  # fmt: skip
    ax.axhline(PERIOD_MS, color="r", lw=1)
    ax.text(ax.get_xlim()[0] * 1.1 if ax.get_xlim()[0] > 0 else 5, PERIOD_MS * 1.08,
            "33 ms: one Robotarium period", color="r", fontsize=8)  # fmt: skip
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("robots N")
    ax.set_ylabel("time per control step (ms)")
    ax.set_title("CoverageTracker.step in closed loop on the swarm scenarios (bench/step.py)",
                 fontsize=9)  # fmt: skip
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    args.png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.png)
    print(f"wrote {args.png}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
