"""Sweep specifications (``hetcov sweep SPEC.toml``): which runs a study makes.

A spec is a TOML file::

    [sweep]
    name = "paper-baselines"
    scenarios = ["paper"]              # built-in names, or files relative to the spec
    variants = "all"                   # or a list of names of controllers/variants.py
    seeds = { first = 0, last = 31 }   # a range (both ends included), or a list [0, 4, 9]
    steps = 1000

    [parameters]                       # optional: every combination is run
    kappa = [0.5, 1, 2]                # a field of one scenario table, or "table.field"

Each run is one :class:`RunTask`: its scenario fully resolved (parameters, then the
variant), its seed and steps. Its ``run_id`` is derived from that content, so a run is
found again when the same spec is run again, and a changed scenario file is a new run.
"""

from __future__ import annotations

import hashlib
import json
import re
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from itertools import product
from pathlib import Path
from typing import Any

from controllers.config import (
    Scenario,
    ScenarioError,
    scenario_from_mapping,
    scenario_to_mapping,
    with_variant,
)
from controllers.variants import VARIANT_FLAGS, VARIANTS
from robotarium_shim.app.scenario_io import load_scenario_with_source


class SpecError(ValueError):
    """A sweep spec is missing a field or has a bad value (the message names it)."""


@dataclass(frozen=True)
class RunTask:
    """One run of a sweep: what a worker needs, and the key it is stored under."""

    run_id: str
    scenario_label: str
    variant: str
    seed: int
    steps: int
    parameters: tuple[tuple[str, Any], ...]
    scenario: Scenario

    def key_fields(self) -> dict[str, Any]:
        """The columns that identify the run in ``runs.parquet``."""
        fields = {"run_id": self.run_id, "scenario": self.scenario_label}
        fields |= {"variant": self.variant, "seed": self.seed, "steps": self.steps}
        return fields | {f"param.{k}": v for k, v in self.parameters}


@dataclass(frozen=True)
class SweepSpec:
    name: str
    scenarios: tuple[str, ...]
    variants: tuple[str, ...]
    seeds: tuple[int, ...]
    steps: int
    parameters: tuple[tuple[str, tuple[Any, ...]], ...]
    base: Path  # the folder scenario paths are relative to

    def tasks(self) -> list[RunTask]:
        """Every run of the sweep, seed by seed (then scenario, parameters, variant): the
        runs finished first, or by an interrupted sweep, cover every group alike."""
        groups = []  # (label, params, variant, scenario)
        names = [k for k, _ in self.parameters]
        for label in self.scenarios:
            _, mapping = load_scenario_with_source(_scenario_source(label, self.base))
            for values in product(*(v for _, v in self.parameters)):
                params = tuple(zip(names, values, strict=True))
                base = _with_parameters(mapping, params, label)
                groups += [(_label(label), params, v, with_variant(base, v)) for v in self.variants]
        return [
            RunTask(run_id(label, v, seed, self.steps, sc), label, v, seed, self.steps, params, sc)
            for seed in self.seeds
            for label, params, v, sc in groups
        ]


def run_id(label: str, variant: str, seed: int, steps: int, scenario: Scenario) -> str:
    """``<scenario>-<variant>-s<seed>-<hash>``: the hash covers the whole resolved scenario,
    the seed and the steps (the run is deterministic from these)."""
    content = json.dumps(
        [scenario_to_mapping(scenario), seed, steps], sort_keys=True, separators=(",", ":")
    )
    digest = hashlib.sha256(content.encode()).hexdigest()[:10]
    safe = re.sub(r"[^A-Za-z0-9_.-]+", "_", label)
    return f"{safe}-{variant}-s{seed}-{digest}"


def _label(scenario: str) -> str:
    return Path(scenario).stem if scenario.endswith(".toml") else scenario


def _scenario_source(label: str, base: Path) -> str | Path:
    path = base / label
    return path if label.endswith(".toml") or path.is_file() else label


def _with_parameters(mapping: Mapping[str, Any], params, label: str) -> Scenario:
    """The scenario of ``mapping`` with the grid values set, validated again."""
    data = json.loads(json.dumps(mapping))  # a deep copy of plain TOML data
    for key, value in params:
        table, field = _resolve_key(data, key)
        data[table][field] = value
    try:
        return scenario_from_mapping(data)
    except ScenarioError as exc:
        shown = ", ".join(f"{k} = {v!r}" for k, v in params)
        raise SpecError(f"scenario {label!r} with {shown}: {exc}") from None


def _resolve_key(data: Mapping[str, Any], key: str) -> tuple[str, str]:
    """``table.field`` as given, or the one table of the scenario holding ``field``."""
    if "." in key:
        table, field = key.split(".", 1)
        if not isinstance(data.get(table), dict):
            raise SpecError(f"parameters.{key}: the scenario has no table [{table}]")
        return table, field
    tables = [t for t, v in data.items() if isinstance(v, dict) and key in v]
    if len(tables) != 1:
        where = f"in tables {tables}" if tables else "in no table of the scenario"
        raise SpecError(f"parameters.{key}: found {where}; write it as table.field")
    return tables[0], key


def builtin_specs() -> list[str]:
    """Names of the sweep specs shipped with hetcov (``robotarium_shim/app/sweeps``)."""
    folder = resources.files("robotarium_shim.app") / "sweeps"
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(".toml"))


def load_spec(name_or_path: str | Path) -> SweepSpec:
    """Read a spec file; a name (or file name) of a shipped spec that is not a file here
    reads the shipped one.

    Raises:
        SpecError: missing file, bad TOML or a bad field, named in the message.
    """
    path = Path(name_or_path)
    if path.is_file():
        label, base = str(path), path.parent
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise SpecError(f"{label}: cannot read it as UTF-8 text ({exc})") from None
    else:
        name = path.name if path.name.endswith(".toml") else f"{path.name}.toml"
        if name not in builtin_specs():
            raise SpecError(
                f"{name_or_path}: no such sweep spec (shipped: {', '.join(builtin_specs())})"
            )
        source = resources.files("robotarium_shim.app") / "sweeps" / name
        text, label, base = source.read_text(encoding="utf-8"), f"spec {name!r}", Path.cwd()
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SpecError(f"{label}: not valid TOML: {exc}") from None
    try:
        return spec_from_mapping(data, base)
    except SpecError as exc:
        raise SpecError(f"{label}: {exc}") from None


def spec_from_mapping(data: Mapping[str, Any], base: Path) -> SweepSpec:
    """Validate a parsed spec."""
    unknown = sorted(set(data) - {"sweep", "parameters"})
    if unknown:
        raise SpecError(f"{unknown[0]}: unknown table (a spec has [sweep] and [parameters])")
    sweep = data.get("sweep")
    if not isinstance(sweep, dict):
        raise SpecError("sweep: missing table [sweep]")
    extra = sorted(set(sweep) - {"name", "description", "scenarios", "variants", "seeds", "steps"})
    if extra:
        raise SpecError(f"sweep.{extra[0]}: unknown field (value {sweep[extra[0]]!r})")
    name = sweep.get("name", "sweep")
    if not isinstance(name, str):
        raise SpecError(f"sweep.name: must be a string, got {name!r}")
    scenarios = sweep.get("scenarios", ["paper"])
    if not _strings(scenarios):
        raise SpecError(f"sweep.scenarios: must be a non-empty list of strings, got {scenarios!r}")
    variants = sweep.get("variants", ["paper"])
    if variants == "all":
        variants = list(VARIANTS)
    if not _strings(variants):
        raise SpecError(f'sweep.variants: must be "all" or a list of names, got {variants!r}')
    for v in variants:
        if v not in VARIANTS:
            raise SpecError(f"sweep.variants: unknown variant {v!r} (known: {list(VARIANTS)})")
    steps = sweep.get("steps")
    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 1:
        raise SpecError(f"sweep.steps: must be a positive integer, got {steps!r}")
    parameters = []
    for key, values in _dotted(data.get("parameters", {})):
        if not isinstance(values, list) or not values:
            raise SpecError(f"parameters.{key}: must be a non-empty list of values, got {values!r}")
        if key.rsplit(".", 1)[-1] in (*VARIANT_FLAGS, "variant", "steps", "seed"):
            raise SpecError(f"parameters.{key}: set by the variants or the sweep; not a parameter")
        parameters.append((key, tuple(values)))
    return SweepSpec(
        name=name,
        scenarios=tuple(scenarios),
        variants=tuple(dict.fromkeys(variants)),
        seeds=_seeds(sweep.get("seeds")),
        steps=steps,
        parameters=tuple(parameters),
        base=base,
    )


def _dotted(table: Mapping[str, Any], prefix: str = "") -> list[tuple[str, Any]]:
    """``controller.kappa = [...]`` (a nested table in TOML) as the key ``controller.kappa``."""
    if not isinstance(table, Mapping):
        raise SpecError(f"parameters: must be a table, got {table!r}")
    items: list[tuple[str, Any]] = []
    for key, value in table.items():
        if isinstance(value, Mapping):
            items += _dotted(value, f"{prefix}{key}.")
        else:
            items.append((f"{prefix}{key}", value))
    return items


def _strings(v: Any) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, str) for x in v)


def _seeds(v: Any) -> tuple[int, ...]:
    def ok(x: Any) -> bool:
        return isinstance(x, int) and not isinstance(x, bool) and x >= 0

    if isinstance(v, dict) and set(v) == {"first", "last"} and ok(v["first"]) and ok(v["last"]):
        if v["last"] < v["first"]:
            raise SpecError(f"sweep.seeds: last must be >= first, got {v!r}")
        return tuple(range(v["first"], v["last"] + 1))
    if isinstance(v, list) and v and all(ok(x) for x in v) and len(set(v)) == len(v):
        return tuple(v)
    raise SpecError(
        "sweep.seeds: must be {first = A, last = B} or a list of distinct non-negative "
        f"integers, got {v!r}"
    )
