"""The tracking environment's speed and the baselines' returns, on the paper scenario.

Timing (``--steps`` steps of seed 0, ``--repeats`` rounds, the configurations interleaved
in each round, each round starting with the next one, so that a change of load hits them
alike):

- ``controller_loop`` (the anchor): ``ClosedLoop.sense()`` + ``act()``, the loop of
  ``hetcov run`` with nothing around it;
- ``env_paper``: ``TrackingParallelEnv`` driven by ``CoverageTrackerPolicy.for_env`` (the
  policy shares the environment's coverage memo, so (39) is computed once a step);
- ``env_paper_own_coverage``: the same policy computing its own coverage;
- ``env_random``: the environment driven by uniform actions in the action Box.

Each configuration's median seconds per step over the rounds gives its steps per second;
``ratio_to_anchor`` is the median over the rounds of (its time / the anchor's time in the
same round); ``overhead`` is ``ratio_to_anchor - 1``.  Both clocks are read around the same
loops: wall-clock (``perf_counter``) and this process's CPU time (``process_time``, which
other processes on a shared machine disturb less).  Setup (building the loop, reset) is
not timed.

Returns (``--episodes`` seeds from 0, full episodes of the scenario's steps): the team
return, the mean cost (17) per step, the final RMSE per target (``compute_metrics`` on the
environment's log, as ``hetcov run`` computes it), the Robotarium's error counts and the
filter's constraint violations, for the paper policy, the random policy with the filter,
and the random policy without it.

Prints one JSON object on stdout; progress on stderr, and with ``--markdown`` the README's
tables of the same numbers.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from controllers.coverage import coverage_state  # noqa: E402
from robotarium_shim.app.closed_loop import (  # noqa: E402
    ClosedLoop,
    initial_poses,
    robotarium_arena,
    world,
)
from robotarium_shim.app.envs.policies import (  # noqa: E402
    CoverageTrackerPolicy,
    RandomPolicy,
    rollout,
)
from robotarium_shim.app.envs.tracking import TrackingParallelEnv  # noqa: E402
from robotarium_shim.app.metrics import compute_metrics  # noqa: E402
from robotarium_shim.app.runlog import RunLog  # noqa: E402
from robotarium_shim.app.scenario_io import load_scenario  # noqa: E402
from robotarium_shim.backends.registry import create_backend  # noqa: E402
from robotarium_shim.rps.robotarium import Robotarium  # noqa: E402


def time_controller_loop(scenario, seed: int, steps: int) -> tuple[float, float]:
    """Wall and CPU seconds per step of the bare loop (``hetcov run``'s, without files or
    progress)."""
    sc, target_rng, sensor_rng = world(scenario, seed)
    poses0 = initial_poses(sc)
    backend = create_backend("sim", poses0, sc.platform.time_step)
    r = Robotarium(number_of_robots=sc.n_robots, show_figure=False, sim_in_real_time=False,
                   initial_conditions=poses0, backend=backend, arena=robotarium_arena(sc))  # fmt: skip
    loop = ClosedLoop(sc, r, target_rng, sensor_rng, RunLog())
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(steps):
        loop.sense()
        loop.act()
    return (time.perf_counter() - t0) / steps, (time.process_time() - c0) / steps


def time_env(env: TrackingParallelEnv, policy, seed: int, steps: int) -> tuple[float, float]:
    """Wall and CPU seconds per step of ``env`` driven by ``policy`` (reset not timed)."""
    obs, _ = env.reset(seed=seed)
    policy.reset()
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(steps):
        obs, *_ = env.step(policy(obs))
    return (time.perf_counter() - t0) / steps, (time.process_time() - c0) / steps


def timing(scenario, steps: int, repeats: int) -> dict:
    env = TrackingParallelEnv(scenario, max_steps=steps)
    shared = CoverageTrackerPolicy.for_env(env)
    own = CoverageTrackerPolicy(env.scenario, env.layout, env.possible_agents, coverage_state)
    configs = {
        "controller_loop": lambda: time_controller_loop(scenario, 0, steps),
        "env_paper": lambda: time_env(env, shared, 0, steps),
        "env_paper_own_coverage": lambda: time_env(env, own, 0, steps),
        "env_random": lambda: time_env(env, RandomPolicy(env, seed=0), 0, steps),
    }
    times: dict[str, list[tuple[float, float]]] = {name: [] for name in configs}
    names = list(configs)
    for k in range(repeats):
        for name in names[k % len(names) :] + names[: k % len(names)]:  # each first in turn
            times[name].append(configs[name]())
        print(f"round {k + 1}/{repeats}: "
              + ", ".join(f"{n} {1e3 * t[-1][0]:.2f} ms" for n, t in times.items()), file=sys.stderr)  # fmt: skip
    anchor = np.array(times["controller_loop"])
    out = {}
    for name, t in times.items():
        t = np.array(t)  # (rounds, [wall, cpu])
        ratio = np.median(t / anchor, axis=0)
        out[name] = {
            "steps_per_second": float(1.0 / np.median(t[:, 0])),
            "step_ms_median": float(1e3 * np.median(t[:, 0])),
            "step_ms_per_round": [round(float(1e3 * v), 3) for v in t[:, 0]],
            "ratio_to_anchor": float(ratio[0]),
            "overhead": float(ratio[0] - 1.0),
            "cpu_step_ms_median": float(1e3 * np.median(t[:, 1])),
            "cpu_ratio_to_anchor": float(ratio[1]),
            "cpu_overhead": float(ratio[1] - 1.0),
        }
    return out


def episodes(scenario, count: int) -> dict:
    rows = {}
    setups = {
        "paper": ({}, lambda env: CoverageTrackerPolicy.for_env(env)),
        "random": ({}, lambda env: RandomPolicy(env, seed=1)),
        "random_no_filter": ({"safety_filter": False}, lambda env: RandomPolicy(env, seed=1)),
    }
    for name, (options, make_policy) in setups.items():
        env = TrackingParallelEnv(scenario, **options)
        policy = make_policy(env)
        results = []
        for seed in range(count):
            t0 = time.perf_counter()
            ep = rollout(env, policy, seed=seed)
            seconds = time.perf_counter() - t0
            m = compute_metrics(env.loop.scenario, env.log, env.loop.robotarium.errors, seed,
                                env.loop.current.plan.points)  # fmt: skip
            results.append({
                "seed": seed, "return": ep.team_return, "steps": ep.steps,
                "terminated": ep.terminated, "mean_cost": float(np.mean(m["cost"])),
                "final_rmse": m["final_rmse"], "robotarium_errors": ep.robotarium_errors,
                "violations": ep.violations, "steps_per_second": ep.steps / seconds,
            })  # fmt: skip
            print(f"{name} seed {seed}: return {ep.team_return:.3f} over {ep.steps} steps",
                  file=sys.stderr)  # fmt: skip
        env.close()
        rows[name] = {
            "episodes": results,
            "mean_return": float(np.mean([r["return"] for r in results])),
        }
    return rows


NAMES = {
    "controller_loop": "the controller loop alone (anchor)",
    "env_paper": "environment + paper policy",
    "env_paper_own_coverage": "environment + paper policy computing its own coverage",
    "env_random": "environment + random policy",
    "paper": "paper policy (39)",
    "random": "random policy, filter on",
    "random_no_filter": "random policy, filter off",
}


def markdown(result: dict) -> str:
    """The README's tables of ``result``."""
    lines = ["| run | steps/s | wall / anchor | CPU / anchor |", "|---|---|---|---|"]
    for name, t in result["timing"].items():
        lines.append(f"| {NAMES[name]} | {t['steps_per_second']:.0f} | "
                     f"{t['ratio_to_anchor']:.3f} | {t['cpu_ratio_to_anchor']:.3f} |")  # fmt: skip
    lines += ["", "| policy | return (seeds) | mean cost (17) per step | final RMSE (m) | "
              "collisions, boundary | actuator errors | violations (robot-steps) |",
              "|---|---|---|---|---|---|---|"]  # fmt: skip
    for name, row in result["returns"].items():
        eps = row["episodes"]
        returns = ", ".join(f"{e['return']:.2f}" for e in eps)
        cost = np.mean([e["mean_cost"] for e in eps])
        rmse = np.mean([np.mean(e["final_rmse"]) for e in eps])
        fatal = sum(e["robotarium_errors"]["collision"] + e["robotarium_errors"]["boundary"]
                    for e in eps)  # fmt: skip
        act = sum(e["robotarium_errors"]["actuator"] for e in eps)
        v = {k: sum(e["violations"][k] for e in eps) for k in eps[0]["violations"]}
        vs = ", ".join(f"{k} {n}" for k, n in v.items())
        lines.append(f"| {NAMES[name]} | {returns} | {cost:.4f} | {rmse:.3f} | {fatal} | "
                     f"{act} | {vs} |")  # fmt: skip
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="paper")
    parser.add_argument("--steps", type=int, default=300, help="timed steps per round")
    parser.add_argument("--repeats", type=int, default=5, help="timing rounds")
    parser.add_argument("--episodes", type=int, default=3, help="seeds for the returns table")
    parser.add_argument("--markdown", action="store_true", help="the README's tables on stderr")
    args = parser.parse_args(argv)
    scenario = load_scenario(args.scenario)
    result = {
        "scenario": scenario.name,
        "load_average_before": list(os.getloadavg()),
        "timing": timing(scenario, args.steps, args.repeats),
        "returns": episodes(scenario, args.episodes) if args.episodes > 0 else {},
        "load_average_after": list(os.getloadavg()),
    }
    json.dump(result, sys.stdout, indent=2)
    print()
    if args.markdown:
        print(markdown(result), file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
