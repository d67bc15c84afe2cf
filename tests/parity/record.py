"""Record what a real rps reports for every example of one generation (the parity test data).

    python tests/parity/record.py --generation 2.x --python /tmp/venv-rps2/bin/python \
        --examples CHECKOUT/rps/examples --commit SHA --out tests/parity/data/rps2.json

It runs each ``*.py`` under ``--examples`` (recursively; ``__init__.py`` and the helper
modules that never build a ``Robotarium`` are skipped by their result) with
``tests/parity/drive.py --target real`` in the interpreter ``--python``, which must have the
real rps of that generation installed, and writes one JSON object: the generation, the
commit, the package versions, and per example (keyed by the path relative to
``--examples``) the drive's record (steps, error counts, final poses, finished, error).
See ``tests/parity/README.md`` for the commits and venvs the shipped data were made with.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
MARK = "PARITY-RESULT "


def drive(python: str, script: Path, target: str, extra: list[str], timeout: float) -> dict:
    """Run ``drive.py`` on ``script``; return its record (or a failure record)."""
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(
            [python, str(HERE / "drive.py"), str(script), "--target", target, *extra],
            capture_output=True,
            text=True,
            timeout=timeout,
        )
    except subprocess.TimeoutExpired:
        return {"finished": False, "error": f"timed out after {timeout} s"}
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith(MARK)]
    if not lines:
        return {
            "finished": False,
            "error": f"no result (exit {proc.returncode}): {proc.stderr[-400:]}",
        }
    record = json.loads(lines[-1][len(MARK) :])
    record["seconds"] = round(time.perf_counter() - t0, 1)
    return record


def versions(python: str) -> dict[str, str]:
    code = (
        "import json, importlib.metadata as m\n"
        "out = {}\n"
        "for p in ('robotarium-python-simulator', 'numpy', 'matplotlib', 'cvxopt', 'scipy'):\n"
        "    try: out[p] = m.version(p)\n"
        "    except m.PackageNotFoundError: pass\n"
        "import sys; out['python'] = sys.version.split()[0]\n"
        "print(json.dumps(out))"
    )
    return json.loads(subprocess.run([python, "-c", code], capture_output=True, text=True).stdout)


def examples(folder: Path) -> list[Path]:
    return sorted(p for p in folder.rglob("*.py") if p.name != "__init__.py")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--generation", choices=("classic", "2.x"), required=True)
    parser.add_argument("--python", required=True, help="interpreter with the real rps")
    parser.add_argument("--examples", type=Path, required=True)
    parser.add_argument("--commit", required=True, help="commit the examples come from")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--only", nargs="*", default=None, help="relative paths to (re)record")
    parser.add_argument("--timeout", type=float, default=1800)
    parser.add_argument(
        "--target", choices=("real", "shim"), default="real", help="shim: record hetcov's shim"
    )
    parser.add_argument("--improved", action="store_true", help="with --target shim")
    parser.add_argument(
        "--startup", action="store_true", help="keep the 2.x start-up drive (drive.py --startup)"
    )
    args = parser.parse_args(argv)
    old: dict[str, Any] = {}
    if args.only and args.out.exists():
        old = json.loads(args.out.read_text())["examples"]
    results = dict(old)
    for script in examples(args.examples):
        rel = script.relative_to(args.examples).as_posix()
        if args.only and rel not in args.only:
            continue
        extra = (["--improved"] if args.improved else []) + (["--startup"] if args.startup else [])
        record = drive(args.python, script, args.target, extra, args.timeout)
        print(rel, {k: record.get(k) for k in ("steps", "errors", "finished", "error")}, flush=True)
        results[rel] = record
    data = {
        "generation": args.generation,
        "commit": args.commit,
        "versions": versions(args.python),
        "conditions": "tests/parity/drive.py: seed 0, "
        + ("2.x start-up drive kept" if args.startup else "2.x skip_initialization=True")
        + ", not paced",
        "examples": dict(sorted(results.items())),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
