"""Sweep benchmark: the same 16-run sweep on a local Dask cluster of 1 and of 2 workers.

The 16 runs: the paper scenario, variants paper, lloyd, neumann2 and homogeneous, seeds 0-3,
``--steps`` steps each (default 500: the tables and figure at the end, written by the
client alone, are then a small part of the time). Each cluster is started and its workers import hetcov
before the clock starts; the time is that of ``run_sweep`` into an empty folder: the runs
and the tables and figure written at the end. The one-worker sweep is the anchor.

Prints one JSON object: {"serial_s", "parallel_s", "speedup", "runs", "steps",
"run_s_serial", "run_s_parallel" (one run's mean time on its worker), "load_before",
"load_after"} (load: the 1-minute load average).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
os.environ["PYTHONPATH"] = os.pathsep.join(  # the worker processes import hetcov from here
    p for p in (str(ROOT), os.environ.get("PYTHONPATH", "")) if p
)

from robotarium_shim.app.sweep import local_cluster, run_sweep  # noqa: E402
from robotarium_shim.app.sweep_spec import spec_from_mapping  # noqa: E402


def warm(client) -> None:
    def imports() -> None:
        import matplotlib

        matplotlib.use("Agg")
        import robotarium_shim.app.experiment  # noqa: F401
        import robotarium_shim.app.figures  # noqa: F401 - what a run's first step loads

    client.run(imports)


def timed_sweep(spec, workers: int) -> tuple[float, float]:
    """The sweep's wall time and the mean time of one run on its worker."""
    from distributed import Client

    with local_cluster(workers) as cluster, Client(cluster) as client:
        client.wait_for_workers(workers)
        warm(client)
        with tempfile.TemporaryDirectory() as out:
            start = time.perf_counter()
            report = run_sweep(spec, out, client=client, progress=False)
            elapsed = time.perf_counter() - start
            records = [json.loads(p.read_text()) for p in Path(out).glob("runs/*/run.json")]
    if report.executed != 16 or report.failed:
        raise SystemExit(f"the sweep did not run cleanly: {report.as_dict()}")
    return elapsed, sum(r["seconds"] for r in records) / len(records)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=500)
    args = parser.parse_args()
    spec = spec_from_mapping(
        {"sweep": {"scenarios": ["paper"], "variants": ["paper", "lloyd", "neumann2",
                   "homogeneous"], "seeds": [0, 1, 2, 3], "steps": args.steps}},
        ROOT,
    )  # fmt: skip
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot  # noqa: F401 - loaded before either clock, as pyarrow
    import pyarrow.parquet  # noqa: F401

    load_before = os.getloadavg()[0]
    serial, serial_run = timed_sweep(spec, 1)
    parallel, parallel_run = timed_sweep(spec, 2)
    print(json.dumps({
        "serial_s": round(serial, 2), "parallel_s": round(parallel, 2),
        "speedup": round(serial / parallel, 3), "runs": 16, "steps": args.steps,
        # one run's mean time on its worker: longer on 2 workers means they shared a core
        "run_s_serial": round(serial_run, 3), "run_s_parallel": round(parallel_run, 3),
        "load_before": load_before, "load_after": os.getloadavg()[0],
    }))  # fmt: skip


if __name__ == "__main__":
    main()
