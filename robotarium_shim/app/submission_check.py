"""`hetcov robotarium check`: hold a submission folder to the Robotarium's upload rules.

Static rules (nothing of the submission is imported or run):

* the folder holds files only, no folders, and only the extensions the upload form
  accepts (:data:`ACCEPTED_EXTENSIONS`); the main file is there;
* every ``.py`` file parses as Python 3.9 and every import in it (at module level or
  inside a function, ``import x`` or ``from x import y``) resolves to the standard
  library, the Robotarium's libraries (:data:`ROBOTARIUM_LIBRARIES`) or a module in the
  folder; relative imports fail, since the uploaded files form no package;
* the main file ends the experiment: a call of ``call_at_scripts_end()`` (classic rps)
  or ``debug()`` (rps 2.x);
* every ``Robotarium(...)`` asks for 1..50 robots, where the count can be read
  statically (a literal, or a module-level constant it names); otherwise a note says so.

Then the folder's files, copied alone into a scratch folder, run headless
(``MPLBACKEND=Agg``), not in real time and with a timeout, as the generation the main file
is written for (:mod:`robotarium_shim.rps.detect`, or ``generation=``): a classic
submission under the installed PyPI rps (or hetcov's shim when rps is absent, said in a
note), a 2.x one under hetcov's shim as rps 2.x (2.x is not on PyPI).  rps's own verdict
lines are reported, and the verdict is that generation's own:

* classic (``call_at_scripts_end``): every "Simulation had ..." line is an error, the
  actuator-limit iterations included; only "No errors in your simulation!" passes;
* 2.x (``debug``): "Errors detected, your script will NOT run on the Robotarium!" fails,
  with its too-close and outside-boundaries lines; "No hard errors detected, your script
  will run on the Robotarium!" passes, and its actuator WARNING is a note.
"""

from __future__ import annotations

import ast
import importlib.util
import os
import re
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO

ACCEPTED_EXTENSIONS = frozenset(
    (".m", ".jpg", ".jpeg", ".png", ".gif", ".tiff", ".bmp", ".py", ".mat", ".npy", ".mexa64")
)
ROBOTARIUM_LIBRARIES = frozenset(("rps", "numpy", "scipy", "matplotlib", "cvxopt"))
_MISSING_LIBRARY = re.compile(r"ModuleNotFoundError: No module named '([\w.]+)'")
MAX_ROBOTS = 50
ENDINGS = ("call_at_scripts_end", "debug")
DEFAULT_TIMEOUT = 600.0
PYTHON_VERSION = (3, 9)  # the oldest Python the check assumes the server runs

_VERDICT = re.compile(
    r"approximately .* real seconds|Simulation had|No errors|No hard errors|WARNING:|Errors detected"
)
_CLASSIC_REPORT = "will take approximately"  # call_at_scripts_end()'s first line
_GEN2_REPORT = "took approximately"  # debug()'s first line
GENERATION_CHOICES = ("auto", "classic", "2.x", "both")

# Runs the main file in the scratch folder under the PyPI rps.  Every Robotarium object
# is made not to pace its steps at wall-clock time, and the (Agg) figure is never
# rendered; the script's own drawing calls still run.  The classic rps passes
# RegularPolygon's radius and orientation by position, which recent matplotlib refuses:
# they are handed over by keyword then (matplotlib keeps the same meaning for them).
_PYPI_RUNNER = """
import functools, inspect, runpy, sys
import matplotlib.backend_bases, matplotlib.patches
import rps.robotarium
matplotlib.backend_bases.FigureCanvasBase.draw_idle = lambda self, *args, **kwargs: None
polygon = matplotlib.patches.RegularPolygon
polygon_init = polygon.__init__
if inspect.signature(polygon_init).parameters["radius"].kind is inspect.Parameter.KEYWORD_ONLY:
    def positional_polygon(self, xy, numVertices, *args, **kwargs):
        kwargs.update(zip(("radius", "orientation"), args))
        polygon_init(self, xy, numVertices, **kwargs)
    polygon.__init__ = positional_polygon
cls = rps.robotarium.Robotarium
init = cls.__init__
signature = inspect.signature(init)
@functools.wraps(init)
def not_in_real_time(self, *args, **kwargs):
    bound = signature.bind(self, *args, **kwargs)
    if "sim_in_real_time" in signature.parameters:
        bound.arguments["sim_in_real_time"] = False
    init(*bound.args, **bound.kwargs)
cls.__init__ = not_in_real_time
sys.argv = [{main!r}]
runpy.run_path({main!r}, run_name="__main__")
"""

_SHIM_RUNNER = """
from robotarium_shim.rps.script_runner import run_script
run_script({main!r}, no_real_time=True, generation={generation!r})
"""


@dataclass
class CheckReport:
    """What :func:`check_submission` found: broken rules, notes and rps's verdict lines."""

    errors: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    verdict: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """True when no rule is broken."""
        return not self.errors


def rps_installed() -> bool:
    """Whether the PyPI rps can be imported here."""
    return importlib.util.find_spec("rps") is not None


def is_available(module: str, local_modules: Iterable[str] = ()) -> bool:
    """Whether ``import module`` works on the Robotarium next to ``local_modules``."""
    top = module.split(".")[0]
    return top in sys.stdlib_module_names or top in ROBOTARIUM_LIBRARIES or top in local_modules


def unavailable_imports(tree: ast.AST, local_modules: Iterable[str] = ()) -> list[str]:
    """The modules imported anywhere in ``tree`` that the Robotarium does not have, sorted."""
    local = set(local_modules)
    missing = set()
    for node in ast.walk(tree):
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module]
        missing.update(n.split(".")[0] for n in names if not is_available(n, local))
    return sorted(missing)


def _is_robotarium_call(node: ast.AST) -> bool:
    if not isinstance(node, ast.Call):
        return False
    func = node.func
    name = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", None)
    return name == "Robotarium"


def _module_constants(tree: ast.Module) -> dict[str, object]:
    constants: dict[str, object] = {}
    for node in tree.body:
        if isinstance(node, ast.Assign) and len(node.targets) == 1:
            target, value = node.targets[0], node.value
        elif isinstance(node, ast.AnnAssign) and node.value is not None:
            target, value = node.target, node.value
        else:
            continue
        if isinstance(target, ast.Name) and isinstance(value, ast.Constant):
            constants[target.id] = value.value
    return constants


def robot_count_problems(
    name: str, tree: ast.Module, run: bool = True
) -> tuple[list[str], list[str]]:
    """Errors and notes about the robot count of every ``Robotarium(...)`` in ``tree``
    (``run``: whether a run of the submission follows, which the notes say)."""
    errors: list[str] = []
    notes: list[str] = []
    constants = _module_constants(tree)
    for node in ast.walk(tree):
        if not _is_robotarium_call(node):
            continue
        assert isinstance(node, ast.Call)
        arg = next((k.value for k in node.keywords if k.arg == "number_of_robots"), None)
        if arg is None and node.args:
            arg = node.args[0]
        where = f"{name}:{node.lineno}"
        if arg is None:
            errors.append(f"{where}: Robotarium(...) is given no number_of_robots")
            continue
        value: object = None
        if isinstance(arg, ast.Constant):
            value = arg.value
        elif isinstance(arg, ast.Name) and arg.id in constants:
            value = constants[arg.id]
        else:
            notes.append(
                f"{where}: the robot count ({ast.unparse(arg)}) cannot be determined statically; "
                + ("the run below checks it" if run else "only a run checks it (not run: --no-run)")
            )
            continue
        if not isinstance(value, int) or isinstance(value, bool):
            errors.append(f"{where}: number_of_robots is {value!r}, not an integer")
        elif not 1 <= value <= MAX_ROBOTS:
            errors.append(f"{where}: asks for {value} robots; the Robotarium has 1 to {MAX_ROBOTS}")
    return errors, notes


def ends_the_experiment(tree: ast.AST) -> bool:
    """Whether ``tree`` calls ``call_at_scripts_end()`` or ``debug()`` (with no arguments)."""
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and not node.args and not node.keywords:
            func = node.func
            name = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", None)
            if name in ENDINGS:
                return True
    return False


def static_problems(folder: Path, main: str, run: bool = True) -> tuple[list[str], list[str]]:
    """Errors and notes of the static rules (see the module docstring) for ``folder``."""
    errors: list[str] = []
    notes: list[str] = []
    entries = sorted(folder.iterdir())
    files = [p for p in entries if p.is_file()]
    for path in entries:
        if path.is_dir() and path.name == "__pycache__":
            notes.append(f"{path.name}/: a folder Python wrote; leave it out of the upload")
        elif path.is_dir():
            errors.append(f"{path.name}/: a folder; the Robotarium takes files only (no folders)")
        elif not path.is_file():
            errors.append(f"{path.name}: not a regular file")
        elif path.suffix.lower() not in ACCEPTED_EXTENSIONS:
            errors.append(
                f"{path.name}: file type {path.suffix or '(none)'} is not accepted; the "
                f"Robotarium takes {', '.join(sorted(ACCEPTED_EXTENSIONS))}"
            )
    if not (folder / main).is_file():
        errors.append(f"{main}: the main file is missing")
    local = {p.stem for p in files if p.suffix == ".py"}
    for stem in sorted(local):
        if is_available(stem):
            errors.append(f"{stem}.py: shadows the module {stem} of the standard library or rps")
    for path in (p for p in files if p.suffix == ".py"):
        try:
            text = path.read_text(encoding="utf-8")
            tree = ast.parse(text, filename=path.name, feature_version=PYTHON_VERSION)
        except (UnicodeDecodeError, SyntaxError) as exc:
            errors.append(f"{path.name}: does not parse as Python 3.9: {exc}")
            continue
        for missing in unavailable_imports(tree, local):
            errors.append(f"{path.name}: imports {missing}, which the Robotarium does not have")
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.level:
                errors.append(
                    f"{path.name}:{node.lineno}: a relative import; the uploaded files form no "
                    "package, import the module by its name"
                )
        if path.name == main and not ends_the_experiment(tree):
            errors.append(
                f"{main}: never calls call_at_scripts_end() (classic rps) or debug() (rps 2.x); "
                "the Robotarium needs it to end the experiment"
            )
        count_errors, count_notes = robot_count_problems(path.name, tree, run)
        errors += count_errors
        notes += count_notes
    return errors, notes


def _last_line(text: str) -> str:
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    return lines[-1] if lines else "(no output)"


def main_generation(folder: Path, main: str) -> str | None:
    """The generation ``main`` of ``folder`` is written for (None: it uses names of both)."""
    from robotarium_shim.rps.detect import detect_generation

    try:
        return detect_generation((folder / main).read_text(encoding="utf-8")).generation
    except (OSError, SyntaxError, UnicodeDecodeError):
        return "classic"


def verdict_errors(main: str, verdict: list[str]) -> tuple[list[str], list[str]]:
    """Broken rules and notes from rps's verdict lines, each report by its generation's rules.

    A classic report (``call_at_scripts_end``) fails on each "Simulation had" line, actuator
    limits included; a 2.x report (``debug``) fails on "Errors detected" (its "Simulation
    had" lines are the errors) and keeps its actuator WARNING as a note.
    """
    errors: list[str] = []
    notes: list[str] = []
    generation = None
    for line in verdict:
        if _CLASSIC_REPORT in line:
            generation = "classic"
        elif _GEN2_REPORT in line:
            generation = "2.x"
        elif generation == "classic" and line.startswith("Simulation had"):
            errors.append(f"{main}: classic rps reports: {line}")
        elif generation == "2.x" and line.startswith("Simulation had"):
            errors.append(f"{main}: rps 2.x reports: {line}")
        elif generation == "2.x" and line.startswith("WARNING:"):
            notes.append(f"{main}: rps 2.x warns (not an error there): {line}")
    return errors, notes


def run_submission(
    folder: Path,
    main: str,
    *,
    timeout: float = DEFAULT_TIMEOUT,
    simulator: str = "auto",
    env: Mapping[str, str] | None = None,
    generation: str = "auto",
) -> CheckReport:
    """Run ``main`` of the folder's files, copied alone into a scratch folder.

    ``simulator`` is ``"rps"`` (the installed PyPI rps, which is classic), ``"shim"``
    (hetcov's) or ``"auto"`` (classic submissions under the PyPI rps when installed, 2.x ones
    under the shim).  ``generation`` is the rps generation to run it as: ``"auto"`` (from
    the names the main file uses), ``"classic"``, ``"2.x"``, or ``"both"`` (one run each).
    ``env`` adds environment variables to the run.
    """
    if generation not in GENERATION_CHOICES:
        raise ValueError(f"generation must be one of {GENERATION_CHOICES}, got {generation!r}")
    if simulator not in ("auto", "rps", "shim"):
        raise ValueError(f"simulator must be 'auto', 'rps' or 'shim', got {simulator!r}")
    report = CheckReport()
    if generation == "auto":
        found = main_generation(folder, main)
        if found is None:
            report.errors.append(
                f"{main}: uses names of both rps generations (classic and 2.x); neither rps "
                "would run it (choose one with --generation to run it anyway)"
            )
            return report
        generation = found
    for gen in ("classic", "2.x") if generation == "both" else (generation,):
        ran = _run_as(folder, main, gen, timeout, simulator, env)
        report.errors += ran.errors
        report.notes += ran.notes
        report.verdict += ran.verdict
    return report


def _run_as(
    folder: Path,
    main: str,
    generation: str,
    timeout: float,
    simulator: str,
    env: Mapping[str, str] | None,
) -> CheckReport:
    report = CheckReport()
    if simulator == "rps" and generation == "2.x":
        raise ValueError("the PyPI rps is classic rps; a 2.x run needs --simulator shim (or auto)")
    if simulator == "auto":
        simulator = "rps" if generation == "classic" and rps_installed() else "shim"
        if simulator == "shim" and generation == "classic":
            report.notes.append("rps is not installed: the run used hetcov's shim instead")
        elif simulator == "shim":
            report.notes.append("rps 2.x is not on PyPI: the run used hetcov's shim as rps 2.x")
    run_env = dict(os.environ, MPLBACKEND="Agg", **(env or {}))
    run_env.pop("PYTHONPATH", None)
    if simulator == "rps":
        code = _PYPI_RUNNER.format(main=main)
    else:
        code = _SHIM_RUNNER.format(main=main, generation=generation)
        run_env["PYTHONPATH"] = str(Path(__file__).resolve().parents[2])
    with tempfile.TemporaryDirectory(prefix="hetcov-check-") as scratch:
        for path in folder.iterdir():
            if path.is_file():
                shutil.copy2(path, scratch)
        try:
            run = subprocess.run(
                [sys.executable, "-c", code],
                cwd=scratch,
                env=run_env,
                capture_output=True,
                text=True,
                timeout=timeout,
            )
        except subprocess.TimeoutExpired:
            report.errors.append(f"{main}: the run did not end within {timeout:g} s")
            return report
    report.verdict = [line.strip() for line in run.stdout.splitlines() if _VERDICT.search(line)]
    missing = _MISSING_LIBRARY.search(run.stderr) if run.returncode != 0 else None
    if missing and missing.group(1).split(".")[0] in ROBOTARIUM_LIBRARIES:
        # the Robotarium has it; this machine does not: not the submission's fault
        report.notes.append(
            f"{main}: not run: {missing.group(1)} (a Robotarium library) is not installed here "
            f"(pip install {missing.group(1).split('.')[0]}); only the static rules were checked"
        )
        return report
    if run.returncode != 0:
        report.errors.append(
            f"{main}: the run failed (exit status {run.returncode}): {_last_line(run.stderr)}"
        )
    errors, notes = verdict_errors(main, report.verdict)
    report.errors += errors
    report.notes += notes
    if run.returncode == 0 and not any("approximately" in v for v in report.verdict):
        report.errors.append(
            f"{main}: the run printed no rps verdict (call_at_scripts_end() or debug() was "
            "never reached)"
        )
    return report


def check_submission(
    folder: str | os.PathLike[str],
    main: str = "main.py",
    *,
    run: bool = True,
    timeout: float = DEFAULT_TIMEOUT,
    simulator: str = "auto",
    env: Mapping[str, str] | None = None,
    generation: str = "auto",
) -> CheckReport:
    """Check ``folder`` against the Robotarium's rules (see the module docstring).

    The run is skipped when ``run`` is false or the main file is missing.  Raises
    ``NotADirectoryError`` when ``folder`` is not a folder.
    """
    path = Path(folder)
    if not path.is_dir():
        raise NotADirectoryError(f"{folder}: not a folder")
    errors, notes = static_problems(path, main, run)
    report = CheckReport(errors, notes)
    if run and (path / main).is_file():
        ran = run_submission(
            path, main, timeout=timeout, simulator=simulator, env=env, generation=generation
        )
        report.errors += ran.errors
        report.notes += ran.notes
        report.verdict = ran.verdict
    return report


def print_report(
    report: CheckReport, folder: str | os.PathLike[str], file: TextIO | None = None
) -> None:
    """One line per broken rule, then the notes, rps's verdict and a summary line."""
    out = file or sys.stdout
    for line in report.errors:
        print(f"error: {line}", file=out)
    for line in report.notes:
        print(f"note: {line}", file=out)
    for line in report.verdict:
        print(f"rps: {line}", file=out)
    if report.ok:
        print(f"{folder}: the Robotarium's rules are met", file=out)
    else:
        print(f"{folder}: {len(report.errors)} rule(s) broken", file=out)
