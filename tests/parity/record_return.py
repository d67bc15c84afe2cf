"""Run a hetcov export as the Robotarium would, and keep what the Robotarium returns.

    python tests/parity/record_return.py --python /tmp/venv-rps2/bin/python \
        --steps 300 --out tests/parity/data/robotarium_return_2x

It exports the paper scenario (``--steps`` overrides its step count) with ``hetcov export
robotarium``, copies the folder's files alone into a scratch working folder, runs
``main.py`` there with the interpreter ``--python`` (which must have an rps: the PyPI
classic package, or a checkout of the 2.x repository installed) under an import hook that
refuses what the Robotarium lacks, headless and not paced, and keeps the data files the
run saved (``hetcov_*.npy``) and its stdout as ``log.txt``: what the Robotarium's results
page offers for download.  The tests use :func:`run_submission` and
:func:`returned_files` for the live round trip under the PyPI rps.
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
#: Modules a run refuses to import: what the Robotarium does not have.
FORBIDDEN = ("osqp", "cvxpy", "piqp", "pymavlink", "control", "mavsdk", "robotarium_shim",
             "hypothesis", "controllers", "vehicles", "imageio", "imageio_ffmpeg")  # fmt: skip


def runner(epilogue: str = "") -> str:
    """Python code that runs ``main.py`` as ``__main__`` under an import hook refusing
    :data:`FORBIDDEN`, then ``epilogue``."""
    return textwrap.dedent(
        f"""
        import importlib.abc, runpy, sys
        class Refuse(importlib.abc.MetaPathFinder):
            def find_spec(self, name, path=None, target=None):
                if name.split(".")[0] in {FORBIDDEN!r}:
                    raise ImportError("not available on the Robotarium: " + name)
                return None
        sys.meta_path.insert(0, Refuse())
        sys.argv = ["main.py"]
        runpy.run_path("main.py", run_name="__main__")
        """
    ) + textwrap.dedent(epilogue)


def run_submission(
    submission: Path,
    workdir: Path,
    python: str = sys.executable,
    *,
    kill_after_step: int | None = None,
    timeout: float = 900.0,
) -> int:
    """Run the submission's ``main.py`` in ``workdir`` (its files copied there alone), its
    stdout written to ``workdir/log.txt``; with ``kill_after_step``, SIGKILL it as soon as
    it prints the progress line of that step.  Returns the exit status."""
    if os.sep in python:  # relative to here, not to the working folder (no symlinks resolved)
        python = os.path.abspath(python)
    workdir.mkdir(parents=True, exist_ok=True)
    for f in submission.iterdir():
        if f.is_file():
            shutil.copy2(f, workdir)
    env = dict(os.environ, HETCOV_SHOW_FIGURE="0", HETCOV_REAL_TIME="0", MPLBACKEND="Agg")
    env.pop("PYTHONPATH", None)
    lines = []
    with subprocess.Popen([python, "-c", runner()], cwd=workdir, env=env, stdout=subprocess.PIPE,
                          stderr=subprocess.PIPE, text=True) as proc:  # fmt: skip
        assert proc.stdout is not None
        for line in proc.stdout:
            lines.append(line)
            if kill_after_step is not None and f"hetcov step {kill_after_step}/" in line:
                proc.send_signal(signal.SIGKILL)
                break
        try:
            out, err = proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            raise
    lines.append(out or "")
    (workdir / "log.txt").write_text("".join(lines), encoding="utf-8")
    (workdir / "stderr.txt").write_text(err or "", encoding="utf-8")
    return proc.returncode


def returned_files(workdir: Path, dest: Path) -> Path:
    """Copy what the Robotarium returns of a run in ``workdir`` (the ``.npy`` data files it
    saved and ``log.txt``) into ``dest``; returns ``dest``."""
    dest.mkdir(parents=True, exist_ok=True)
    for f in [*workdir.glob("*.npy"), workdir / "log.txt"]:
        shutil.copy2(f, dest)
    return dest


def paper_with_steps(steps: int, path: Path) -> Path:
    """The paper scenario's TOML with ``steps`` control steps, written to ``path``."""
    text = (ROOT / "robotarium_shim/app/scenarios/paper.toml").read_text(encoding="utf-8")
    if "steps = 1000" not in text:
        raise RuntimeError("paper.toml has no 'steps = 1000' line to change")
    path.write_text(text.replace("steps = 1000", f"steps = {steps}", 1), encoding="utf-8")
    return path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--python", required=True, help="interpreter with an rps installed")
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    from robotarium_shim.app.export import export_robotarium

    with tempfile.TemporaryDirectory(prefix="hetcov-record-") as tmp:
        scratch = Path(tmp)
        scenario = paper_with_steps(args.steps, scratch / "paper.toml")
        export_robotarium(scenario, scratch / "submission")
        rc = run_submission(scratch / "submission", scratch / "run", args.python)
        if rc != 0:
            print((scratch / "run" / "stderr.txt").read_text(), file=sys.stderr)
            return rc
        if args.out.exists():
            shutil.rmtree(args.out)
        returned_files(scratch / "run", args.out)
    print(f"recorded into {args.out}: {', '.join(sorted(p.name for p in args.out.iterdir()))}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
