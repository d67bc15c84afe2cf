"""`hetcov sweep` on real Dask: specs, stored runs, resuming, failing runs, a killed worker, a
separate scheduler and workers, determinism across workers; the summary's statistics
against scipy."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
import tomllib
from importlib import resources
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pyarrow.parquet as pq  # noqa: E402
import pytest  # noqa: E402
import scipy.stats  # noqa: E402

from robotarium_shim.app.cli import main  # noqa: E402
from robotarium_shim.app.scenario_io import to_toml  # noqa: E402
from robotarium_shim.app.sweep import execute_run, local_cluster, run_sweep  # noqa: E402
from robotarium_shim.app.sweep_spec import SpecError, load_spec, spec_from_mapping  # noqa: E402
from robotarium_shim.app.sweep_summary import (  # noqa: E402
    HEADLINE,
    bootstrap_interval,
    paired_differences,
    summarize,
)

ROOT = Path(__file__).resolve().parents[1]
HETCOV = [sys.executable, "-m", "robotarium_shim.app.cli"]
HEADLINE_COLUMNS = [column for column, _, _ in HEADLINE]


def write_spec(folder: Path, *, variants=("paper", "lloyd"), seeds=(0, 1), steps=8,
               scenarios=("paper",), parameters=None) -> Path:  # fmt: skip
    lines = [
        "[sweep]",
        'name = "tiny"',
        f"scenarios = {json.dumps(list(scenarios))}",
        f"variants = {json.dumps(list(variants))}",
        f"seeds = {json.dumps(list(seeds))}",
        f"steps = {steps}",
    ]
    if parameters:
        lines.append("[parameters]")
        lines += [f"{k} = {json.dumps(v)}" for k, v in parameters.items()]
    path = folder / "spec.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def records(out: Path) -> dict[str, dict]:
    return {p.parent.name: json.loads(p.read_text()) for p in sorted(out.glob("runs/*/run.json"))}


def metrics_without_timings(metrics: dict) -> dict:
    return {k: v for k, v in metrics.items() if k != "step_time_ms"}


@pytest.fixture(scope="module")
def cluster_client():
    from distributed import Client

    cluster = local_cluster(2)
    client = Client(cluster)
    yield client
    client.close()
    cluster.close()


# --- specs -------------------------------------------------------------------------------


def test_the_shipped_spec_is_224_runs_of_the_paper_scenario():
    spec = load_spec("paper-baselines.toml")
    tasks = spec.tasks()
    assert len(tasks) == 224 and len({t.run_id for t in tasks}) == 224
    assert {t.variant for t in tasks} == {
        "paper", "neumann0", "neumann2", "no-feedforward", "lloyd", "homogeneous",
        "no-heterogeneous-zones",
    }  # fmt: skip
    assert {t.seed for t in tasks} == set(range(32)) and {t.steps for t in tasks} == {1000}
    assert [t.run_id for t in load_spec("paper-baselines").tasks()] == [t.run_id for t in tasks]


def test_a_grid_multiplies_the_runs_and_every_value_is_its_own_key(tmp_path):
    spec = load_spec(write_spec(tmp_path, parameters={"kappa": [0.5, 1, 2]}))
    tasks = spec.tasks()
    assert len(tasks) == 3 * 2 * 2
    assert sorted({t.scenario.controller.kappa for t in tasks}) == [0.5, 1.0, 2.0]
    assert len({t.run_id for t in tasks}) == len(tasks)
    longer = load_spec(write_spec(tmp_path, steps=9, parameters={"kappa": [0.5, 1, 2]}))
    assert not {t.run_id for t in longer.tasks()} & {t.run_id for t in tasks}


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        ({"variants": ["paper", "voronoi"]}, r"sweep\.variants: unknown variant 'voronoi'"),
        ({"seeds": {"first": 3, "last": 1}}, r"sweep\.seeds: last must be >= first"),
        ({"seeds": [0, 0]}, r"sweep\.seeds: must be \{first = A, last = B\} or a list"),
        ({"steps": 0}, r"sweep\.steps: must be a positive integer, got 0"),
        ({"seed": 3}, r"sweep\.seed: unknown field"),
    ],
)
def test_bad_specs_name_the_field(edit, message):
    data = {"sweep": {"scenarios": ["paper"], "variants": ["paper"], "seeds": [0], "steps": 5}}
    data["sweep"].update(edit)
    with pytest.raises(SpecError, match=message):
        spec_from_mapping(data, Path.cwd())


@pytest.mark.parametrize(
    ("parameters", "message"),
    [
        ({"kappa": [0]}, r"kappa = 0: .*controller\.kappa: must be > 0, got 0"),
        ({"gain": [1.0]}, r"parameters\.gain: found in no table of the scenario"),
        ({"class_k": ["linear"]}, r"parameters\.class_k: found in no table"),
        ({"controller.neumann_terms": [2]}, r"set by the variants or the sweep"),
        ({"volcano.height": [2]}, r"the scenario has no table \[volcano\]"),
    ],
)
def test_bad_parameters_name_the_parameter_and_the_field(tmp_path, parameters, message):
    with pytest.raises(SpecError, match=message):
        load_spec(write_spec(tmp_path, parameters=parameters)).tasks()


def test_command_line_mistakes_are_one_line_each(tmp_path, capsys):
    spec = write_spec(tmp_path)
    (tmp_path / "file").write_text("")
    (tmp_path / "latin1.toml").write_bytes(b"[sweep]\nname = '\xe9'\n")
    cases = [
        (["sweep", str(spec), "--out", str(tmp_path / "file")], "exists and is not a folder"),
        (["sweep", str(tmp_path / "nope.toml"), "--out", str(tmp_path / "S")],
         "no such sweep spec (shipped: noise-rules.toml, paper-baselines.toml)"),
        (["sweep", str(tmp_path / "latin1.toml"), "--out", str(tmp_path / "S")],
         "cannot read it as UTF-8 text"),
        (["sweep", str(spec)], "sweep needs SPEC and --out DIR (or --compare DIR)"),
        (["sweep", "--compare", str(tmp_path)], "no summary there"),
        (["sweep", str(spec), "--out", str(tmp_path / "S"), "--workers", "2", "--scheduler",
          "tcp://127.0.0.1:1"], "--workers is for the local cluster"),
    ]  # fmt: skip
    for argv, message in cases:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1, err
    assert not (tmp_path / "S").exists()


# --- statistics --------------------------------------------------------------------------


def test_bootstrap_interval_agrees_with_scipy():
    x = np.random.default_rng(7).gamma(2.0, 1.0, size=40)
    low, high = bootstrap_interval(x, np.random.default_rng(1), resamples=20000)
    ref = scipy.stats.bootstrap((x,), np.mean, n_resamples=20000, method="percentile",
                                confidence_level=0.95, rng=np.random.default_rng(2))  # fmt: skip
    width = ref.confidence_interval.high - ref.confidence_interval.low
    assert abs(low - ref.confidence_interval.low) < 0.03 * width
    assert abs(high - ref.confidence_interval.high) < 0.03 * width


def test_summary_is_over_completed_runs_and_counts_the_failed_ones():
    rng = np.random.default_rng(0)
    rows = [{"scenario": "paper", "variant": "lloyd", "seed": s, "completed": True,
             "final_cost": float(rng.random()), "seconds": 1.0} for s in range(9)]  # fmt: skip
    rows.append({"scenario": "paper", "variant": "lloyd", "seed": 9, "completed": False,
                 "final_cost": 1e9})  # fmt: skip
    lines = {ln["metric"]: ln for ln in summarize(rows)}
    values = np.array([r["final_cost"] for r in rows[:9]])
    assert lines["runs_failed"]["mean"] == 1
    cost = lines["final_cost"]
    assert cost["n"] == 9 and "seconds" not in lines
    assert cost["mean"] == pytest.approx(values.mean())
    assert cost["std"] == pytest.approx(values.std(ddof=1))
    assert cost["median"] == pytest.approx(np.median(values))
    assert cost["ci_low"] < cost["mean"] < cost["ci_high"]


def test_paired_differences_subtract_the_paper_run_of_the_same_seed():
    rng = np.random.default_rng(1)
    spread = rng.normal(0.0, 1.0, size=12)  # seed-to-seed spread, common to both variants
    rows = []
    for seed, common in enumerate(spread):
        rows.append({"scenario": "paper", "variant": "paper", "seed": seed, "completed": True,
                     "final_cost": 10.0 + common})  # fmt: skip
        rows.append({"scenario": "paper", "variant": "lloyd", "seed": seed,  # seed 3 failed
                     "completed": seed != 3, "final_cost": 10.5 + common + 0.01 * seed})  # fmt: skip
    (line,) = paired_differences(rows)
    expected = [0.5 + 0.01 * s for s in range(12) if s != 3]
    assert (line["variant"], line["metric"], line["n"]) == ("lloyd", "final_cost", 11)
    assert line["mean"] == pytest.approx(np.mean(expected))
    width = line["ci_high"] - line["ci_low"]
    assert width < 0.05  # the common spread cancels
    unpaired = summarize(rows)
    cost = next(ln for ln in unpaired if ln["variant"] == "lloyd" and ln["metric"] == "final_cost")
    assert cost["ci_high"] - cost["ci_low"] > 10 * width


# --- runs on Dask ------------------------------------------------------------------------


def test_a_sweep_writes_its_rows_and_a_rerun_runs_nothing(tmp_path, capsys, cluster_client):
    spec = write_spec(tmp_path)
    out = tmp_path / "S"
    first = run_sweep(load_spec(spec), out, client=cluster_client, progress=False)
    assert (first.total, first.executed, first.failed) == (4, 4, 0)
    table = pq.read_table(out / "runs.parquet")
    assert table.num_rows == 4
    rows = table.to_pylist()
    assert {(r["variant"], r["seed"]) for r in rows} == {(v, s) for v in ("paper", "lloyd")
                                                         for s in (0, 1)}  # fmt: skip
    for row in rows:
        assert row["completed"] and row["steps"] == 8
        for column in [*HEADLINE_COLUMNS, "final_rmse.t1", "final_rmse.t2", "nees.t2",
                       "per_robot.r5.distance_travelled", "collisions"]:  # fmt: skip
            assert row[column] is not None, column
        metrics = json.loads((out / "runs" / row["run_id"] / "metrics.json").read_text())
        assert row["final_rmse.t2"] == metrics["final_rmse"][1]
        assert row["nees.mean"] == pytest.approx(np.mean(metrics["nees"]))
    summary = (out / "summary.csv").read_text()
    assert "paper,lloyd,,final_rmse.mean,2," in summary
    assert "paper,lloyd,,final_rmse.mean,2," in (out / "paired.csv").read_text()
    assert (out / "comparison.png").stat().st_size > 10_000
    before = {k: v["worker"] for k, v in records(out).items()}
    assert main(["sweep", str(spec), "--out", str(out), "--quiet"]) == 0
    second = json.loads(capsys.readouterr().out.splitlines()[-1])
    assert (second["skipped"], second["executed"]) == (4, 0)
    assert {k: v["worker"] for k, v in records(out).items()} == before
    assert main(["sweep", "--compare", str(out)]) == 0
    table_text = capsys.readouterr().out
    assert "lloyd" in table_text and "final_rmse.mean" in table_text
    assert "each variant minus paper, seed by seed:" in table_text
    read_runs_as_the_readme_says(out)


def read_runs_as_the_readme_says(out: Path) -> None:
    """The README's snippet for runs.parquet, run on ``out`` in a Python where pandas cannot
    be imported (the sweep extra alone)."""
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
    snippet = readme.split("Reading `runs.parquet`", 1)[1].split("```python\n", 1)[1]
    snippet = snippet.split("```", 1)[0].replace(
        '"S/runs.parquet"', repr(str(out / "runs.parquet"))
    )
    guard = (  # the sweep extra has no pandas: importing it fails as it does when absent
        "import sys\nclass NoPandas:\n    def find_spec(self, name, path=None, target=None):\n"
        "        if name.split('.')[0] == 'pandas':\n"
        "            raise ModuleNotFoundError(\"No module named 'pandas'\")\n"
        "sys.meta_path.insert(0, NoPandas())\n"
    )
    done = subprocess.run([sys.executable, "-c", guard + snippet], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("4 runs;")


def close_robots_scenario(folder: Path) -> Path:
    """The paper scenario with robot 2 1e-13 m beside robot 1 (the coverage refuses it)."""
    text = (resources.files("robotarium_shim.app") / "scenarios" / "paper.toml").read_text()
    data = tomllib.loads(text)
    x, y, theta = data["robots"][0]["initial_pose"]
    data["robots"][1]["initial_pose"] = [x + 1e-13, y, theta]
    path = folder / "close.toml"
    path.write_text(to_toml(data))
    return path


def test_a_run_that_raises_is_recorded_with_its_error_and_the_others_finish(
    tmp_path, cluster_client
):
    close_robots_scenario(tmp_path)
    spec = load_spec(write_spec(tmp_path, scenarios=("paper", "close.toml"), variants=["paper"]))
    report = run_sweep(spec, tmp_path / "S", client=cluster_client, progress=False)
    assert (report.total, report.executed, report.failed) == (4, 4, 2)
    rows = {(r["scenario"], r["seed"]): r for r in pq.read_table(tmp_path / "S" / "runs.parquet")
            .to_pylist()}  # fmt: skip
    assert rows[("paper", 0)]["completed"] and rows[("paper", 1)]["error"] is None
    for seed in (0, 1):
        failed = rows[("close", seed)]
        assert failed["completed"] is False
        assert failed["error"].startswith("ValueError: ") and "robots" in failed["error"]
    summary = (tmp_path / "S" / "summary.csv").read_text()
    assert "close,paper,,runs_failed,1,2," in summary
    assert main(["sweep", "--compare", str(tmp_path / "S")]) == 0
    again = run_sweep(spec, tmp_path / "S", client=cluster_client, progress=False)
    assert (again.skipped, again.executed) == (4, 0)  # a failed run is a finished run
    retried = run_sweep(spec, tmp_path / "S", client=cluster_client, progress=False,
                        retry_failed=True)  # fmt: skip
    assert (retried.skipped, retried.executed, retried.failed) == (2, 2, 2)


def test_a_task_that_raises_outside_the_run_loop_is_a_record_not_an_exception():
    spec = spec_from_mapping(
        {"sweep": {"scenarios": ["paper"], "variants": ["paper"], "seeds": [0], "steps": 2}},
        Path.cwd(),
    )
    (task,) = spec.tasks()
    broken = type(task)(**{**task.__dict__, "scenario": None})
    result = execute_run(broken)
    assert result["record"]["completed"] is False
    assert result["record"]["error"].startswith("AttributeError: ")


def test_the_same_run_on_two_workers_gives_identical_metrics(tmp_path, cluster_client):
    spec = load_spec(write_spec(tmp_path, variants=["homogeneous"], seeds=[3], steps=30))
    (task,) = spec.tasks()
    workers = sorted(cluster_client.scheduler_info()["workers"])
    assert len(workers) == 2
    results = [
        cluster_client.submit(
            execute_run, task, key=f"twice-{w}", workers=[w], pure=False
        ).result()  # fmt: skip
        for w in workers
    ]
    assert results[0]["record"]["worker"] != results[1]["record"]["worker"]
    a, b = (json.loads(r["files"]["metrics.json"]) for r in results)
    assert a["completed"] and a["steps"] == 30
    assert metrics_without_timings(a) == metrics_without_timings(b)
    assert results[0]["files"]["scenario.toml"] == results[1]["files"]["scenario.toml"]


@pytest.mark.slow  # processes of their own: ~5-25 s each
def test_a_worker_killed_mid_sweep_loses_no_finished_row(tmp_path):
    from distributed import Client

    spec = load_spec(write_spec(tmp_path, variants=["paper", "lloyd", "neumann0"], seeds=[0, 1],
                                steps=30))  # fmt: skip
    out = tmp_path / "S"
    killed: dict = {}
    stored: dict[str, bytes] = {}

    with local_cluster(2) as cluster, Client(cluster) as client:

        def kill_a_busy_worker(task, record):
            stored[task.run_id] = (out / "runs" / task.run_id / "run.json").read_bytes()
            if killed:
                return
            pids = client.run(os.getpid)
            for address, keys in client.processing().items():
                if keys:
                    killed.update(pid=pids[address], keys=set(keys))
                    os.kill(pids[address], signal.SIGKILL)
                    return

        report = run_sweep(spec, out, client=client, progress=False,
                           on_result=kill_a_busy_worker)  # fmt: skip
    assert killed, "no worker was busy after the first run"
    assert (report.executed, report.failed) == (6, 0)
    recs = records(out)
    assert len(recs) == 6 and all(r["completed"] for r in recs.values())
    # every run stored before the kill is still there, byte for byte
    for run_id, content in stored.items():
        assert (out / "runs" / run_id / "run.json").read_bytes() == content
    # the run the killed worker held ran again on a live worker
    rerun = [r for k, r in recs.items() if f"hetcov-run-{k}" in killed["keys"]]
    assert rerun and all(not r["worker"].endswith(f":{killed['pid']}") for r in rerun)
    assert pq.read_table(out / "runs.parquet").num_rows == 6


@pytest.mark.slow  # processes of their own: ~5-25 s each
def test_an_interrupted_sweep_finishes_only_the_remaining_runs_when_rerun(tmp_path):
    spec = write_spec(tmp_path, variants=["paper", "lloyd"], seeds=[0, 1], steps=20)
    out = tmp_path / "S"
    argv = [*HETCOV, "sweep", str(spec), "--out", str(out), "--workers", "1", "--quiet"]
    proc = subprocess.Popen(argv, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))  # fmt: skip
    deadline = time.monotonic() + 120
    while not list(out.glob("runs/*/run.json")) and time.monotonic() < deadline:
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGINT)  # as Ctrl-C in a terminal: the whole process group
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr[-2000:]
    assert "Traceback" not in stderr  # the workers leave the interrupt to the client
    first = json.loads(stdout.splitlines()[-1])
    assert first["interrupted"] and 1 <= first["executed"] < 4
    kept = {k: (out / "runs" / k / "run.json").read_bytes() for k in records(out)}
    assert len(kept) == first["executed"]
    assert pq.read_table(out / "runs.parquet").num_rows == first["executed"]
    again = subprocess.run(argv, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr[-2000:]
    second = json.loads(again.stdout.splitlines()[-1])
    assert (second["skipped"], second["executed"]) == (first["executed"], 4 - first["executed"])
    assert all((out / "runs" / k / "run.json").read_bytes() == v for k, v in kept.items())
    assert pq.read_table(out / "runs.parquet").num_rows == 4


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow  # processes of their own: ~5-25 s each
def test_a_sweep_runs_on_a_separate_scheduler_and_worker(tmp_path, capsys):
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = os.environ | {"PYTHONPATH": str(ROOT)}
    dask = [sys.executable, "-m", "dask"]
    procs = [subprocess.Popen([*dask, "scheduler", "--host", "127.0.0.1", "--port", str(port),
                               "--no-dashboard"], env=env, stderr=subprocess.DEVNULL)]  # fmt: skip
    try:
        procs.append(subprocess.Popen([*dask, "worker", address, "--nthreads", "1",
                                       "--nworkers", "1", "--no-dashboard"], env=env,
                                      stderr=subprocess.DEVNULL))  # fmt: skip
        spec = write_spec(tmp_path, variants=["paper"], seeds=[0, 1], steps=6)
        argv = ["sweep", str(spec), "--out", str(tmp_path / "S"), "--scheduler", address]
        assert main([*argv, "--quiet"]) == 0
        report = json.loads(capsys.readouterr().out.splitlines()[-1])
        assert (report["executed"], report["failed"]) == (2, 0)
        workers = {r["worker"] for r in records(tmp_path / "S").values()}
        assert len(workers) == 1 and not workers.pop().endswith(f":{os.getpid()}")
    finally:
        for p in reversed(procs):
            p.terminate()
            p.wait(timeout=30)


def test_an_unreachable_scheduler_is_one_line(tmp_path, capsys):
    spec = write_spec(tmp_path, variants=["paper"], seeds=[0], steps=2)
    address = f"tcp://127.0.0.1:{free_port()}"
    import dask

    with dask.config.set({"distributed.comm.timeouts.connect": "1s"}):
        argv = ["sweep", str(spec), "--out", str(tmp_path / "S"), "--scheduler", address]
        assert main(argv) == 1
    assert "hetcov: " in capsys.readouterr().err
