"""Regenerate the README's measured numbers and the figures in docs/figures from the code.

    python docs/regenerate.py                  # the documented runs (about 2 min on 2 cores)
    python docs/regenerate.py --bench          # also the benchmark tables (about 10 min)
    python docs/regenerate.py --study          # also the study tables (about 1 h on 2 cores)
    python docs/regenerate.py --tiers          # also the test tiers' times (about 25 min)
    python docs/regenerate.py --mavlink        # also the MAVLink team runs (real time, 4 min)
    python docs/regenerate.py --render         # only rewrite the README from the record
    python docs/regenerate.py --check          # fresh runs against the record; exit 1 if stale
    python docs/regenerate.py --check --quick  # the cheap part: the README and seed 0

What runs by default: the paper scenario on seed 0 with its figures (written into
docs/figures), the paper scenario on seeds 0-7 (the acceptance table and the prose about
the runs), the 200-robot swarm run, the Robotarium export's size, and the number of tests
in each tier.  Each result goes into docs/measured.json, the record; the README's blocks
between ``<!-- BEGIN GENERATED name -->`` and ``<!-- END GENERATED name -->`` are rendered
from the record alone, so the README says nothing the record does not hold.

``--check`` reruns what the record holds (``--quick``: seed 0 only), compares, and fails
on any difference beyond these tolerances:

* counts of violations, files and tests: exact;
* counts of steps (barrier, measurement, filter outcomes): within max(2, 1%);
* every other number: within 1e-3 of its value, relative, with an absolute floor of 1e-6;
* the figures: the PNG files in docs/figures must be the ones the record names (SHA-256),
  and the data they show (who measured whom, when; the snapshots' robot and target
  positions and cost) must match as numbers above;
* timings (run seconds, step times, benchmarks) are reported, never compared: they
  belong to the machine.

It also fails when a README block differs from what the record renders.  The runs are
deterministic (every draw comes from the seed), so on one machine a fresh run equals the
record bit for bit; the tolerances absorb a different BLAS or CPU, not a changed constant
(changing kappa from 1 to 1.05 moves these numbers by percents).
"""

from __future__ import annotations

import argparse
import contextlib
import datetime
import hashlib
import json
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import textwrap
import time
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
for _path in (ROOT, ROOT / "docs"):
    if str(_path) not in sys.path:
        sys.path.insert(0, str(_path))

README = ROOT / "README.md"
RECORD = ROOT / "docs" / "measured.json"
FIGURES = ROOT / "docs" / "figures"
PAPER_FIGURES = ("cost.png", "estimation_error.png", "snapshots.png", "measurements.png")
PAPER_SEEDS = tuple(range(8))
SWARM_STEPS = 300
STEPS = 1000

# ------------------------------------------------------------------ facts of one paper run


def team_lines(m: dict) -> dict:
    """The acceptance lines of one faithful paper run (tests/paper_acceptance.py), as
    numbers: what the seeds table reports."""
    robots = m["per_robot"]
    cost = np.asarray(m["cost"])
    steps = cost.size
    return {
        "violations": m["collisions"] + m["boundary_violations"] + m["actuator_limit_violations"],
        "min_pairwise_distance": m["min_pairwise_distance"],
        "min_zone_margin": m["min_zone_margin"],
        "cost_ratio": float(cost[-steps // 5 :].mean() / cost[: steps // 20].mean()),
        "least_travelled": min(r["distance_travelled"] for r in robots),
        "least_measuring": min(r["measuring_fraction"] for r in robots),
        "zone_steps_by_robot": [r["zone_active_steps"] for r in robots],
        "arena_steps_by_robot": [r["arena_active_steps"] for r in robots],
        "pair_steps_by_robot": [r["pair_active_steps"] for r in robots],
        "least_shared": min(m["multi_robot_fraction"]),
        "final_rmse": m["final_rmse"],
        "within_2sigma": m["within_2sigma"],
        "nees": m["nees"],
        "barrier_steps": m["safety_filter"]["barrier_steps"],
        "changed_steps": m["safety_filter"]["changed_steps"],
        "filter_outcomes": {
            k: m["safety_filter"][k] for k in ("solved", "recovering", "relaxed", "braked")
        },
    }


def longest_run(mask: np.ndarray) -> int:
    """The longest stretch of consecutive True values."""
    best = run = 0
    for v in mask:
        run = run + 1 if v else 0
        best = max(best, run)
    return best


def trajectory_facts(arrays: dict) -> dict:
    """What the seed-0 figures and prose show, as numbers (from trajectory.npz)."""
    from robotarium_shim.app.figures import snapshot_steps

    measured = np.asarray(arrays["measured"])  # steps x targets x robots
    steps, n_targets, n_robots = measured.shape
    first = np.where(measured.any(axis=0), measured.argmax(axis=0), -1)
    panels = snapshot_steps(steps)
    late = slice(steps - 200, steps)
    # distance from each target to the robots measuring it, over the last 200 steps
    points = np.asarray(arrays["points"])
    truth = np.asarray(arrays["truth"])[:, :, :2]
    gaps = np.linalg.norm(points[:, None, :, :] - truth[:, :, None, :], axis=-1)
    nominal = np.linalg.norm(np.asarray(arrays["u_nominal"]), axis=-1).max(axis=1)
    sigma = np.sqrt(np.asarray(arrays["covariances"])[:, :, [0, 1], [0, 1]])
    return {
        "measured_steps": measured.sum(axis=0).tolist(),  # targets x robots
        "first_measured_step": first.tolist(),
        "measured_after_200": measured[200:].mean(axis=0).tolist(),
        "snapshot_steps": panels,
        "snapshot_points": np.round(points[panels], 4).tolist(),
        "snapshot_truth": np.round(truth[panels], 4).tolist(),
        "snapshot_cost": [float(arrays["cost"][k]) for k in panels],
        "longest_zone_hold": [
            longest_run(np.asarray(arrays["zone_active"])[:, i]) for i in range(n_robots)
        ],
        "measuring_distance_late": [
            float(np.median(gaps[late, t][measured[late, t]])) for t in range(n_targets)
        ],
        "fastest_nominal_speed_median": float(np.median(nominal)),
        "final_two_sigma": (2 * sigma[-1]).tolist(),  # targets x (x, y)
    }


def run_paper(seed: int, figures_into: str | None = None) -> dict:
    """One paper-scenario run of 1000 steps: its team lines, and with ``figures_into`` its
    figures copied there and the figure facts."""
    import matplotlib

    matplotlib.use("Agg")
    from robotarium_shim.app.experiment import run_experiment
    from robotarium_shim.app.scenario_io import load_scenario

    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        result = run_experiment(
            load_scenario("paper"),
            Path(tmp) / "run",
            steps=STEPS,
            seed=seed,
            figures=figures_into is not None,
            progress=False,
        )
        seconds = time.perf_counter() - t0
        return paper_facts(result, seconds, figures_into)


def paper_facts(result, seconds: float | None, figures_into: str | Path | None) -> dict:
    """The record of one paper run from its ``RunResult`` (``figures_into``: copy the
    figures there and add what they show)."""
    m = result.metrics
    if not m["completed"]:
        raise RuntimeError(f"the paper run of seed {m['seed']} stopped: {m.get('error')}")
    facts = {"seed": m["seed"], "steps": m["steps"], "lines": team_lines(m)}
    facts["timing"] = {
        "run_seconds": None if seconds is None else round(seconds, 1),
        "step_median_ms": round(m["step_time_ms"]["median"], 2),
        "machine": machine(),
    }
    if figures_into is not None:
        target = Path(figures_into)
        target.mkdir(parents=True, exist_ok=True)
        digests = {}
        for name in PAPER_FIGURES:
            shutil.copyfile(result.out_dir / name, target / name)
            digests[name] = sha256(target / name)
        facts["figures"] = digests
        facts["shows"] = trajectory_facts(result.log.arrays())
    return facts


def sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def paper_seeds(seeds: Iterable[int] = PAPER_SEEDS) -> list[dict]:
    """Team lines of the paper scenario on each seed, two processes at a time."""
    seeds = list(seeds)
    workers = max(1, min(len(seeds), os.cpu_count() or 1))
    if workers == 1:
        return [run_paper(s) for s in seeds]
    import multiprocessing

    with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn")) as pool:
        return list(pool.map(run_paper, seeds))


# ------------------------------------------------------------------ the swarm, the export, tests


def swarm_run(steps: int = SWARM_STEPS) -> dict:
    """The shipped 200-robot swarm on seed 0: safety, activity and tracking in numbers."""
    import matplotlib

    matplotlib.use("Agg")
    from robotarium_shim.app.experiment import run_experiment
    from robotarium_shim.app.scenario_io import load_scenario

    scenario = load_scenario("swarm")
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        result = run_experiment(
            scenario, Path(tmp) / "run", steps=steps, seed=0, figures=False, progress=False
        )
        seconds = time.perf_counter() - t0
    m = result.metrics
    robots = m["per_robot"]
    ground = [i for i, r in enumerate(scenario.robots) if r.kind == "ground"]
    travel = np.array([r["distance_travelled"] for r in robots])
    return {
        "robots": scenario.n_robots,
        "targets": len(scenario.targets),
        "ground_robots": len(ground),
        "steps": m["steps"],
        "completed": m["completed"],
        "violations": m["collisions"] + m["boundary_violations"] + m["actuator_limit_violations"],
        "min_zone_margin": m["min_zone_margin"],
        "min_pairwise_distance": m["min_pairwise_distance"],
        "pair_distance": scenario.safety.pair_distance,
        "robots_with_pair_rows_binding": sum(r["pair_active_steps"] > 0 for r in robots),
        "ground_robots_held_at_a_hill": sum(robots[i]["zone_active_steps"] > 0 for i in ground),
        "median_travel": float(np.median(travel)),
        "least_travel": float(travel.min()),
        "least_shared": min(m["multi_robot_fraction"]),
        "final_rmse": m["final_rmse"],
        "within_2sigma": m["within_2sigma"],
        "nees": m["nees"],
        "filter_outcomes": {
            k: m["safety_filter"][k] for k in ("solved", "recovering", "relaxed", "braked")
        },
        "timing": {
            "run_seconds": round(seconds, 1),
            "step_median_ms": round(m["step_time_ms"]["median"], 1),
            "machine": machine(),
        },
    }


def export_size() -> dict:
    """Files and bytes of the paper scenario's Robotarium export."""
    from robotarium_shim.app.export import export_robotarium

    with tempfile.TemporaryDirectory() as tmp:
        files = export_robotarium("paper", Path(tmp) / "submission")
        return {"files": len(files), "bytes": sum(f.stat().st_size for f in files)}


def collected(marker: str) -> int:
    """How many tests ``pytest -m MARKER`` collects."""
    out = subprocess.run(
        [sys.executable, "-m", "pytest", "--collect-only", "-q", "-m", marker, "-n", "0"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=False,
    ).stdout
    found = re.search(r"(\d+)(?:/\d+)? tests? (?:collected|selected)", out)
    if found is None:
        raise RuntimeError(f"pytest --collect-only -m {marker!r} printed no count:\n{out[-2000:]}")
    return int(found.group(1))


def test_counts() -> dict:
    return {"fast": collected("not slow"), "slow": collected("slow")}


def tier_times() -> dict:
    """Wall-clock seconds of the README's test command and of the slow tier, and the load."""
    out = {"load_before": round(os.getloadavg()[0], 2)}
    for name, extra in (("fast", []), ("slow", ["-m", "slow", "-n", "0"])):  # as the README
        t0 = time.perf_counter()
        done = subprocess.run([sys.executable, "-m", "pytest", "-q", *extra], cwd=ROOT)
        out[f"{name}_seconds"] = round(time.perf_counter() - t0)
        out[f"{name}_passed"] = done.returncode == 0
    out["load_after"] = round(os.getloadavg()[0], 2)
    out["cores"] = os.cpu_count()
    return out


# ------------------------------------------------------------------ rendering


def fmt(x: float, digits: int = 3) -> str:
    return f"{x:.{digits}f}"


def pooled(seeds: list[dict]) -> dict:
    nees = np.concatenate([s["lines"]["nees"] for s in seeds])
    within = np.concatenate([s["lines"]["within_2sigma"] for s in seeds])
    rmse = np.concatenate([s["lines"]["final_rmse"] for s in seeds])
    return {
        "nees": float(nees.mean()),
        "within": float(within.mean()),
        "rmse": float(np.sqrt(np.mean(rmse**2))),
        "k": int(nees.size),
    }


def render_paper_table(rec: dict) -> str:
    seeds = rec["paper_seeds"]
    lines = [s["lines"] for s in seeds]
    first, last = seeds[0]["seed"], seeds[-1]["seed"]

    def row(label, req, values, worst, digits=3):
        v = np.asarray(values, dtype=float)
        return f"| {label} | {req} | {fmt(v.mean(), digits)} | {fmt(worst(v), digits)} |"

    def per_target(label, req, key, outside, digits=3):
        v = np.concatenate([x[key] for x in lines])
        bad = int(np.count_nonzero(outside(v)))
        extremes = f"{fmt(v.min(), digits)} and {fmt(v.max(), digits)}"
        if key == "final_rmse":
            extremes = fmt(v.max(), digits)
        return (f"| {label} | {req} | {fmt(v.mean(), digits)} | {extremes} "
                f"({bad} of {v.size} outside) |")  # fmt: skip

    zone = [sum(x["zone_steps_by_robot"][:2]) for x in lines]
    pair = [sum(x["pair_steps_by_robot"]) for x in lines]
    p = pooled(seeds)
    out = [
        f"**Measured** with `hetcov run --steps {STEPS} --seed S` for S = {first}..{last} "
        f"(the figures above are S = {rec['paper_seed0']['seed']}):",
        "",
        "| line | required | mean | worst |",
        "|---|---|---|---|",
        row("collisions + boundary + actuator violations", "0", [x["violations"] for x in lines],
            np.max, 0),
        row("min_pairwise_distance (m)", ">= 0.58", [x["min_pairwise_distance"] for x in lines],
            np.min),
        row("min_zone_margin", ">= -1e-3", [x["min_zone_margin"] for x in lines], np.min),
        row("cost: last-20% mean / first-5% mean", "< 1", [x["cost_ratio"] for x in lines],
            np.max),
        row("distance_travelled, least-travelled robot (m)", ">= 0.3",
            [x["least_travelled"] for x in lines], np.min, 2),
        row("measuring_fraction, least-measuring robot", ">= 0.15",
            [x["least_measuring"] for x in lines], np.min, 2),
        row("zone_active_steps, robots 1 + 2", ">= 10", zone, np.min, 0),
        row("pair_active_steps, all robots", ">= 10", pair, np.min, 0),
        row("multi_robot_fraction, least-shared target", ">= 0.5",
            [x["least_shared"] for x in lines], np.min, 2),
        per_target("final_rmse (m), per target", "<= 0.05", "final_rmse", lambda v: v > 0.05),
        per_target("within_2sigma, per target", "0.88 - 0.995", "within_2sigma",
                   lambda v: (v < 0.88) | (v > 0.995)),
        per_target("nees, per target", "1.0 - 3.0", "nees", lambda v: (v < 1) | (v > 3), 2),
        f"| the three calibration lines pooled over the {p['k']} (seed, target) runs | | "
        f"NEES {fmt(p['nees'], 2)}, within 2σ {fmt(p['within'])}, RMSE (RMS) "
        f"{fmt(p['rmse'])} | |",
    ]  # fmt: skip
    t0 = rec["paper_seed0"]["timing"]
    out += [
        "",
        f"A run with figures took {t0['run_seconds']:.0f} s here (controller step median "
        f"{t0['step_median_ms']:.1f} ms; {t0['machine']}).",
    ]
    return "\n".join(out)


def span(values: Iterable[float], digits: int = 0, unit: str = "") -> str:
    v = list(values)
    lo, hi = min(v), max(v)
    if fmt(lo, digits) == fmt(hi, digits):
        return f"{fmt(lo, digits)}{unit}"
    return f"{fmt(lo, digits)}-{fmt(hi, digits)}{unit}"


def render_paper_story(rec: dict) -> str:
    """The prose about the runs: seed 0 as the figures show it, and the range over seeds."""
    s0 = rec["paper_seed0"]
    shows, lines0 = s0["shows"], s0["lines"]
    seeds = rec["paper_seeds"]
    lines = [s["lines"] for s in seeds]
    n_seeds = len(seeds)
    zone = np.array([x["zone_steps_by_robot"][:2] for x in lines])
    held = [x["zone_steps_by_robot"][:2] for x in lines]
    after = np.asarray(shows["measured_after_200"])  # targets x robots
    who = []
    for t in range(after.shape[0]):
        team = [str(i + 1) for i in range(after.shape[1]) if after[t, i] >= 0.5]
        who.append(f"target {t + 1} by robots {', '.join(team) or 'none'}")
    zero_seeds = sum(min(h) == 0 for h in held)
    dist = shows["measuring_distance_late"]
    band = np.asarray(shows["final_two_sigma"])
    text = [
        f"What the runs show. On seed 0 (the figures below) all five robots drive in from the "
        f"edges; robots 1-2 (ground) follow target 2 and robot 2's hill row binds in "
        f"{lines0['zone_steps_by_robot'][1]} steps (longest hold "
        f"{shows['longest_zone_hold'][1]} steps in a row), robot 1's in "
        f"{lines0['zone_steps_by_robot'][0]}; the aerial robots 3-5 fly over the hill. After "
        f"step 200, more than half of the steps measure {'; '.join(who)}. Each target is "
        f"measured by two or more robots in {fmt(min(lines0['least_shared'], 1) * 100, 0)}% of "
        f"the steps after step 200.",
        "",
        f"Over seeds 0-{n_seeds - 1}, the hill rows of robots 1 + 2 bind in "
        f"{span(zone.sum(axis=1))} steps per run; in {zero_seeds} of the {n_seeds} runs one of "
        f"the two ground robots never touches the hill (its team-mate is held instead). The "
        f"pair barrier binds in {span([sum(x['pair_steps_by_robot']) for x in lines])} "
        f"robot-steps per run, and the least-shared target is measured by two or more robots "
        f"in {span([x['least_shared'] * 100 for x in lines])}% of the steps after step 200. "
        f"Around each target the robots end in the tug of war the paper describes: each is "
        f"pulled to the peak and the pair barrier holds them {rec['pair_distance']} m apart; on "
        f"seed 0 the robots measuring a target are a median "
        f"{span(dist, 2)} m from it over the last 200 steps, and the final 2σ band is "
        f"±{span(band.ravel(), 3)} m.",
    ]
    return "\n".join(text)


def render_tests(rec: dict) -> str:
    t = rec["tests"]
    tiers = rec.get("tiers")
    timed = ""
    if tiers:
        timed = (f", {tiers['fast_seconds'] // 60} min {tiers['fast_seconds'] % 60} s on this "
                 f"project's {tiers['cores']}-core machine at load {tiers['load_before']}")  # fmt: skip
    return (f"Set up and run the tests (the fast tier: {t['fast']} tests{timed}; "
            f"the slow tier, `-m slow`: {t['slow']} tests):")  # fmt: skip


def render_swarm(rec: dict) -> str:
    s = rec["swarm"]
    f = s["filter_outcomes"]
    unsolved = s["steps"] - f["solved"]
    nees = np.asarray(s["nees"])
    return "\n".join(
        [
            f"**Measured** (`hetcov run --scenario swarm --steps {s['steps']}`, seed 0, "
            f"{s['timing']['run_seconds']:.0f} s here):",
            f"- {'no collision, no boundary or actuator error' if s['violations'] == 0 else str(s['violations']) + ' violations'}, "
            f"and no robot on a hill (smallest hill margin {s['min_zone_margin'] * 1000:.1f} mm);",
            f"- the closest pair of points was {s['min_pairwise_distance']:.3f} m (pair distance "
            f"{s['pair_distance']} m). {s['robots_with_pair_rows_binding']} of the "
            f"{s['robots']} robots had a pair row binding at some step, and "
            f"{s['ground_robots_held_at_a_hill']} of the {s['ground_robots']} ground robots "
            f"were held at a hill's rim;",
            f"- every robot moved (median {s['median_travel']:.2f} m, least "
            f"{s['least_travel']:.2f} m);",
            f"- the least-shared target was measured by two or more robots in "
            f"{s['least_shared'] * 100:.0f}% of the steps after step 200;",
            f"- final RMSE per target {span(np.asarray(s['final_rmse']) * 1000)} mm, "
            f"within_2sigma {span(s['within_2sigma'], 2)};",
            f"- mean NEES per target {span(nees, 2)}, average {nees.mean():.2f} (2 for a "
            f"consistent filter; {s['steps'] - 100} steps of {s['targets']} targets are few "
            f"samples, see \"Honest uncertainty\");",
            f"- the safety filter solved {f['solved']} of {s['steps']} steps"
            + (f" ({unsolved} recovering, relaxed or braked)." if unsolved else "."),
        ]
    )  # fmt: skip


def render_export(rec: dict) -> str:
    e = rec["export"]
    return f"{e['files']} for the paper scenario, {e['bytes'] / 1000:.0f} kB"


RENDERERS: dict[str, Callable[[dict], str]] = {
    "tests": render_tests,
    "paper-story": render_paper_story,
    "paper-table": render_paper_table,
    "swarm": render_swarm,
    "export": render_export,
}


#: Blocks that sit inside a line of the README (no wrapping).
INLINE = {"tests", "export"}
WIDTH = 92


def wrap_markdown(text: str, width: int = WIDTH) -> str:
    """Paragraphs and list items wrapped to ``width`` (tables and code left as they are),
    each keeping its indentation."""
    out = []
    for para in text.split("\n\n"):
        lines = para.split("\n")
        indent = len(lines[0]) - len(lines[0].lstrip(" "))
        body = lines[0].lstrip(" ")
        if body.startswith(("|", "```", "<!--")):
            out.append(para)
            continue
        items = para.split("\n" + " " * indent + "- ") if body.startswith("- ") else [para]
        wrapped = []
        for k, item in enumerate(items):
            item = " ".join(item.split())
            if body.startswith("- ") and k > 0:
                item = "- " + item
            hang = "  " if item.startswith("- ") else ""
            wrapped.append(textwrap.fill(item, width, initial_indent=" " * indent,
                                         subsequent_indent=" " * indent + hang,
                                         break_on_hyphens=False, break_long_words=False))  # fmt: skip
        out.append("\n".join(wrapped))
    return "\n\n".join(out)


def render_all(rec: dict) -> dict[str, str]:
    from regenerate_studies import STUDY_RENDERERS

    blocks = {}
    for name, render in {**RENDERERS, **STUDY_RENDERERS}.items():
        with contextlib.suppress(KeyError):  # a part the record does not hold yet
            text = render(rec)
            blocks[name] = text if name in INLINE else wrap_markdown(text)
    return blocks


BLOCK = re.compile(
    r"(<!-- BEGIN GENERATED (?P<name>[a-z0-9-]+)[^>]*-->)(?P<body>.*?)(<!-- END GENERATED (?P=name) -->)",
    re.DOTALL,
)


def rewrite_readme(text: str, blocks: dict[str, str]) -> tuple[str, list[str]]:
    """``text`` with every generated block replaced by ``blocks[name]``; and the names of
    the README's blocks that ``blocks`` lacks."""
    missing = []

    def replace(match: re.Match) -> str:
        name = match.group("name")
        if name not in blocks:
            missing.append(name)
            return match.group(0)
        inline = "\n" not in match.group("body")
        body = blocks[name] if inline else f"\n{blocks[name]}\n"
        return f"{match.group(1)}{body}{match.group(4)}"

    return BLOCK.sub(replace, text), missing


def readme_names(text: str) -> list[str]:
    return [m.group("name") for m in BLOCK.finditer(text)]


# ------------------------------------------------------------------ comparing with the record

#: Integer facts that count steps (or robots doing something in some step): compared within
#: max(2, 1%); every other integer is compared exactly.
STEP_COUNTS = {
    "zone_steps_by_robot", "arena_steps_by_robot", "pair_steps_by_robot", "barrier_steps",
    "changed_steps", "measured_steps", "longest_zone_hold", "solved", "recovering", "relaxed",
    "braked", "robots_with_pair_rows_binding", "ground_robots_held_at_a_hill",
}  # fmt: skip
#: Parts that belong to the machine or to a file, never compared with a fresh run.
UNCHECKED = {"timing", "figures", "bytes", "machine", "generated", "tiers", "bench", "study",
             "mavlink"}  # fmt: skip


def fact_name(path: str) -> str:
    """The last name of a fact's path: ``paper_seeds[3].lines.nees[1]`` -> ``nees``."""
    return re.sub(r"\[\d+\]", "", path).rsplit(".", 1)[-1]


def differences(recorded, fresh, path: str = "") -> list[str]:
    """Where ``fresh`` differs from ``recorded`` beyond the module docstring's tolerances."""
    if isinstance(recorded, dict):
        out = []
        for k in recorded:
            if k in UNCHECKED:
                continue
            if not isinstance(fresh, dict) or k not in fresh:
                out.append(f"{path}.{k}: in the record, not in the fresh run")
                continue
            out += differences(recorded[k], fresh[k], f"{path}.{k}" if path else k)
        return out
    if isinstance(recorded, list):
        if not isinstance(fresh, list) or len(fresh) != len(recorded):
            return [f"{path}: {recorded!r} recorded, {fresh!r} now"]
        out = []
        for i, (a, b) in enumerate(zip(recorded, fresh, strict=True)):
            out += differences(a, b, f"{path}[{i}]")
        return out
    if isinstance(recorded, bool) or isinstance(recorded, str) or recorded is None:
        return [] if recorded == fresh else [f"{path}: {recorded!r} recorded, {fresh!r} now"]
    if not isinstance(fresh, int | float) or isinstance(fresh, bool):
        return [f"{path}: {recorded!r} recorded, {fresh!r} now"]
    a, b = float(recorded), float(fresh)
    if isinstance(recorded, int) and fact_name(path) in STEP_COUNTS:
        ok = abs(a - b) <= max(2.0, 0.01 * abs(a))
    elif isinstance(recorded, int):
        ok = a == b
    else:
        ok = abs(a - b) <= max(1e-3 * abs(a), 1e-6)
    return [] if ok else [f"{path}: {recorded!r} recorded, {fresh!r} now"]


def check_figures(rec: dict) -> list[str]:
    out = []
    for name, digest in rec["paper_seed0"]["figures"].items():
        path = FIGURES / name
        if not path.is_file():
            out.append(f"docs/figures/{name}: missing")
        elif sha256(path) != digest:
            out.append(f"docs/figures/{name}: not the file the record names (regenerate it)")
    return out


def check_readme(rec: dict, text: str | None = None) -> list[str]:
    text = README.read_text(encoding="utf-8") if text is None else text
    rendered, missing = rewrite_readme(text, render_all(rec))
    out = [f"README block {name!r}: the record holds nothing for it" for name in missing]
    if rendered != text:
        stale = [
            m.group("name")
            for m, n in zip(BLOCK.finditer(text), BLOCK.finditer(rendered), strict=True)
            if m.group(0) != n.group(0)
        ]
        out.append(f"README blocks {stale} differ from what the record renders")
    return out


def machine() -> str:
    return (f"{os.cpu_count()} cores, Python {platform.python_version()}, "
            f"numpy {np.__version__}, load {os.getloadavg()[0]:.1f}")  # fmt: skip


def load_record() -> dict:
    return json.loads(RECORD.read_text(encoding="utf-8")) if RECORD.is_file() else {}


def save_record(rec: dict) -> None:
    RECORD.write_text(json.dumps(rec, indent=1, sort_keys=True) + "\n", encoding="utf-8")


def fresh_parts(quick: bool, rec: dict) -> dict:
    """Rerun what ``--check`` compares (``quick``: seed 0 only)."""
    with tempfile.TemporaryDirectory() as tmp:
        fresh = {"paper_seed0": run_paper(0, figures_into=tmp)}
    if quick:
        return fresh
    fresh["paper_seeds"] = paper_seeds([s["seed"] for s in rec["paper_seeds"]])
    fresh["swarm"] = swarm_run(rec["swarm"]["steps"])
    fresh["export"] = export_size()
    fresh["tests"] = test_counts()
    return fresh


def check(quick: bool) -> int:
    rec = load_record()
    if not rec:
        print(f"regenerate: no record at {RECORD}; run python docs/regenerate.py", file=sys.stderr)
        return 1
    problems = check_readme(rec) + check_figures(rec)
    fresh = fresh_parts(quick, rec)
    for part, value in fresh.items():
        problems += differences(rec[part], value, part)
    if not quick:
        e = rec["export"]["bytes"] - fresh["export"]["bytes"]
        if abs(e) > 1000:
            problems.append(f"export.bytes: {rec['export']['bytes']} recorded, "
                            f"{fresh['export']['bytes']} now (more than 1 kB apart)")  # fmt: skip
    for line in problems:
        print(f"regenerate --check: {line}")
    if problems:
        print(f"regenerate --check: {len(problems)} difference(s); run python docs/regenerate.py")
        return 1
    print(f"regenerate --check: the README and the record match a fresh run "
          f"({'seed 0' if quick else ', '.join(fresh)})")  # fmt: skip
    return 0


def parts(args: argparse.Namespace) -> dict[str, Callable[[], object]]:
    """The record's parts a regeneration reruns, in order (``--only`` picks some)."""
    from robotarium_shim.app.scenario_io import load_scenario

    out: dict[str, Callable[[], object]] = {
        "generated": lambda: datetime.date.today().isoformat(),
        "pair_distance": lambda: load_scenario("paper").safety.pair_distance,
        "paper_seed0": lambda: run_paper(0, figures_into=str(FIGURES)),
        "paper_seeds": paper_seeds,
        "swarm": swarm_run,
        "export": export_size,
        "tests": test_counts,
    }
    if args.tiers:
        out["tiers"] = tier_times
    if args.bench:
        from regenerate_studies import benches

        out["bench"] = benches
    if args.study:
        from regenerate_studies import studies

        out["study"] = studies
    if args.mavlink:
        from regenerate_studies import mavlink_runs

        out["mavlink"] = mavlink_runs
    if args.only:
        out = {k: v for k, v in out.items() if k in args.only or k == "generated"}
    return out


def regenerate(args: argparse.Namespace) -> int:
    rec = load_record()
    if not args.render:
        for name, make in parts(args).items():
            print(f"regenerate: {name} ...", file=sys.stderr, flush=True)
            rec[name] = make()
            save_record(rec)  # each part as soon as it is done: a failure keeps the others
    text = README.read_text(encoding="utf-8")
    # rendered from the record as saved (keys sorted), which is what --check renders
    new, missing = rewrite_readme(text, render_all(load_record()))
    for name in missing:
        print(f"regenerate: README block {name!r}: nothing recorded for it yet "
              f"(run with --bench or --study)", file=sys.stderr)  # fmt: skip
    README.write_text(new, encoding="utf-8")
    print(f"regenerate: wrote {RECORD.relative_to(ROOT)} and {len(readme_names(new))} README "
          f"blocks")  # fmt: skip
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--check", action="store_true", help="compare fresh runs with the record")
    parser.add_argument("--quick", action="store_true", help="with --check: seed 0 only")
    parser.add_argument("--render", action="store_true", help="rewrite the README from the record")
    parser.add_argument("--bench", action="store_true", help="also run the benchmarks")
    parser.add_argument("--study", action="store_true", help="also run the study sweeps")
    parser.add_argument("--tiers", action="store_true", help="also time the test tiers")
    parser.add_argument("--mavlink", action="store_true",
                        help="also the paper scenario on emulated MAVLink vehicles, seeds 0-3 "
                        "(real time, about 4 minutes)")  # fmt: skip
    parser.add_argument("--only", nargs="+", metavar="PART", default=None,
                        help="rerun only these parts of the record (e.g. swarm export)")  # fmt: skip
    args = parser.parse_args(argv)
    if args.check:
        return check(args.quick)
    return regenerate(args)


if __name__ == "__main__":
    sys.exit(main())
