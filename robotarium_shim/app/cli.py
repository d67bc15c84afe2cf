"""The ``hetcov`` command line."""

from __future__ import annotations

import argparse
import contextlib
import difflib
import json
import os
import sys
from collections.abc import Callable, Iterable
from pathlib import Path

from controllers.config import ScenarioError
from robotarium_shim.backends.base import BackendError


class HetcovParser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose (sub)command reports an unknown option itself: with its
    own usage line and the closest option it knows ("did you mean --seed?"), instead of the
    top-level usage that argparse shows for a subcommand's stray argument."""

    def parse_known_args(self, args=None, namespace=None):  # noqa: D102 - argparse's
        namespace, extras = super().parse_known_args(args, namespace)
        if extras:
            self.error(unrecognized_message(extras, self._option_string_actions))
        return namespace, extras


def nearest_options(extras: list[str], known: Iterable[str]) -> dict[str, str]:
    """Each option among ``extras`` that is close to a known ``--option``: that option."""
    options = [o for o in known if o.startswith("--")]
    hints = {}
    for arg in extras:
        name = arg.split("=", 1)[0]
        if name.startswith("-") and (close := difflib.get_close_matches(name, options, n=1)):
            hints[name] = close[0]
    return hints


def did_you_mean(hints: dict[str, str]) -> str:
    """``did you mean --x?`` for one hint, ``--a: did you mean --b?; ...`` for several."""
    if len(hints) == 1:
        return f"did you mean {next(iter(hints.values()))}?"
    return "; ".join(f"{a}: did you mean {b}?" for a, b in hints.items())


def unrecognized_message(extras: list[str], known: Iterable[str]) -> str:
    """``unrecognized arguments: ...``, with the nearest known option for each unknown one."""
    message = f"unrecognized arguments: {' '.join(extras)}"
    hints = nearest_options(extras, known)
    return f"{message} ({did_you_mean(hints)})" if hints else message


def _int_at_least(minimum: int, what: str) -> Callable[[str], int]:
    """An argparse type: an integer >= ``minimum``; one message for every bad value."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = None
        if value is None or value < minimum:
            raise argparse.ArgumentTypeError(f"must be {what}, got {text!r}")
        return value

    parse.__name__ = what.replace(" ", "_")  # argparse names the type in some messages
    return parse


_non_negative_int = _int_at_least(0, "a non-negative integer (0, 1, 2, ...)")
_positive_int = _int_at_least(1, "a positive integer (1, 2, 3, ...)")


def _positive_seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number of seconds, got {text!r}") from None
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"must be a positive number of seconds, got {text}")
    return value


@contextlib.contextmanager
def solver_output_to_stderr():
    """Send whatever native code prints to file descriptor 1 (a solver's banner) to stderr
    while a run executes, so that stdout carries only hetcov's JSON summary."""
    sys.stdout.flush()
    try:
        saved = os.dup(1)
    except OSError:  # no real stdout (embedded): nothing to protect
        yield
        return
    try:
        os.dup2(2, 1)
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


def interactive_backend() -> str | None:
    """The matplotlib backend a window would use, or ``None`` when only a non-interactive
    one is available (no display: matplotlib falls back to Agg, or ``MPLBACKEND`` names a
    file backend)."""
    import matplotlib
    import matplotlib.pyplot  # noqa: F401 - resolves the "auto" backend

    backend = matplotlib.get_backend().lower()
    try:
        from matplotlib.backends import BackendFilter, backend_registry

        file_backends = set(backend_registry.list_builtin(BackendFilter.NON_INTERACTIVE))
    except ImportError:  # matplotlib < 3.9
        from matplotlib import rcsetup

        file_backends = {b.lower() for b in rcsetup.non_interactive_bk}
    return None if backend in file_backends else backend


def _run(args: argparse.Namespace) -> int:
    import matplotlib

    if args.show and interactive_backend() is None:
        print(f"hetcov: warning: --show needs a display, and matplotlib has none here (backend "
              f"{matplotlib.get_backend()!r}; DISPLAY={os.environ.get('DISPLAY', '')!r}): running "
              f"headless, the figures are written as usual", file=sys.stderr)  # fmt: skip
        args.show = False
    if not args.show:
        matplotlib.use("Agg")
    from controllers.config import team_fit_warnings, with_variant
    from robotarium_shim.app.experiment import OutputError, run_experiment
    from robotarium_shim.app.scenario_io import load_scenario

    if args.robots is not None or args.targets is not None:
        if args.scenario != "swarm":
            print(
                "hetcov: --robots and --targets size a swarm scenario: use them with "
                f"--scenario swarm (got --scenario {args.scenario})",
                file=sys.stderr,
            )
            return 2
        from robotarium_shim.app.scenario_io import swarm_scenario

        scenario = swarm_scenario(args.robots or 200, args.targets or 10, args.layout_seed)
    else:
        scenario = load_scenario(args.scenario)
    if args.variant is not None:
        scenario = with_variant(scenario, args.variant)
    if (args.vehicle or args.vehicles or args.signing_key) and args.backend == "sim":
        print("hetcov: --vehicle, --vehicles and --signing-key need --backend mavlink or mixed",
              file=sys.stderr)  # fmt: skip
        return 2
    if args.vehicle and args.vehicles:
        print("hetcov: --vehicles chooses the emulators hetcov starts; with --vehicle URLs "
              "each vehicle's HEARTBEAT says what it is", file=sys.stderr)  # fmt: skip
        return 2
    options = {}
    if args.backend != "sim":
        options = {
            "vehicles": list(args.vehicle),
            "autopilot": args.autopilot,
            "takeoff_altitude": args.takeoff_altitude,
        }
        if args.vehicles is not None:
            options["vehicle_kinds"] = args.vehicles
        if args.signing_key is not None:
            options["signing_key"] = args.signing_key
    for warning in team_fit_warnings(scenario):
        print(f"hetcov: warning: {warning}", file=sys.stderr)
    if args.video and not _video_available():
        return 2
    try:
        with solver_output_to_stderr():
            result = run_experiment(
                scenario,
                args.out,
                steps=args.steps,
                seed=args.seed,
                show=args.show,
                progress=not args.quiet,
                backend=args.backend,
                backend_options=options,
            )
    except OutputError as exc:
        print(f"hetcov: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # before the first step: nothing was logged yet
        print("hetcov: interrupted before the run started", file=sys.stderr)
        return 130
    except (BackendError, ValueError) as exc:
        print(f"hetcov: {exc}", file=sys.stderr)
        return 1
    files = list(result.files)
    if args.video and len(result.log):
        files += _write_video(result.out_dir, scenario, result.log.arrays(), result.write_errors,
                              quiet=args.quiet)  # fmt: skip
    m = result.metrics
    summary = {
        key: m[key]
        for key in (
            "steps",
            "seed",
            "collisions",
            "boundary_violations",
            "actuator_limit_violations",
            "min_pairwise_distance",
            "min_zone_margin",
            "within_2sigma",
            "nees",
            "final_rmse",
            "multi_robot_fraction",
            "step_time_ms",
        )
        if key in m
    }
    print(json.dumps(summary, indent=1))
    print(f"wrote into {result.out_dir}: {', '.join(f.name for f in files)}")
    for name, why in result.write_errors.items():
        print(f"hetcov: could not write {result.out_dir / name}: {why}", file=sys.stderr)
    relaxed = m["safety_filter"]["relaxed"] + m["safety_filter"]["braked"]
    if m["steps"] and relaxed > m["steps"] / 2:
        print(f"hetcov: warning: the safety filter found no safe solution in {relaxed} of "
              f"{m['steps']} steps (relaxed or braked): the team does not fit its constraints",
              file=sys.stderr)  # fmt: skip
    if result.write_errors:
        return 1
    if not m["completed"]:
        print(f"run stopped early: {m['error']}", file=sys.stderr)
        return 1
    return 0


def _video_available() -> bool:
    """Whether the video encoder is installed (else one line on stderr)."""
    from robotarium_shim.app.video import VideoUnavailable, encoder

    try:
        encoder()
    except VideoUnavailable as exc:
        print(f"hetcov: --video: {exc}", file=sys.stderr)
        return False
    return True


def _write_video(
    out: Path, scenario, arrays: dict, write_errors: dict[str, str], *, quiet: bool
) -> list[Path]:
    """Write ``run.mp4`` of a run into ``out``: ``[its path]``, or ``[]`` with the reason in
    ``write_errors``."""
    from robotarium_shim.app.video import VIDEO_FILE, write_video

    try:
        write_video(out / VIDEO_FILE, scenario, arrays, progress=not quiet)
    except OSError as exc:
        write_errors[VIDEO_FILE] = str(exc)
        return []
    except KeyboardInterrupt:
        write_errors[VIDEO_FILE] = "skipped: interrupted while encoding the video"
        return []
    return [out / VIDEO_FILE]


def _export(args: argparse.Namespace) -> int:
    from robotarium_shim.app.export import (
        ExportError,
        experiment_form,
        export_robotarium,
        robotarium_misfits,
    )
    from robotarium_shim.app.scenario_io import load_scenario

    try:
        files = export_robotarium(args.scenario, args.out, allow_misfit=args.no_check)
    except (FileExistsError, ExportError) as exc:
        print(f"hetcov: {exc}", file=sys.stderr)
        return 2
    for misfit in robotarium_misfits(load_scenario(args.scenario)):  # only with --no-check
        print(f"hetcov: warning: {misfit}: the Robotarium will not run this submission",
              file=sys.stderr)  # fmt: skip
    size = sum(f.stat().st_size for f in files)
    print(f"wrote a Robotarium submission of {len(files)} files ({size / 1000:.1f} kB) "
          f"into {args.out}:")  # fmt: skip
    for f in files:
        print(f"  {f.name}")
    print("upload all of these files (no folders), main.py as the main file")
    rc, verdict = 0, None
    if not args.no_check:
        print(f"checking it (hetcov robotarium check {args.out}):")
        env = {"HETCOV_SHOW_FIGURE": "0", "HETCOV_REAL_TIME": "0"}
        rc, report = _check_report(args.out, args, env=env)
        verdict = None if report is None else report.verdict
    print("the Robotarium's experiment form:")
    for line in experiment_form(args.scenario, verdict):
        print(line)
    return rc


def _write_swarm(args: argparse.Namespace) -> int:
    from robotarium_shim.app.scenario_io import swarm_toml

    if args.out.is_dir():
        print(f"hetcov: --out {args.out} is a folder; name the TOML file to write", file=sys.stderr)
        return 2
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(swarm_toml(args.robots, args.targets, args.layout_seed), encoding="utf-8")
    print(f"wrote {args.out}")
    return 0


def _sitl(args: argparse.Namespace) -> int:
    from vehicles.sitl import main as sitl_main

    return int(sitl_main(list(args.sitl_args)))


def _vehicle_kinds(text: str) -> list[str]:
    kinds = [kind.strip() for kind in text.split(",")]
    if not all(kind in ("rover", "copter") for kind in kinds):
        raise argparse.ArgumentTypeError(f"expected rover or copter, comma separated, got {text!r}")
    return kinds


def _sweep(args: argparse.Namespace) -> int:
    from robotarium_shim.app.sweep_spec import SpecError

    if args.compare is not None:
        return _compare(args.compare)
    if args.spec is None or args.out is None:
        print("hetcov: sweep needs SPEC and --out DIR (or --compare DIR)", file=sys.stderr)
        return 2
    if args.workers is not None and args.scheduler is not None:
        print("hetcov: --workers is for the local cluster; not with --scheduler", file=sys.stderr)
        return 2
    try:
        import distributed  # noqa: F401
        import pyarrow  # noqa: F401
    except ImportError as exc:
        print(f"hetcov: sweep needs {exc.name}: pip install 'hetcov[sweep]'", file=sys.stderr)
        return 2
    from robotarium_shim.app.experiment import OutputError
    from robotarium_shim.app.sweep import run_sweep
    from robotarium_shim.app.sweep_spec import load_spec

    try:
        spec = load_spec(args.spec)
    except SpecError as exc:
        print(f"hetcov: {exc}", file=sys.stderr)
        return 2
    try:
        report = run_sweep(spec, args.out, workers=args.workers, scheduler=args.scheduler,
                           figures=args.figures, retry_failed=args.retry_failed,
                           progress=not args.quiet)  # fmt: skip
    except (SpecError, OutputError) as exc:
        print(f"hetcov: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # the scheduler cannot be reached, the folder cannot be written
        print(f"hetcov: {exc}", file=sys.stderr)
        return 1
    print(json.dumps(report.as_dict()))
    if report.interrupted:
        print("hetcov: sweep interrupted; run the same command again to finish it",
              file=sys.stderr)  # fmt: skip
        return 130
    return 1 if report.failed else 0


def _compare(folder: Path) -> int:
    from robotarium_shim.app.sweep_summary import BASELINE, comparison_table, read_summary_csv

    path = folder / "summary.csv"
    if not path.is_file():
        print(f"hetcov: {path}: no summary there (run hetcov sweep SPEC --out {folder})",
              file=sys.stderr)  # fmt: skip
        return 2
    print(comparison_table(read_summary_csv(path)))
    print("(mean [95% bootstrap interval of the mean] over the completed runs)")
    paired = folder / "paired.csv"
    if paired.is_file() and (lines := read_summary_csv(paired)):
        print(f"\neach variant minus {BASELINE}, seed by seed:")
        print(comparison_table(lines))
    return 0


def _add_sweep(sub: argparse._SubParsersAction) -> None:
    sweep = sub.add_parser(
        "sweep",
        help="run a study (scenarios x variants x seeds x parameters) on Dask",
        description="Run every run of SPEC as one Dask task on a local cluster (--workers) or "
        "an existing one (--scheduler); results into DIR/runs.parquet, DIR/runs/<id>/, "
        "DIR/summary.csv, DIR/paired.csv and DIR/comparison.png. Rerunning the same command "
        "skips finished runs. Shipped specs: paper-baselines.toml.",
    )
    sweep.add_argument("spec", nargs="?", help="the sweep spec (TOML), or a shipped spec's name")
    sweep.add_argument("--out", type=Path, help="output folder")
    sweep.add_argument("--workers", type=_positive_int, default=None,
                       help="worker processes of the local cluster (default: the cores)")  # fmt: skip
    sweep.add_argument("--scheduler", metavar="ADDRESS", default=None,
                       help="use the Dask cluster at ADDRESS (e.g. tcp://10.0.0.5:8786) instead "
                       "of a local one; its workers need hetcov installed")  # fmt: skip
    sweep.add_argument("--figures", action="store_true", help="write each run's figures")
    sweep.add_argument("--retry-failed", action="store_true",
                       help="run the runs recorded as failed again")  # fmt: skip
    sweep.add_argument("--quiet", action="store_true", help="no progress bar")
    sweep.add_argument("--compare", type=Path, metavar="DIR", default=None,
                       help="print the summary table of the sweep in DIR and exit")  # fmt: skip
    sweep.set_defaults(func=_sweep)


def _backend_option(text: str) -> tuple[str, object]:
    key, sep, value = text.partition("=")
    if not sep or not key.isidentifier():
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    try:
        parsed: object = json.loads(value)
    except json.JSONDecodeError:
        parsed = value
    return key, parsed


def _script_traceback(exc: BaseException, script: Path) -> None:
    """Print ``exc`` as ``python script.py`` would: the traceback from the script's own
    first frame on, without hetcov's and runpy's frames before it."""
    import traceback

    tb = exc.__traceback__
    target = str(script.resolve())
    while tb is not None and tb.tb_frame.f_code.co_filename != target:
        tb = tb.tb_next
    traceback.print_exception(type(exc), exc, tb)


def _add_script_run_options(parser: argparse.ArgumentParser) -> None:
    """The options of ``hetcov robotarium run``; they may come before or after SCRIPT."""
    parser.add_argument(
        "--backend",
        default="sim",
        help="what moves the robots: sim (default), rps (the installed real rps package) "
        "or a registered backend name",
    )
    parser.add_argument(
        "--backend-option",
        type=_backend_option,
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="option for the backend's factory (VALUE parsed as JSON when it can be); repeatable",
    )
    parser.add_argument(
        "--generation",
        choices=("auto", "classic", "2.x"),
        default="auto",
        help="rps generation to imitate; auto (default): from the names the script uses "
        "(2.x-only names such as debug() mean 2.x, classic-only ones such as "
        "call_at_scripts_end() classic; names of both are refused); the decision is printed "
        "on stderr",
    )
    parser.add_argument("--no-figure", action="store_true", help="never open the Robotarium figure")
    parser.add_argument(
        "--no-real-time", action="store_true", help="do not pace steps at 0.033 s wall-clock time"
    )
    parser.add_argument(
        "--improved",
        action="store_true",
        help="use hetcov's improved rps utilities (exact certificates that keep the wheels "
        "within their limits, rps's bugs fixed, noise-free sensors) instead of the script's "
        "rps generation's own behaviour; see robotarium_shim/rps/utilities/DIFFERENCES.md",
    )


def _split_script_args(args: argparse.Namespace) -> None:
    """hetcov's own options written after SCRIPT (``run my.py --no-figure``, as the docs
    show) are hetcov's, not the script's: argparse hands everything after SCRIPT to the
    script.  What follows ``--`` is the script's (:func:`main` cuts it off before argparse,
    which would drop the ``--``), as is anything before it that is not hetcov's (a script's
    own ``--flag``); such an option that is close to one of hetcov's is passed on with a
    warning naming the option it resembles, never silently."""
    mine, theirs = list(args.script_args), list(getattr(args, "after_double_dash", []))
    if not mine:
        args.script_args = theirs
        return
    options = argparse.ArgumentParser(
        prog="hetcov robotarium run SCRIPT", add_help=False, allow_abbrev=False
    )
    _add_script_run_options(options)
    _, extras = options.parse_known_args(mine, namespace=args)
    unknown = [e for e in extras if e.startswith("-")]
    if hints := nearest_options(unknown, options._option_string_actions):
        print(f"hetcov robotarium run: passing {' '.join(unknown)} to the script "
              f"({did_you_mean(hints)}); hetcov's own options go before --, the script's "
              f"after it: hetcov robotarium run SCRIPT [OPTIONS] -- ARGS", file=sys.stderr)  # fmt: skip
    args.script_args = extras + theirs


def _robotarium_run(args: argparse.Namespace) -> int:
    from robotarium_shim.rps.script_runner import GenerationError, run_script

    _split_script_args(args)
    try:
        run_script(
            args.script,
            args.script_args,
            generation=args.generation,
            backend=args.backend,
            backend_options=dict(args.backend_option),
            no_figure=args.no_figure,
            no_real_time=args.no_real_time,
            improved=args.improved,
        )
    except (FileNotFoundError, GenerationError) as exc:
        print(f"hetcov: {exc}", file=sys.stderr)
        return 2
    except SystemExit as exc:
        if exc.code is None or isinstance(exc.code, int):
            return int(exc.code or 0)
        print(exc.code, file=sys.stderr)
        return 1
    except Exception as exc:  # noqa: BLE001 - report the script's failure like python would
        _script_traceback(exc, args.script)
        return 1
    return 0


def _add_robotarium(sub: argparse._SubParsersAction) -> None:
    robotarium = sub.add_parser(
        "robotarium", help="Robotarium scripts: run them locally against the shim"
    )
    rsub = robotarium.add_subparsers(dest="robotarium_command", required=True)
    run = rsub.add_parser(
        "run",
        help="run an unmodified Robotarium (rps) script against the shim",
        description="Run SCRIPT as __main__ with 'import rps...' resolving to hetcov's "
        "robotarium_shim (in this process only), its folder as working directory.",
    )
    run.add_argument("script", type=Path, help="the Robotarium script (.py)")
    _add_script_run_options(run)
    run.add_argument("script_args", nargs=argparse.REMAINDER,
                     help="hetcov's options above, then after -- the arguments passed to the script")  # fmt: skip
    run.set_defaults(func=_robotarium_run)
    check = rsub.add_parser(
        "check",
        help="check a submission folder against the Robotarium's upload rules, then run it",
        description="Check DIR against the Robotarium's rules (files only, accepted types, "
        "imports the Robotarium has, the experiment ended, 1..50 robots), then run its files, "
        "copied alone into a scratch folder, headless and not in real time, as the rps "
        "generation the main file is written for (classic: the installed PyPI rps, or "
        "hetcov's shim when it is absent; 2.x: the shim as rps 2.x), judged by that "
        "generation's own verdict; one line per broken rule, exit status 1 if any.",
    )
    check.add_argument("folder", type=Path, metavar="DIR", help="the submission folder")
    _add_check_options(check, main=True)
    check.set_defaults(func=_robotarium_check)
    results = rsub.add_parser(
        "results",
        help="turn what the Robotarium returned for a hetcov export into metrics, figures and "
        "a comparison with the simulator",
        description="DIR holds what the Robotarium returns for a run of `hetcov export "
        "robotarium`: the data files hetcov_steps_000.npy (one per 1000 steps) and hetcov_meta.npy, and log.txt. Writes "
        "into OUT what `hetcov run` writes (metrics.json, trajectory.npz, scenario.toml, the "
        "four figures), OUT/sim/ (the same scenario, seed and controller in the local "
        "simulator of the run's rps generation, from the run's first poses) and "
        "sim_vs_real.json and sim_vs_real.png. Bad input: one line naming the file, exit "
        "status 2, nothing written.",
    )
    results.add_argument("folder", type=Path, metavar="DIR", help="the returned files")
    results.add_argument("--out", type=Path, required=True, help="output folder")
    results.add_argument("--scenario", default=None,
                         help="refuse DIR unless it is a run of this scenario, compared by hash: "
                         + scenario_help("none: the scenario DIR holds").replace("default: ",
                                                                                 "default "))  # fmt: skip
    results.add_argument("--video", action="store_true",
                         help="also write run.mp4 of the returned run (pip install "
                         "'hetcov[video]')")  # fmt: skip
    results.add_argument("--quiet", action="store_true", help="no progress bars")
    results.set_defaults(func=_robotarium_results)

    examples = rsub.add_parser(
        "examples",
        help="copy ready-to-run Robotarium scripts (both rps generations) into a folder",
        description="Write hetcov's example Robotarium scripts into DIR: "
        + "; ".join(f"{name} ({why})" for name, why in EXAMPLES.items())
        + ". Run one with `hetcov robotarium run DIR/NAME`, or upload it to the Robotarium.",
    )
    examples.add_argument("--out", type=Path, required=True, metavar="DIR",
                          help="an empty or new folder")  # fmt: skip
    examples.set_defaults(func=_robotarium_examples)


#: The scripts of ``hetcov robotarium examples`` (robotarium_shim/app/rps_examples/).
EXAMPLES = {
    "consensus_classic.py": "classic rps: consensus on a ring with barrier certificates",
    "poses_on_a_circle_2x.py": "rps 2.x: the start-up drive, then poses on a circle",
}


def _robotarium_examples(args: argparse.Namespace) -> int:
    from importlib import resources

    out: Path = args.out
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        print(f"hetcov: --out {out}: exists and is not an empty folder", file=sys.stderr)
        return 2
    out.mkdir(parents=True, exist_ok=True)
    folder = resources.files("robotarium_shim.app") / "rps_examples"
    for name, why in EXAMPLES.items():
        (out / name).write_text((folder / name).read_text(encoding="utf-8"), encoding="utf-8")
        print(f"wrote {out / name}: {why}")
    print(f"run one with: hetcov robotarium run {out / next(iter(EXAMPLES))}")
    return 0


def _robotarium_results(args: argparse.Namespace) -> int:
    import matplotlib

    matplotlib.use("Agg")
    from robotarium_shim.app.experiment import OutputError
    from robotarium_shim.app.results import robotarium_results
    from robotarium_shim.app.run_files import ReturnedDataError

    if args.video and not _video_available():
        return 2
    try:
        with solver_output_to_stderr():
            report = robotarium_results(args.folder, args.out, scenario=args.scenario,
                                        video=args.video, progress=not args.quiet)  # fmt: skip
    except (ReturnedDataError, OutputError) as exc:
        print(f"hetcov: {exc}", file=sys.stderr)
        return 2
    m, c = report.metrics, report.comparison
    print(json.dumps({key: m[key] for key in ("steps", "requested_steps", "completed", "seed",
                                              "collisions", "final_rmse", "nees")}, indent=1))  # fmt: skip
    if c:
        d = c["deviation_m"]
        where = ("bit for bit at every step" if d["max"] == 0
                 else f"robot {d['robot_of_max']}, step {d['step_of_max']}")  # fmt: skip
        print(f"returned against simulated (rps {c['generation']}, {c['steps']} steps): position "
              f"deviation max {d['max'] * 1e3:.3g} mm ({where}), start offset "
              f"{c['start_offset_m'] * 1e3:.3g} mm")  # fmt: skip
    sim = f", {args.out / 'sim'}/" if c else ""
    print(f"wrote into {args.out}: {', '.join(f.name for f in report.files)}{sim}")
    for name, why in report.write_errors.items():
        print(f"hetcov: could not write {args.out / name}: {why}", file=sys.stderr)
    if not m["completed"]:
        print(f"hetcov: {m['error']}", file=sys.stderr)
    return 1 if report.write_errors else 0


def _add_check_options(parser: argparse.ArgumentParser, *, main: bool) -> None:
    from robotarium_shim.app.submission_check import DEFAULT_TIMEOUT

    if main:
        parser.add_argument(
            "--main", default="main.py", help="the main file, as uploaded (default: main.py)"
        )
        parser.add_argument("--no-run", action="store_true", help="the static rules only, no run")
    parser.add_argument(
        "--timeout",
        type=_positive_seconds,
        default=DEFAULT_TIMEOUT,
        help=f"seconds the run may take (default: {DEFAULT_TIMEOUT:g})",
    )
    parser.add_argument(
        "--simulator",
        choices=("auto", "rps", "shim"),
        default="auto",
        help="what runs the submission: the installed PyPI rps (classic), hetcov's shim, or "
        "auto (default: a classic submission under the PyPI rps when installed, a 2.x one "
        "under the shim)",
    )
    parser.add_argument(
        "--generation",
        choices=("auto", "classic", "2.x", "both"),
        default="auto",
        help="rps generation to run the submission as, whose verdict decides: auto (default: "
        "from the names the main file uses), classic, 2.x, or both (one run each)",
    )


def _check(folder: Path, args: argparse.Namespace, env: dict[str, str] | None = None) -> int:
    return _check_report(folder, args, env)[0]


def _check_report(folder: Path, args: argparse.Namespace, env: dict[str, str] | None = None):
    """Check ``folder``, print the report: the exit status and the report (None if the
    folder could not be checked)."""
    from robotarium_shim.app.submission_check import check_submission, print_report

    try:
        report = check_submission(
            folder,
            getattr(args, "main", "main.py"),
            run=not getattr(args, "no_run", False),
            timeout=args.timeout,
            simulator=args.simulator,
            env=env,
            generation=args.generation,
        )
    except (NotADirectoryError, ValueError) as exc:
        print(f"hetcov: {exc}", file=sys.stderr)
        return 2, None
    print_report(report, folder)
    return (0 if report.ok else 1), report


def _robotarium_check(args: argparse.Namespace) -> int:
    return _check(args.folder, args)


def scenario_help(default: str) -> str:
    """``--scenario``'s help: the built-in names, or any TOML file."""
    from robotarium_shim.app.scenario_io import builtin_scenarios

    return (f"a built-in scenario ({', '.join(builtin_scenarios())}) or a scenario TOML "
            f"file (default: {default})")  # fmt: skip


def variants_help() -> str:
    """One line per controller variant: its name and the equation it drops."""
    from controllers.variants import VARIANTS

    return "; ".join(f"{name}: {v.description}" for name, v in VARIANTS.items())


def _add_variant_option(parser: argparse.ArgumentParser) -> None:
    from controllers.variants import VARIANTS

    parser.add_argument(
        "--variant",
        choices=tuple(VARIANTS),
        default=None,
        metavar="NAME",
        help="controller variant (default: the scenario's [controller] variant). "
        + variants_help(),
    )


def build_parser() -> argparse.ArgumentParser:
    parser = HetcovParser(
        prog="hetcov",
        description="Heterogeneous multi-robot multi-target tracking by coverage control.",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser(
        "run", help="run a scenario in the local simulator and write metrics and figures"
    )
    run.add_argument("--scenario", default="paper", help=scenario_help("paper"))
    run.add_argument(
        "--steps", type=_positive_int, default=None, help="control steps (default: the scenario's)"
    )
    run.add_argument(
        "--seed", type=_non_negative_int, default=None, help="random seed (default: the scenario's)"
    )
    run.add_argument(
        "--out", type=Path, default=Path("hetcov-out"), help="output folder (default: ./hetcov-out)"
    )
    run.add_argument(
        "--robots", type=_positive_int, default=None, metavar="N",
        help="with --scenario swarm: a swarm of N robots instead of 200 (controllers/swarm.py)",
    )  # fmt: skip
    run.add_argument(
        "--targets", type=_positive_int, default=None, metavar="M",
        help="with --scenario swarm: M targets instead of 10",
    )  # fmt: skip
    run.add_argument(
        "--layout-seed", type=_non_negative_int, default=0, metavar="S",
        help="with --robots/--targets: seed of the generated layout (default 0, as shipped)",
    )  # fmt: skip
    _add_variant_option(run)
    run.add_argument("--show", action="store_true", help="open a live matplotlib window")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.add_argument("--video", action="store_true",
                     help="also write run.mp4, one frame per step at the Robotarium's 0.033 s "
                     "(needs the video extra: pip install 'hetcov[video]')")  # fmt: skip
    run.add_argument("--backend", choices=("sim", "mavlink", "mixed"), default="sim",
                     help="sim: local simulator; mixed: ground robots simulated, aerial robots flown "
                     "through MAVLink; mavlink: every robot flown (default: sim)")  # fmt: skip
    run.add_argument("--vehicle", action="append", default=[], metavar="URL[@X,Y]",
                     help="MAVLink URL of a flown robot, in robot order (e.g. udpout:127.0.0.1:14540); "
                     "@X,Y puts its local NED origin at arena (X, Y) (default: its initial position). "
                     "Without --vehicle, hetcov starts its own emulators")  # fmt: skip
    run.add_argument(
        "--autopilot",
        choices=("ardupilot", "px4"),
        default="ardupilot",
        help="flavour of the emulators hetcov starts (default: ardupilot)",
    )
    run.add_argument("--vehicles", type=_vehicle_kinds, default=None, metavar="KIND,KIND,...",
                     help="the emulators hetcov starts, one per flown robot in robot order: rover "
                     "(ArduPilot Rover) or copter (default for --backend mavlink: ground robots "
                     "rovers, aerial robots copters; for mixed: copters)")  # fmt: skip
    run.add_argument(
        "--takeoff-altitude", type=float, default=1.0, help="flight altitude (m, default 1.0)"
    )
    run.add_argument("--signing-key", type=Path, default=None, metavar="FILE",
                     help="sign every MAVLink frame with this key (a file of 64 hex digits or a "
                     "passphrase) and start hetcov's emulators with it")  # fmt: skip
    run.set_defaults(func=_run)

    export = sub.add_parser("export", help="write a submission for the real Robotarium")
    export_sub = export.add_subparsers(dest="target", required=True)
    robotarium = export_sub.add_parser(
        "robotarium", help="the paper's controller as a Robotarium submission"
    )
    robotarium.add_argument("--scenario", default="paper", help=scenario_help("paper"))
    robotarium.add_argument("--out", type=Path, required=True, help="an empty or new folder")
    robotarium.add_argument(
        "--no-check", action="store_true", help="do not run `hetcov robotarium check` on it"
    )
    _add_check_options(robotarium, main=False)
    robotarium.set_defaults(func=_export)

    scenario = sub.add_parser("scenario", help="write a generated scenario as a TOML file")
    scenario_sub = scenario.add_subparsers(dest="family", required=True)
    swarm = scenario_sub.add_parser(
        "swarm", help="N robots (half ground, half aerial) and M targets, arena sized to fit"
    )
    swarm.add_argument("--robots", type=_positive_int, default=200, metavar="N",
                       help="team size: N robots, alternately ground (kept off the hills) and aerial "
                       "(default: 200)")  # fmt: skip
    swarm.add_argument("--targets", type=_positive_int, default=10, metavar="M",
                       help="coordinated-turn targets (default: 10)")  # fmt: skip
    swarm.add_argument("--layout-seed", type=_non_negative_int, default=0, metavar="S",
                       help="seed of the generated layout: hills, radii, poses, targets "
                       "(default: 0, the shipped swarm.toml)")  # fmt: skip
    swarm.add_argument("--out", type=Path, required=True, metavar="FILE",
                       help="the TOML file to write")  # fmt: skip
    swarm.set_defaults(func=_write_swarm)

    sitl = sub.add_parser(
        "sitl", help="run MAVLink vehicle emulators (ArduPilot or PX4 flavour)", add_help=False
    )
    sitl.add_argument("sitl_args", nargs=argparse.REMAINDER,
                      help="the emulator's own options: hetcov sitl --help lists them")  # fmt: skip
    sitl.set_defaults(func=_sitl)
    _add_robotarium(sub)
    _add_sweep(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["sitl"]:  # everything after `sitl` belongs to the emulator's own parser
        return _sitl(argparse.Namespace(sitl_args=argv[1:]))
    tail = None
    if argv[:2] == ["robotarium", "run"] and "--" in argv:  # the script's own arguments
        cut = argv.index("--")
        argv, tail = argv[:cut], argv[cut + 1 :]
    parser = build_parser()
    args = parser.parse_args(argv)
    if tail is not None:
        args.after_double_dash = tail
    try:
        return int(args.func(args))
    except ScenarioError as exc:
        print(f"hetcov: scenario error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
