"""Test-session configuration.

Hypothesis runs one profile everywhere, the README's test command and CI alike:
``deterministic`` draws the same examples on every run (``derandomize``: seeded from each
test's own source), keeps no example database (nothing from an earlier run is replayed, and
parallel workers share no files), and has no deadline or too-slow health check (both are
wall-clock limits, which a busy machine breaks).  Random exploration is opt-in:
``HYPOTHESIS_PROFILE=explore python -m pytest`` draws new examples each run and saves what
fails in ``.hypothesis/`` to replay it.  A failure found that way is a defect to fix (at the
root, or in the test's oracle), then kept as an ``@example`` in the test.
"""

from __future__ import annotations

import os

# pymavlink picks its dialect (MAVLink 1 or 2) once, when mavutil is first imported, from
# this variable: set it before any test module imports a client (dronekit imports mavutil
# at collection), so that every test in the session speaks MAVLink 2 whatever the order.
os.environ["MAVLINK20"] = "1"

import pytest  # noqa: E402
from hypothesis import HealthCheck, settings  # noqa: E402

_WALL_CLOCK_FREE = {"deadline": None, "suppress_health_check": [HealthCheck.too_slow]}
settings.register_profile(
    "deterministic", derandomize=True, database=None, print_blob=True, **_WALL_CLOCK_FREE
)
settings.register_profile("explore", derandomize=False, print_blob=True, **_WALL_CLOCK_FREE)
PROFILES = ("deterministic", "explore")
_profile = os.environ.get("HYPOTHESIS_PROFILE", "deterministic")
if _profile not in PROFILES:
    raise pytest.UsageError(
        f"HYPOTHESIS_PROFILE={_profile!r}: expected one of {', '.join(PROFILES)}"
    )
settings.load_profile(_profile)


@pytest.fixture(scope="module")
def paper_export(tmp_path_factory):
    """The paper scenario exported once for the tests of a module: (folder, written files)."""
    from robotarium_shim.app.export import export_robotarium

    out = tmp_path_factory.mktemp("export") / "submission"
    return out, export_robotarium("paper", out)


@pytest.fixture(scope="session")
def paper_seed0(tmp_path_factory):
    """The paper scenario's documented run (1000 steps, seed 0, with figures), run once per
    session: the README's figures and numbers come from it (docs/regenerate.py), and the
    acceptance tests of seed 0 read it too.  Tests using it share an xdist group."""
    import matplotlib

    matplotlib.use("Agg")
    from robotarium_shim.app.experiment import run_experiment
    from robotarium_shim.app.scenario_io import load_scenario

    out = tmp_path_factory.mktemp("paper-seed0") / "run"
    return run_experiment(load_scenario("paper"), out, steps=1000, seed=0, progress=False)
