"""The expensive parts of docs/regenerate.py: benchmarks (``--bench``) and studies
(``--study``), and the README blocks rendered from them.

* ``--bench`` runs bench/safety.py, bench/coverage.py and bench/sweep.py, each of which
  times its anchor in the same run and prints JSON; the tables show what they print.
* ``--study`` runs two shipped sweep specs with ``hetcov sweep`` on two local workers:
  ``paper-baselines`` (every controller variant, seeds 0-31) and ``noise-rules`` (the three
  noise-distance rules on the paper and the tuned scenario, seeds 0-31), plus the
  fixed-sensor Monte Carlo of tests/test_filter_consistency.py.  The record keeps the
  sweeps' summary and paired tables and a few pooled numbers, not every run.

Timings are reported, never compared by ``--check``.
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
FIGURES = ROOT / "docs" / "figures"

# ------------------------------------------------------------------ benchmarks


def bench(script: str, *args: str) -> dict:
    """Run ``bench/SCRIPT`` and return the JSON it prints on stdout."""
    done = subprocess.run(
        [sys.executable, str(ROOT / "bench" / script), *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(done.stdout)


def benches() -> dict:
    out = {"load_before": round(os.getloadavg()[0], 2), "cores": os.cpu_count()}
    for name in ("safety", "coverage", "step", "sweep", "roundtrip", "env"):
        print(f"regenerate: bench/{name}.py ...", file=sys.stderr, flush=True)
        out[name] = bench(f"{name}.py")
    out["load_after"] = round(os.getloadavg()[0], 2)
    plot_step = _bench_module("plot_step")
    plot_step.draw(out["step"]["results"], ROOT / "docs" / "step_scaling.png")
    return out


def _bench_module(name: str):
    """``bench/NAME.py`` imported (the benches are scripts, not a package)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(name, ROOT / "bench" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _load(rec: dict) -> str:
    b = rec["bench"]
    return (f"{b['cores']} cores, 1-minute load {b['load_before']} before and "
            f"{b['load_after']} after")  # fmt: skip


def render_bench_safety(rec: dict) -> str:
    rows = rec["bench"]["safety"]["results"]
    lines = [
        f"`bench/safety.py` ({_load(rec)}; pairs, arena edges and speed limits for both, "
        "nominal velocities capped at 0.15 m/s; medians in ms):",
        "",
        "| N | ours | anchor | ours / anchor |",
        "|---|---|---|---|",
    ]
    for r in rows:
        ours, anchor = r["ours_median_ms"], r["anchor_median_ms"]
        lines.append(f"| {r['n']} | {ours:.2f} | {anchor:.3g} | {ours / anchor:.2g} |")
    return "\n".join(lines)


def render_bench_coverage(rec: dict) -> str:
    rows = rec["bench"]["coverage"]["results"]
    lines = [
        f"`bench/coverage.py` ({_load(rec)}; the whole `coverage_state` call including "
        "`dc_dp`, weights f_pc(r) with r in 0.3-0.9, G random Gaussians; medians in ms):",
        "",
        "| N | G | exact | grid 1 cm | anchor | exact / anchor | grid / exact |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        exact, grid, anchor = r["exact_median_ms"], r["grid_median_ms"], r["anchor_median_ms"]
        lines.append(f"| {r['n']} | {r['gaussians']} | {exact:.2f} | {grid:.3g} | {anchor:.3g} | "
                     f"{exact / anchor:.3f} | {grid / exact:.0f}x |")  # fmt: skip
    return "\n".join(lines)


def render_bench_sweep(rec: dict) -> str:
    s = rec["bench"]["sweep"]
    return (
        f"`bench/sweep.py` ({_load(rec)}): speedup **{s['speedup']:.3g}** on 2 workers, "
        f"{s['serial_s']:.1f} s serial and {s['parallel_s']:.1f} s in parallel for "
        f"{s['runs']} runs of {s['steps']} steps; one run took {s['run_s_serial']:.2f} s alone "
        f"on a worker and {s['run_s_parallel']:.2f} s with two workers running (when the "
        "second figure is much larger, the workers did not get a core each)."
    )


#: Issue 25's targets: (N, targets, column, ms).
STEP_TARGETS = (
    (200, 10, "step_median_ms", 33.0),
    (200, 10, "step_p95_ms", 50.0),
    (50, 2, "step_median_ms", 6.0),
    (500, 10, "step_median_ms", 100.0),
)


def render_bench_step(rec: dict) -> str:
    step = rec["bench"]["step"]
    rows = step["results"]
    table = _bench_module("plot_step").markdown_table(rows)
    by = {(r["n"], r["targets"]): r for r in rows}
    lines = [
        f"Measured on {step['date']} ({_load(rec)}; the whole bench {step['seconds']:.0f} s). "
        "Times in ms; the phases are medians of their own.",
        "",
        table,
        "",
        "Against the targets (median unless named):",
        "",
        "| case | target (ms) | measured (ms) | |",
        "|---|---|---|---|",
    ]
    for n, m, key, target in STEP_TARGETS:
        r = by.get((n, m))
        if r is None:
            continue
        value = r[key]
        what = "p95" if "p95" in key else "median"
        verdict = "met" if value <= target else "**not met**"
        lines.append(f"| {n} robots, {m} targets, {what} | {target:g} | {value:.1f} | {verdict} |")
    return "\n".join(lines)


def render_bench_roundtrip(rec: dict) -> str:
    b = rec["bench"]["roundtrip"]
    files = {f["steps"]: f for f in b["steps_file"]}
    k1 = files[1000]
    saves = ", ".join(f"{f['save_median_ms']:.1f} ms at {f['steps']:,} steps" for f in
                      b["steps_file"])  # fmt: skip
    text = (
        f"`bench/roundtrip.py` ({_load(rec)}): 1000 steps of the paper's 5 robots and 2 targets "
        f"take {k1['bytes']:,} bytes in {k1['files']} steps file ({k1['bytes_per_step'] / 1000:.1f} kB "
        f"a step); the save at the last step (every 100 steps) takes {saves} (a 15-minute "
        f"Robotarium run is 27,000 steps)."
    )
    if "video_s" in b:
        v = b["video"]
        text += (
            f" `hetcov run` of 1000 steps took {b['run_s']:.0f} s with its figures, and its "
            f"`run.mp4` {b['video_s']:.0f} s more: {v['frames']} frames, which imageio reads "
            f"back at {v['fps']:.2f} frames/s, {v['bytes'] / 1e6:.1f} MB. The bench's anchor took "
            f"{b['anchor_s'][0]:.3f} s (wall clock) at the start and "
            f"{b['anchor_end_s'][0]:.3f} s at the end."
        )
    return text


def render_bench_env(rec: dict) -> str:
    b = rec["bench"]["env"]
    overhead = b["timing"]["env_paper"]["ratio_to_anchor"] - 1
    verdict = "within" if overhead <= 0.10 else "**over**"
    return (
        f"`bench/env.py` ({_load(rec)}): the environment with the paper policy costs "
        f"{overhead:+.1%} over the bare controller loop ({verdict} the 10% line):\n\n"
        + _bench_module("env").markdown(b)
    )


# ------------------------------------------------------------------ MAVLink runs


def mavlink_runs(seeds=(0, 1, 2, 3)) -> dict:
    """``hetcov run --backend mavlink --steps 1000 --seed S``: the emulators the command
    starts, robots 1-2 as ArduPilot Rovers and 3-5 as copters, in real time."""
    import matplotlib

    matplotlib.use("Agg")
    from regenerate import team_lines

    from robotarium_shim.app.experiment import run_experiment
    from robotarium_shim.app.scenario_io import load_scenario

    runs = []
    load_before = round(os.getloadavg()[0], 2)
    for seed in seeds:
        print(f"regenerate: mavlink seed {seed} ...", file=sys.stderr, flush=True)
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            m = run_experiment(load_scenario("paper"), Path(tmp) / "run", steps=1000, seed=seed,
                               figures=False, progress=False, backend="mavlink").metrics  # fmt: skip
            seconds = time.perf_counter() - t0
            tlogs = len(list((Path(tmp) / "run").glob("*.tlog")))
        runs.append({"seed": seed, "lines": team_lines(m), "lost": m["lost_robots"],
                     "completed": m["completed"], "tlogs": tlogs, "seconds": round(seconds)})  # fmt: skip
    return {"runs": runs, "load_before": load_before, "load_after": round(os.getloadavg()[0], 2)}


def render_mavlink(rec: dict) -> str:
    from regenerate import pooled

    mav = rec["mavlink"]
    runs = mav["runs"]
    lines = [
        "| seed | min pair distance (m) | min zone margin | cost last 20% / first 5% | least "
        "travelled (m) | least measuring | zone steps, robots 1+2 | seconds |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in runs:
        x = r["lines"]
        lines.append(
            f"| {r['seed']} | {x['min_pairwise_distance']:.3f} | {x['min_zone_margin']:.3f} | "
            f"{x['cost_ratio']:.3f} | {x['least_travelled']:.2f} | {x['least_measuring']:.2f} | "
            f"{sum(x['zone_steps_by_robot'][:2])} | {r['seconds']} |"
        )
    p = pooled(runs)
    from scipy.stats import chi2

    k = p["k"]
    lo, hi = chi2.ppf(0.005, 2 * k) / k, chi2.ppf(0.995, 2 * k) / k
    bad = sum(r["lines"]["violations"] for r in runs)
    lost = sum(len(r["lost"]) for r in runs)
    shared = min(r["lines"]["least_shared"] for r in runs)
    lines += [
        "",
        f"{'No' if bad == 0 else bad} collision, boundary or actuator violation; the least-shared "
        f"target measured by two or more robots in {shared:.0%} of the steps after step 200; "
        f"{lost} vehicles lost; {sum(r['tlogs'] for r in runs)} tlogs written. Pooled over the "
        f"{k} (seed, target) runs: NEES {p['nees']:.2f} (the 99% chi-square interval of {k} runs "
        f"is {lo:.2f}-{hi:.2f}), within 2σ {p['within']:.3f}, RMSE {p['rmse']:.3f} m. Measured at "
        f"a 1-minute load of {mav['load_before']} before and {mav['load_after']} after, in real "
        "time (the seconds include the start-up and the parking).",
    ]
    return "\n".join("  " + ln if ln else "" for ln in lines)


# ------------------------------------------------------------------ studies


def read_csv(path: Path) -> list[dict]:
    with open(path, newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


def run_sweep(spec: str) -> tuple[list[dict], list[dict], list[dict], float, Path]:
    """``hetcov sweep SPEC`` on two local workers into a scratch folder: its summary and
    paired tables, its runs (``runs.parquet`` rows), the seconds, and the folder (deleted
    at exit)."""
    folder = Path(tempfile.mkdtemp(prefix="regenerate-"))
    out = folder / "sweep"
    t0 = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "robotarium_shim.app.cli", "sweep", spec, "--out", str(out),
         "--workers", "2", "--quiet"],
        cwd=ROOT, check=True, stdout=subprocess.DEVNULL,
    )  # fmt: skip
    seconds = time.perf_counter() - t0
    import pyarrow.parquet as pq

    runs = pq.read_table(out / "runs.parquet").to_pylist()
    paired = read_csv(out / "paired.csv") if (out / "paired.csv").exists() else []
    return read_csv(out / "summary.csv"), paired, runs, seconds, out


def _stats(lines: list[dict]) -> dict:
    """``{group: {metric: [mean, ci_low, ci_high]}}`` of a summary or paired table."""
    out: dict = {}
    for ln in lines:
        group = ln["variant"] if not ln["parameters"] else f"{ln['scenario']} {ln['parameters']}"
        out.setdefault(group, {})[ln["metric"]] = [
            float(ln["mean"]), float(ln["ci_low"]), float(ln["ci_high"])
        ]  # fmt: skip
    return out


def baselines() -> dict:
    summary, paired, runs, seconds, out = run_sweep("paper-baselines")
    shutil.copyfile(out / "comparison.png", FIGURES / "comparison.png")
    shutil.rmtree(out.parent, ignore_errors=True)
    done = [r for r in runs if r["completed"]]
    paper = [r for r in done if r["variant"] == "paper"]
    hill3 = [r["per_robot.r3.zone_active_steps"] for r in done
             if r["variant"] == "no-heterogeneous-zones"]  # fmt: skip
    return {
        "runs": len(runs),
        "failed": len(runs) - len(done),
        "seeds": len({r["seed"] for r in runs}),
        "steps": runs[0]["steps"],
        "seconds": round(seconds),
        "load": round(os.getloadavg()[0], 1),
        "summary": _stats(summary),
        "paired": _stats(paired),
        "violations": sum(
            r["collisions"] + r["boundary_violations"] + r["actuator_limit_violations"]
            for r in done
        ),  # fmt: skip
        "closest_pair": min(r["min_pairwise_distance"] for r in done),
        "relaxed_or_braked": sum(
            r["safety_filter.relaxed"] + r["safety_filter.braked"] for r in done
        ),  # fmt: skip
        "paper_changed_steps_min": min(r["safety_filter.changed_steps"] for r in paper),
        "robot3_hill_steps_mean": float(np.mean(hill3)) if hill3 else None,
    }


def noise_rules() -> dict:
    summary, _, runs, seconds, out = run_sweep("noise-rules")
    shutil.rmtree(out.parent, ignore_errors=True)
    groups: dict = {}
    for r in runs:
        if not r["completed"]:
            continue
        key = f"{r['scenario']} {r['param.noise_distance']}"
        g = groups.setdefault(key, {"nees": [], "within": [], "rmse": [], "seeds": 0})
        g["seeds"] += 1
        for t in (1, 2):
            g["nees"].append(r[f"nees.t{t}"])
            g["within"].append(r[f"within_2sigma.t{t}"])
            g["rmse"].append(r[f"final_rmse.t{t}"])
    pooled = {}
    for key, g in groups.items():
        nees, within, rmse = (np.asarray(g[k]) for k in ("nees", "within", "rmse"))
        pooled[key] = {
            "seeds": g["seeds"],
            "nees": float(nees.mean()),
            "within": float(within.mean()),
            "nees_in_band": float(np.mean((nees >= 1) & (nees <= 3))),
            "within_in_band": float(np.mean((within >= 0.88) & (within <= 0.995))),
            "rmse_above": float(np.mean(rmse > 0.05)),
        }
    return {"runs": len(runs), "seconds": round(seconds), "pooled": pooled,
            "summary": _stats(summary)}  # fmt: skip


def monte_carlo_spread() -> dict:
    """The per-run mean position NEES of the fixed-sensor Monte Carlo (a consistent filter,
    200 runs of 600 steps): its spread and the share of runs in [1, 3]."""
    from tests.test_filter_consistency import RUNS, STEPS, monte_carlo

    pos, _ = monte_carlo()
    per_run = pos[:, 100:].mean(axis=1)
    return {
        "runs": RUNS,
        "steps": STEPS,
        "mean": float(per_run.mean()),
        "std": float(per_run.std(ddof=1)),
        "in_band": float(np.mean((per_run >= 1) & (per_run <= 3))),
    }


def studies() -> dict:
    out = {}
    for name, make in (("baselines", baselines), ("noise_rules", noise_rules),
                       ("monte_carlo", monte_carlo_spread)):  # fmt: skip
        print(f"regenerate: study {name} ...", file=sys.stderr, flush=True)
        out[name] = make()
    return out


# ------------------------------------------------------------------ study blocks

VARIANT_ORDER = ("paper", "neumann0", "neumann2", "no-feedforward", "lloyd", "homogeneous",
                 "no-heterogeneous-zones")  # fmt: skip


def _ci(v: list[float], scale: float = 1.0, digits: int = 3, signed: bool = False) -> str:
    f = f"{{:+.{digits}f}}" if signed else f"{{:.{digits}f}}"
    mean, lo, hi = (x * scale for x in v)
    return f"{f.format(mean)} [{f.format(lo)}, {f.format(hi)}]"


def render_study_table(rec: dict) -> str:
    b = rec["study"]["baselines"]
    s, p = b["summary"], b["paired"]
    head = (
        f"Measured with `hetcov sweep paper-baselines.toml --out S --workers 2`: {b['runs']} "
        f"runs of {b['steps']} steps, {b['failed'] or 'none'} failed, {b['seconds'] / 60:.0f} "
        f"minutes on this project's machine (1-minute load {b['load']} at the end). Means over "
        f"seeds 0-{b['seeds'] - 1} with their 95% bootstrap intervals; the last two columns are "
        "each variant minus `paper` on the same seed (`paired.csv`). The cost is (17) with "
        "f_pc(r), averaged over the last 200 steps, the final RMSE is the mean of the two "
        "targets' (last 200 steps), and the barrier steps are the steps in which a zone, arena "
        "or pair row binds."
    )
    lines = [
        head,
        "",
        "| variant | final RMSE (mm) | NEES | within ±2σ | cost (17) ×1e3 | barrier steps | "
        "RMSE − paper (mm) | cost − paper ×1e3 |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for v in VARIANT_ORDER:
        if v not in s:
            continue
        m = s[v]
        diff = ("— | —" if v == "paper" else
                f"{_ci(p[v]['final_rmse.mean'], 1e3, 1, True)} | "
                f"{_ci(p[v]['final_cost'], 1e3, 2, True)}")  # fmt: skip
        lines.append(
            f"| `{v}` | {_ci(m['final_rmse.mean'], 1e3, 1)} | {_ci(m['nees.mean'], 1, 2)} | "
            f"{_ci(m['within_2sigma.mean'])} | {_ci(m['final_cost'], 1e3, 2)} | "
            f"{_ci(m['safety_filter.barrier_steps'], 1, 0)} | {diff} |"
        )
    return "\n".join(lines)


def _change(paired: list[float], base: float, unit_scale: float, unit: str, digits: int) -> str:
    """``+6.1 mm (13%), interval +3.4 to +8.9``-style text of a paired difference."""
    mean, lo, hi = (x * unit_scale for x in paired)
    pct = 100 * paired[0] / base
    return (f"{mean:+.{digits}f} {unit} ({pct:+.0f}%; interval {lo:+.{digits}f} to "
            f"{hi:+.{digits}f})")  # fmt: skip


def render_study_findings(rec: dict) -> str:
    b = rec["study"]["baselines"]
    s, p = b["summary"], b["paired"]
    paper = s["paper"]
    rm, cost = paper["final_rmse.mean"][0], paper["final_cost"][0]

    def rmse(v):
        return _change(p[v]["final_rmse.mean"], rm, 1e3, "mm", 1)

    def cst(v):
        return _change(p[v]["final_cost"], cost, 1e3, "×1e-3", 2)

    def zero_in(v, metric):
        lo, hi = p[v][metric][1:]
        return lo <= 0 <= hi

    best = min(s, key=lambda v: s[v]["final_cost"][0])
    seed0 = rec["paper_seed0"]["shows"]["fastest_nominal_speed_median"]
    nz = "no-heterogeneous-zones"
    text = [
        f"Safety: {'no' if b['violations'] == 0 else b['violations']} collision, boundary or "
        f"actuator violation in any run, the closest pair {b['closest_pair']:.3f} m apart "
        f"(D = {rec['pair_distance']}), the filter relaxed or braked in "
        f"{b['relaxed_or_braked']} steps of all runs.",
        f"Heterogeneity: with every robot held off the hill (`{nz}`) the final RMSE changes "
        f"by {rmse(nz)}, the share within ±2σ goes from {paper['within_2sigma.mean'][0]:.3f} "
        f"to {s[nz]['within_2sigma.mean'][0]:.3f}, the cost by {cst(nz)}, and a barrier binds "
        f"in {s[nz]['safety_filter.barrier_steps'][0] - paper['safety_filter.barrier_steps'][0]:+.0f} "
        f"steps (robot 3's hill row alone in {b['robot3_hill_steps_mean']:.0f} on average). "
        f"Equal weights (`homogeneous`) change the cost by {cst('homogeneous')} and the RMSE by "
        f"{rmse('homogeneous')}.",
        f"The dynamics terms: `lloyd` (kappa (c - p) alone) changes the cost by {cst('lloyd')} "
        f"and the RMSE by {rmse('lloyd')}; `neumann0` (no dc/dp) the cost by {cst('neumann0')}, "
        f"`no-feedforward` (no dc/dt) by {cst('no-feedforward')}, `neumann2` by "
        f"{cst('neumann2')}. The lowest cost is `{best}`'s. RMSE intervals that include zero: "
        + (
            ", ".join(
                f"`{v}`" for v in VARIANT_ORDER[1:] if v in p and zero_in(v, "final_rmse.mean")
            )
            or "none"
        )
        + ".",  # fmt: skip
        f"How much the safety filter decides: it changes some nominal velocity in at least "
        f"{b['paper_changed_steps_min']} of the {b['steps']} steps of every `paper` run, a "
        f"barrier binds in {paper['safety_filter.barrier_steps'][0] / b['steps']:.0%} of the "
        f"steps, and on seed 0 the fastest robot's nominal speed has a median of "
        f"{seed0:.2f} m/s against the GRITSbot's 0.2 m/s.",
    ]
    return "\n".join(f"- {t}" for t in text)


def render_calibration(rec: dict) -> str:
    mc = rec["study"]["monte_carlo"]
    pool = rec["study"]["noise_rules"]["pooled"]["paper reported"]
    return (
        f"In the fixed-sensor Monte Carlo ({mc['runs']} runs of {mc['steps']} steps, a "
        f"consistent filter) the per-run mean NEES averages {mc['mean']:.2f} with a standard "
        f"deviation of {mc['std']:.2f}, and only {mc['in_band']:.0%} of the runs fall in "
        f"[1, 3]; `within_2sigma` is 1.000 whenever the slow error stays inside its band for "
        f"the whole run. Over the paper scenario's seeds 0-{pool['seeds'] - 1} "
        f"({2 * pool['seeds']} target runs) the pooled mean NEES is {pool['nees']:.2f} (2 "
        f"expected) and the pooled share inside 2σ {pool['within']:.3f} (0.954 expected), while "
        f"{pool['nees_in_band']:.0%} of the per-run NEES and {pool['within_in_band']:.0%} of the "
        f"per-run shares fall in the bands above, and {pool['rmse_above']:.0%} of the per-run "
        f"RMSEs exceed 0.05 m."
    )


def render_noise_rules(rec: dict) -> str:
    pool = rec["study"]["noise_rules"]["pooled"]
    rules = (
        ("reported", "`reported` (true range, the paper's R)"),
        ("predicted", "`predicted` (&#124;x- - p&#124;)"),
        ("rms", "`rms` (sqrt(&#124;x- - p&#124;^2 + tr P-))"),
    )
    lines = [
        "| rule | faithful `paper` | `paper-tuned` (a robot alone on each target) |",
        "|---|---|---|",
    ]
    for key, label in rules:
        cells = []
        for scenario in ("paper", "paper-tuned"):
            g = pool.get(f"{scenario} {key}")
            cells.append("—" if g is None else f"{g['nees']:.2f} ({g['seeds']} seeds)")
        lines.append(f"| {label} | {cells[0]} | {cells[1]} |")
    return "\n".join(lines)


STUDY_RENDERERS: dict[str, Callable[[dict], str]] = {
    "bench-safety": render_bench_safety,
    "bench-coverage": render_bench_coverage,
    "bench-sweep": render_bench_sweep,
    "bench-step": render_bench_step,
    "bench-roundtrip": render_bench_roundtrip,
    "bench-env": render_bench_env,
    "mavlink": render_mavlink,
    "study-table": render_study_table,
    "study-findings": render_study_findings,
    "calibration": render_calibration,
    "noise-rules": render_noise_rules,
}
