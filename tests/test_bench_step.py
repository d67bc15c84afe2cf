"""bench/step.py writes its JSON rows to a file, and bench/plot_step.py draws the figure and
prints the README's scaling table from that same file (what docs/regenerate.py calls)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_step_json_out_feeds_the_figure_and_the_table(tmp_path):
    out = tmp_path / "step.json"
    bench = subprocess.run(
        [sys.executable, str(ROOT / "bench" / "step.py"), "--sizes", "5", "--targets", "2",
         "--steps", "3", "--warmup", "1", "--anchor-calls", "1", "--json-out", str(out)],
        capture_output=True, text=True, cwd=tmp_path, timeout=300,
    )  # fmt: skip
    assert bench.returncode == 0, bench.stderr[-2000:]
    written = json.loads(out.read_text())
    assert written == json.loads(bench.stdout)  # the file holds what was printed
    (row,) = written["results"]
    assert (row["n"], row["targets"], row["steps"]) == (5, 2, 3)
    assert 0 < row["coverage_median_ms"] < row["step_median_ms"] <= row["step_p95_ms"]
    assert row["anchor_calls"] == 1 and row["anchor_median_ms"] > 0
    png = tmp_path / "fig" / "step_scaling.png"
    plot = subprocess.run(
        [sys.executable, str(ROOT / "bench" / "plot_step.py"), str(out), str(png)],
        capture_output=True, text=True, cwd=tmp_path, timeout=300,
    )  # fmt: skip
    assert plot.returncode == 0, plot.stderr[-2000:]
    assert png.stat().st_size > 10_000
    lines = plot.stdout.strip().splitlines()
    assert lines[0].startswith("| N | targets | step median | step p95 |")
    assert len(lines) == 3  # header, rule, one row per (N, targets)
    cells = [c.strip() for c in lines[2].strip("|").split("|")]
    assert cells[:2] == ["5", "2"]
    assert abs(float(cells[2]) - row["step_median_ms"]) <= 0.05  # the median, rounded


def test_the_table_sorts_rows_and_says_not_timed(tmp_path):
    sys.path.insert(0, str(ROOT / "bench"))
    try:
        import plot_step
    finally:
        sys.path.remove(str(ROOT / "bench"))
    base = dict(step_median_ms=1.234, step_p95_ms=2.5, kalman_median_ms=0.1,
                coverage_median_ms=1.0, qp_median_ms=0.2, anchor_median_ms=None)  # fmt: skip
    rows = [dict(base, n=500, targets=10), dict(base, n=5, targets=2, anchor_median_ms=12.345)]
    table = plot_step.markdown_table(rows).splitlines()
    assert table[2].startswith("| 5 | 2 | 1.23 | 2.50 |") and table[2].endswith("| 12.3 |")
    assert table[3].startswith("| 500 | 10 |") and table[3].endswith("| not timed |")
