"""`hetcov export robotarium`: write a Robotarium submission of the paper's controller.

The Robotarium's upload form takes files, no folders, so the submission is flat:

* ``main.py`` (robotarium_shim/app/submission/main.py), the main file;
* ``hetcov_scenario.py``: the validated scenario mapping as a Python literal;
* ``hetcov_<name>.py`` for each module ``controllers.<name>`` / ``vehicles.<name>`` /
  ``robotarium_shim.app.<name>`` of the import closure of ``controllers.tracker``,
  ``vehicles.targets``, ``robotarium_shim.app.run_files`` (the run's records, metrics and
  files) and ``robotarium_shim.app.interrupts`` (SIGTERM), shared with ``hetcov run``, with the imports between them rewritten to the
  flat names (``from controllers.tracker import X`` becomes ``from hetcov_tracker import
  X``).  The prefix keeps the names clear of the standard library and the Robotarium's
  own packages.

Nothing else of hetcov.  A top-level class or function of a copied module that imports
what the Robotarium lacks (OSQP's back end) is replaced by a stub that raises
``ImportError`` when used; the safety QP runs on cvxopt, which the Robotarium provides.
Copied sources are made to run on Python 3.9 (keyword ``strict`` of ``zip`` removed).
"""

from __future__ import annotations

import ast
import pprint
import re
from importlib import metadata, resources
from pathlib import Path

from controllers.config import Scenario
from robotarium_shim.app.scenario_io import load_scenario_with_source
from robotarium_shim.app.submission_check import MAX_ROBOTS, unavailable_imports
from robotarium_shim.rps.generations import CLASSIC

ROOT_MODULES = ("controllers.tracker", "vehicles.targets", "robotarium_shim.app.run_files",
                "robotarium_shim.app.interrupts")  # fmt: skip
PACKAGES = ("controllers", "vehicles")
#: The one package of robotarium_shim whose modules may be copied (those the roots import).
APP_PACKAGE = "robotarium_shim.app"
FLAT_PREFIX = "hetcov_"
SCENARIO_MODULE = FLAT_PREFIX + "scenario"
_STRICT = re.compile(r",\s*strict=(True|False)")


class ExportError(ValueError):
    """The hetcov sources cannot be turned into a flat Robotarium submission."""


def _source_path(module: str) -> Path:
    package, _, name = module.rpartition(".")
    return Path(str(resources.files(package))) / f"{name}.py"


def _imported_names(node: ast.AST) -> list[str]:
    if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
        return [node.module]
    if isinstance(node, ast.Import):
        return [a.name for a in node.names]
    return []


def _is_hetcov_module(name: str) -> bool:
    package, _, module = name.rpartition(".")
    return bool(module) and (package in PACKAGES or package == APP_PACKAGE)


def module_closure(roots: tuple[str, ...] = ROOT_MODULES) -> list[str]:
    """Modules of the hetcov packages that ``roots`` import, directly or not, sorted."""
    seen: set[str] = set()
    todo = list(roots)
    while todo:
        mod = todo.pop()
        if mod in seen:
            continue
        seen.add(mod)
        tree = ast.parse(_source_path(mod).read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            todo += [name for name in _imported_names(node) if _is_hetcov_module(name)]
    return sorted(seen)


def flat_name(module: str) -> str:
    """The flat module name of ``controllers.<name>``, ``vehicles.<name>`` or
    ``robotarium_shim.app.<name>``."""
    return FLAT_PREFIX + module.rpartition(".")[2]


def python39_source(text: str) -> str:
    """The source with ``zip(..., strict=...)`` made Python 3.9 compatible."""
    return _STRICT.sub("", text)


def flat_source(text: str, module: str = "<source>") -> str:
    """``text`` with ``from controllers.x import ...`` rewritten to ``from hetcov_x import ...``.

    Raises ``ExportError`` for ``import controllers.x`` (its uses would need renaming).
    """
    lines = text.splitlines(keepends=True)
    for node in ast.walk(ast.parse(text)):
        hetcov = [
            name
            for name in _imported_names(node)
            if name.split(".")[0] in PACKAGES or name.startswith(APP_PACKAGE + ".")
        ]
        if not hetcov:
            continue
        if not isinstance(node, ast.ImportFrom) or not _is_hetcov_module(hetcov[0]):
            raise ExportError(
                f"{module}:{node.lineno}: only `from controllers.x import ...` can be flattened"
            )
        i = node.lineno - 1
        lines[i] = lines[i].replace(f"from {hetcov[0]} ", f"from {flat_name(hetcov[0])} ", 1)
    return "".join(lines)


def _stub(node: ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef, missing: str) -> str:
    why = f"{node.name} needs {missing}, which the Robotarium does not have"
    doc = '"""' + why + ': left out of this export."""'
    raise_line = f"raise ImportError({why!r})"
    if isinstance(node, ast.ClassDef):
        return (
            f"class {node.name}:\n    {doc}\n\n"
            f"    def __init__(self, *args, **kwargs):\n        {raise_line}\n"
        )
    return f"def {node.name}(*args, **kwargs):\n    {doc}\n    {raise_line}\n"


def robotarium_source(text: str, local_modules: set[str], module: str = "<source>") -> str:
    """``text`` with each top-level class or function that imports what the Robotarium
    lacks replaced by a stub raising ``ImportError``.

    Raises ``ExportError`` when such an import is at module level.
    """
    tree = ast.parse(text)
    lines = text.splitlines(keepends=True)
    replaced = []
    for node in tree.body:
        missing = unavailable_imports(node, local_modules)
        if not missing:
            continue
        if not isinstance(node, ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef):
            raise ExportError(
                f"{module}:{node.lineno}: imports {', '.join(missing)}, which the Robotarium "
                "does not have"
            )
        first = min([node.lineno] + [d.lineno for d in node.decorator_list])
        assert node.end_lineno is not None
        replaced.append((first - 1, node.end_lineno, _stub(node, ", ".join(missing))))
    for start, end, stub in reversed(replaced):
        lines[start:end] = [stub]
    return "".join(lines)


def hetcov_version() -> str:
    """The installed hetcov's version (stamped into the export and its records)."""
    try:
        return metadata.version("hetcov")
    except metadata.PackageNotFoundError:  # a source tree that was never installed
        return "unknown"


def scenario_source(mapping: dict, name: str) -> str:
    """The module ``hetcov_scenario``: ``SCENARIO``, the mapping as a Python literal, and
    ``HETCOV_VERSION``, the exporting hetcov's version.

    Raises ``ExportError`` when the mapping holds a value with no literal (inf, a date).
    """
    literal = pprint.pformat(mapping, width=96, sort_dicts=False)
    try:
        same = ast.literal_eval(literal) == mapping
    except (ValueError, SyntaxError):
        same = False
    if not same:
        raise ExportError(f"{name}: the scenario holds a value with no Python literal")
    return (
        f'"""The scenario {name!r} of this submission, validated by hetcov.\n\n'
        'Written by `hetcov export robotarium`; main.py reads ``SCENARIO``."""\n\n'
        f"HETCOV_VERSION = {hetcov_version()!r}\n\n"
        f"SCENARIO = {literal}\n"
    )


def robotarium_misfits(scenario: Scenario) -> list[str]:
    """Why ``scenario`` cannot run on the Robotarium as it is: more robots than the
    Robotarium has (``MAX_ROBOTS``), or an arena beyond its testbed's."""
    out = []
    if scenario.n_robots > MAX_ROBOTS:
        out.append(f"the scenario has {scenario.n_robots} robots; the Robotarium runs 1 to "
                   f"{MAX_ROBOTS}")  # fmt: skip
    x0, x1, y0, y1 = scenario.arena.bounds
    X0, X1, Y0, Y1 = CLASSIC.bounds
    if x0 < X0 or x1 > X1 or y0 < Y0 or y1 > Y1:
        out.append(f"the scenario's arena x in [{x0:g}, {x1:g}], y in [{y0:g}, {y1:g}] exceeds the "
                   f"Robotarium's testbed, x in [{X0:g}, {X1:g}], y in [{Y0:g}, {Y1:g}]")  # fmt: skip
    return out


def export_robotarium(
    scenario: str | Path, out_dir: str | Path, *, allow_misfit: bool = False
) -> list[Path]:
    """Write the submission for ``scenario`` (a built-in name or a TOML path) into ``out_dir``.

    Returns the written files.  Raises ``ScenarioError`` for an invalid scenario,
    ``FileExistsError`` if ``out_dir`` exists and is not empty, and ``ExportError`` if
    the sources cannot be flattened, or (unless ``allow_misfit``) if the scenario does not
    fit the Robotarium (:func:`robotarium_misfits`); nothing is written then.
    """
    validated, mapping = load_scenario_with_source(scenario)
    misfits = robotarium_misfits(validated)
    if misfits and not allow_misfit:
        raise ExportError(f"{scenario}: {'; '.join(misfits)} (--no-check writes it anyway)")
    modules = module_closure()
    flat = {flat_name(m) for m in modules}
    if len(flat) != len(modules) or SCENARIO_MODULE in flat:
        raise ExportError(f"flat module names clash: {sorted(modules)}")
    sources = {
        f"{flat_name(m)}.py": robotarium_source(
            python39_source(flat_source(_source_path(m).read_text(encoding="utf-8"), m)), flat, m
        )
        for m in modules
    }
    out = Path(out_dir)
    if out.exists() and any(out.iterdir()):
        raise FileExistsError(f"{out}: output folder exists and is not empty")
    out.mkdir(parents=True, exist_ok=True)
    main = resources.files("robotarium_shim.app") / "submission" / "main.py"
    files = {
        "main.py": main.read_text(encoding="utf-8"),
        f"{SCENARIO_MODULE}.py": scenario_source(mapping, str(scenario)),
        **sources,
    }
    written = []
    for name, text in files.items():
        (out / name).write_text(text, encoding="utf-8")
        written.append(out / name)
    return written


#: Simulated starts of rps 2.x's drive to the initial poses behind the duration estimate.
STARTUP_STARTS = 3
_APPROXIMATELY = re.compile(r"approximately ([\d.]+) real seconds")


def startup_drive_steps(scenario: str | Path, starts: int = STARTUP_STARTS) -> list[int]:
    """Steps rps 2.x's start-up takes to drive the robots from their chargers to the
    scenario's initial poses, in ``starts`` simulated starts: the shim's 2.x ``Robotarium``
    (rps's algorithm and draws, :mod:`robotarium_shim.rps.initialization`) with ``random``
    and ``np.random`` seeded 0, 1, ... (their states are restored afterwards)."""
    import contextlib
    import io
    import random

    import numpy as np

    from robotarium_shim.rps.robotarium import Robotarium

    loaded, _ = load_scenario_with_source(scenario)
    poses = np.array([r.initial_pose for r in loaded.robots], dtype=np.float64).T
    states = random.getstate(), np.random.get_state()  # noqa: NPY002 - rps's global stream
    steps = []
    try:
        for seed in range(starts):
            random.seed(seed)
            np.random.seed(seed)  # noqa: NPY002
            with contextlib.redirect_stdout(io.StringIO()):
                r = Robotarium(number_of_robots=loaded.n_robots, show_figure=False,
                               sim_in_real_time=False, initial_conditions=poses,
                               generation="2.x", backend="sim")  # fmt: skip
            steps.append(r.iterations)
    finally:
        random.setstate(states[0])
        np.random.set_state(states[1])  # noqa: NPY002
    return steps


def experiment_form(scenario: str | Path, verdict: list[str] | None) -> list[str]:
    """What the Robotarium's experiment form asks, as lines to print: the robot count, the
    estimated duration and the main file.  ``verdict`` is rps's verdict lines of the
    checking run (None without one): its "approximately N real seconds" is the
    experiment's duration; a classic check has no start-up drive, so rps 2.x's
    (:func:`startup_drive_steps`, the longest start) is added."""
    loaded, _ = load_scenario_with_source(scenario)
    dt = loaded.platform.time_step
    steps_s = loaded.run.steps * dt
    lines = [f"  number of robots: {loaded.n_robots}"]
    found = [m for v in (verdict or []) for m in [_APPROXIMATELY.search(v)] if m]
    if verdict is None or not found:
        lines.append(
            f"  estimated duration: at least {steps_s:.0f} s ({loaded.run.steps} steps x {dt} s; "
            "not checked, so rps 2.x's drive to the initial poses is not included)"
        )
    else:
        checked = float(found[0].group(1))
        if any("took approximately" in v for v in verdict):  # a 2.x check: drive included
            lines.append(f"  estimated duration: {checked:.0f} s (the checking run, rps 2.x, "
                         "its drive to the initial poses included)")  # fmt: skip
        else:
            drive = startup_drive_steps(scenario)
            total = checked + max(drive) * dt
            lines.append(
                f"  estimated duration: {total:.0f} s ({checked:.0f} s for {loaded.run.steps} "
                f"steps by the checking run, plus {max(drive) * dt:.0f} s for rps 2.x's drive "
                f"from the chargers to the initial poses: {min(drive)}-{max(drive)} steps in "
                f"{len(drive)} simulated starts, the longest counted)"
            )
    lines.append("  main file: main.py")
    return lines
