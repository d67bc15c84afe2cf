"""Run one Robotarium example under the parity conditions and print what rps reports, as JSON.

    python drive.py SCRIPT --target real  [--max-steps N]   # inside a venv with a real rps
    python drive.py SCRIPT --target shim  [--improved]      # hetcov's shim (PYTHONPATH = repo)

The parity conditions, the same for the real package and the shim:

* ``np.random.seed(0)`` and ``random.seed(0)`` before the script runs;
* a 2.x ``Robotarium`` is built with ``skip_initialization=True``: the robots are placed on
  their initial poses instead of being driven there (the start-up drive draws from the
  random stream in a way no second implementation reproduces);
* ``sim_in_real_time=False``; matplotlib's Agg backend, and the canvas is never rendered
  (``draw_idle`` / ``flush_events`` do nothing), so a figure costs nothing;
* the script runs as ``__main__`` from its own folder, as ``python SCRIPT`` would; a run that
  has taken ``--max-steps`` steps is stopped and recorded as not finished.

The JSON line: ``steps`` (``step()`` calls), ``errors`` (``collision``, ``boundary``,
``actuator`` step counts as the end-of-run report gives them), ``final_poses`` (3xN, at the
end-of-run call, else when the script ended), ``finished`` (the script reached ``debug()`` /
``call_at_scripts_end()``)
and ``error`` (the exception, if the script failed).  This file imports nothing of hetcov
at module level, so it runs in a venv that has only the real rps.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import runpy
import sys
import traceback
from pathlib import Path
from typing import Any

os.environ["MPLBACKEND"] = "Agg"


class StepLimit(Exception):
    """The run took more steps than allowed."""


def _quiet_canvas() -> None:
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.backend_bases import FigureCanvasBase

    FigureCanvasBase.draw_idle = lambda self, *a, **k: None  # type: ignore[method-assign]
    FigureCanvasBase.flush_events = lambda self: None  # type: ignore[method-assign]
    import matplotlib.pyplot as plt

    plt.pause = lambda interval: None  # type: ignore[assignment]
    plt.show = lambda *a, **k: None  # type: ignore[assignment]


def _error_counts(robotarium: Any) -> dict[str, int]:
    """The counts of rps's own error dict ``_errors`` (the shim keeps the same dict)."""
    raw = dict(getattr(robotarium, "_errors", {}))
    if (
        "robots_too_close" in raw
        or "exceeded_actuator_limits" in raw
        or hasattr(robotarium, "_poses")
    ):
        return {
            "collision": int(raw.get("robots_too_close", 0)),
            "boundary": int(raw.get("robots_outside_boundaries", 0)),
            "actuator": int(raw.get("exceeded_actuator_limits", 0)),
        }
    return {k: int(raw.get(k, 0)) for k in ("collision", "boundary", "actuator")}


def _poses(robotarium: Any) -> list[list[float]]:
    poses = getattr(robotarium, "_poses", None)
    if poses is None:
        poses = robotarium.poses
    return [[float(v) for v in row] for row in poses]


def instrument(
    cls: Any,
    record: dict[str, Any],
    max_steps: int,
    is_2x: Any,
    startup: bool = False,
    end_classes: tuple[Any, ...] = (),
) -> None:
    """Patch the ``Robotarium`` class ``cls`` for the parity conditions; results go to ``record``.

    ``record["objects"]`` gets one entry per ``Robotarium`` built: ``startup_steps`` (the
    ``step()`` calls its constructor made: the 2.x start-up drive), ``steps`` (those after),
    and, at its end-of-run call or when the script ends, ``errors`` and ``final_poses``.
    With ``startup`` a 2.x ``Robotarium`` keeps its start-up drive (else it is skipped).
    """
    original_init, original_step = cls.__init__, cls.step
    record.setdefault("objects", [])

    def __init__(self: Any, *args: Any, **kwargs: Any) -> None:
        if is_2x(self, kwargs) and not startup:
            kwargs["skip_initialization"] = True
        if len(args) >= 3:
            args = (*args[:2], False, *args[3:])
        else:
            kwargs["sim_in_real_time"] = False
        record["steps"] = 0
        original_init(self, *args, **kwargs)
        record["robotarium"] = self
        record["objects"].append({"startup_steps": record["steps"], "steps": 0, "ended": False})
        record.setdefault("instances", []).append(self)
        record["steps"] = 0

    def step(self: Any) -> None:
        if record.get("steps", 0) >= max_steps:
            raise StepLimit(f"stopped after {max_steps} steps")
        if "trace" in record:
            record["trace"].append(_poses(self))
        original_step(self)
        record["steps"] = record.get("steps", 0) + 1
        instances = record.get("instances", [])
        if self in instances:
            record["objects"][instances.index(self)]["steps"] += 1

    def at_end(original: Any) -> Any:
        def end(self: Any) -> Any:
            out = original(self)
            record["finished"] = True
            record["errors"] = _error_counts(self)
            record["final_poses"] = _poses(self)
            instances = record.get("instances", [])
            if self in instances:
                entry = record["objects"][instances.index(self)]
                entry.update(ended=True, errors=record["errors"], final_poses=record["final_poses"])
            return out

        return end

    cls.__init__, cls.step = __init__, step
    for owner in end_classes or (cls,):
        for name in ("debug", "call_at_scripts_end"):
            if name in vars(owner):
                setattr(owner, name, at_end(getattr(owner, name)))


def _run(script: Path, record: dict[str, Any], runner: Any) -> None:
    import numpy as np

    np.random.seed(0)  # noqa: NPY002 - rps's global stream
    random.seed(0)
    stdout = sys.stdout
    sys.stdout = _CountingOutput(stdout, record)
    try:
        runner(script)
    except StepLimit as exc:
        record["error"] = str(exc)
    except SystemExit:
        pass
    except BaseException as exc:  # noqa: BLE001 - a failing script is a result
        record["error"] = "".join(traceback.format_exception_only(type(exc), exc)).strip()
        record["traceback"] = traceback.format_exc(limit=-4)
    finally:
        sys.stdout = stdout


def run_real(
    script: Path, max_steps: int, trace: list | None = None, startup: bool = False
) -> dict[str, Any]:
    """Run ``script`` against the installed real rps."""
    import rps.robotarium as real

    record: dict[str, Any] = {"finished": False}
    if trace is not None:
        record["trace"] = trace
    gen2 = hasattr(real.Robotarium, "debug")
    instrument(real.Robotarium, record, max_steps, lambda self, kw: gen2, startup)

    def runner(path: Path) -> None:
        sys.argv = [str(path)]
        sys.path.insert(0, str(path.parent))
        os.chdir(path.parent)
        runpy.run_path(str(path), run_name="__main__")

    _run(script, record, runner)
    return _finish(record)


def _finish(record: dict[str, Any]) -> dict[str, Any]:
    """Errors and poses of a script that never made the end-of-run call (if it built one),
    and of each object that never made it."""
    robotarium = record.get("robotarium")
    if robotarium is not None and "errors" not in record:
        record["errors"] = _error_counts(robotarium)
        record["final_poses"] = _poses(robotarium)
    for entry, instance in zip(record.get("objects", []), record.pop("instances", []), strict=True):
        if "errors" not in entry:
            entry.update(errors=_error_counts(instance), final_poses=_poses(instance))
    return record


REPORT_HEADS = ("##### DEBUG OUTPUT #####", "Your simulation took approximately")


class _CountingOutput:
    """stdout that counts the end-of-run reports printed through it."""

    def __init__(self, out: Any, record: dict[str, Any]) -> None:
        self.out, self.record = out, record
        record["reports"] = 0

    def write(self, text: str) -> int:
        self.record["reports"] += sum(text.count(head) for head in REPORT_HEADS)
        return self.out.write(text)

    def flush(self) -> None:
        self.out.flush()

    def __getattr__(self, name: str) -> Any:
        return getattr(self.out, name)


def run_shim(
    script: Path,
    max_steps: int,
    improved: bool,
    trace: list | None = None,
    startup: bool = False,
    generation: str = "auto",
) -> dict[str, Any]:
    """Run ``script`` through ``hetcov robotarium run``'s machinery (headless, not paced)."""
    from robotarium_shim.rps import robotarium as shim
    from robotarium_shim.rps.script_runner import run_script

    record: dict[str, Any] = {"finished": False}
    if trace is not None:
        record["trace"] = trace

    def is_2x(self: Any, kwargs: dict[str, Any]) -> bool:
        from robotarium_shim.rps.robotarium import _Gen2Robotarium

        return isinstance(self, _Gen2Robotarium)

    ends = (shim._ClassicNames, shim._Gen2Names)  # the end-of-run calls of each generation
    instrument(shim.Robotarium, record, max_steps, is_2x, startup, ends)
    _run(
        script,
        record,
        lambda path: run_script(
            path, no_figure=False, no_real_time=True, improved=improved, generation=generation
        ),
    )
    return _finish(record)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("script", type=Path)
    parser.add_argument("--target", choices=("real", "shim"), required=True)
    parser.add_argument("--max-steps", type=int, default=60000)
    parser.add_argument("--improved", action="store_true")
    parser.add_argument("--trace", type=Path, help="save the poses before every step (.npy)")
    parser.add_argument(
        "--startup", action="store_true", help="keep the 2.x start-up drive (seeded as above)"
    )
    parser.add_argument("--generation", default="auto", help="shim: hetcov's --generation")
    args = parser.parse_args(argv)
    _quiet_canvas()
    script = args.script.resolve()
    trace = [] if args.trace else None
    if args.target == "real":
        record = run_real(script, args.max_steps, trace, args.startup)
    else:
        record = run_shim(
            script, args.max_steps, args.improved, trace, args.startup, args.generation
        )
    record.pop("robotarium", None)
    if args.trace:
        import numpy as np

        np.save(args.trace, np.array(record.pop("trace")))
    sys.stdout.flush()
    print("\nPARITY-RESULT " + json.dumps(record, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
