"""The README's numbers and docs/figures against the code (docs/regenerate.py).

The cheap part of ``python docs/regenerate.py --check`` runs here: the README's generated
blocks are what the record renders, docs/figures holds the files the record names, and a
fresh seed-0 run (shared with the acceptance test of seed 0) matches the record within the
stated tolerances.  CI runs the whole ``--check`` after the slow tier.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def load_regenerate():
    spec = importlib.util.spec_from_file_location("regenerate", ROOT / "docs" / "regenerate.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("regenerate", module)
    spec.loader.exec_module(module)
    return module


regen = load_regenerate()


@pytest.fixture(scope="module")
def record() -> dict:
    rec = regen.load_record()
    assert rec, "docs/measured.json is missing: run python docs/regenerate.py"
    return rec


def test_the_readme_blocks_are_what_the_record_renders(record):
    assert regen.check_readme(record) == []
    assert set(regen.readme_names(regen.README.read_text(encoding="utf-8"))) >= {
        "tests", "paper-story", "paper-table", "swarm", "export"
    }  # fmt: skip


def test_a_stale_readme_block_is_found(record):
    text = regen.README.read_text(encoding="utf-8").replace("| 0.58 |", "| 0.57 |", 1)
    text = text.replace(">= 0.58 |", ">= 0.57 |", 1)
    assert regen.check_readme(record, text) != []


def test_the_figures_are_the_files_the_record_names(record):
    assert regen.check_figures(record) == []


@pytest.mark.xdist_group("paper-seed0")
def test_a_fresh_seed_0_run_matches_the_record(record, paper_seed0, tmp_path):
    fresh = regen.paper_facts(paper_seed0, None, tmp_path)
    assert regen.differences(record["paper_seed0"], fresh, "paper_seed0") == []


def test_the_tolerances_are_the_documented_ones():
    diff = regen.differences
    assert diff({"violations": 0}, {"violations": 1}) != []  # counts of violations: exact
    assert diff({"s": [{"seed": 3, "steps": 1000}]}, {"s": [{"seed": 3, "steps": 999}]}) != []
    steps = "zone_steps_by_robot"  # counts of steps: within max(2, 1%)
    assert diff({"x": [{steps: [196]}]}, {"x": [{steps: [198]}]}) == []
    assert diff({"x": [{steps: [196]}]}, {"x": [{steps: [199]}]}) != []
    assert diff({"barrier_steps": 4000}, {"barrier_steps": 4040}) == []
    assert diff({"barrier_steps": 4000}, {"barrier_steps": 4041}) != []
    assert diff({"nees": [2.0]}, {"nees": [2.0019]}) == []  # numbers: 1e-3 relative
    assert diff({"nees": [2.0]}, {"nees": [2.0021]}) != []
    assert diff({"margin": 0.0}, {"margin": 9e-7}) == [] and diff({"m": 0.0}, {"m": 2e-6}) != []
    assert diff({"timing": {"run_seconds": 5}}, {"timing": {"run_seconds": 50}}) == []
    assert diff({"a": [1, 2]}, {"a": [1]}) != [] and diff({"a": 1}, {}) != []


@pytest.mark.slow
def test_the_check_fails_when_a_constant_of_the_paper_scenario_changes(record, tmp_path):
    """The pair distance 0.6 -> 0.59 (and kappa 1 -> 1.05): a seed-0 run no longer matches."""
    import matplotlib

    matplotlib.use("Agg")
    from robotarium_shim.app.experiment import run_experiment
    from robotarium_shim.app.scenario_io import load_scenario

    paper = load_scenario("paper")
    changed = [
        dataclasses.replace(paper, safety=dataclasses.replace(paper.safety, pair_distance=0.59)),
        dataclasses.replace(paper, controller=dataclasses.replace(paper.controller, kappa=1.05)),
    ]
    for k, scenario in enumerate(changed):
        result = run_experiment(scenario, tmp_path / str(k), steps=1000, seed=0, figures=False,
                                progress=False)  # fmt: skip
        fresh = {"lines": regen.team_lines(result.metrics)}
        found = regen.differences({"lines": record["paper_seed0"]["lines"]}, fresh)
        assert len(found) >= 5, found
