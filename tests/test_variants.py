"""Controller variants (controllers/variants.py): resolved from a scenario's [controller]
table or applied by name, and each one changes the controller the way its line says,
checked against independent coverage computations."""

import tomllib
from importlib import resources

import numpy as np
import pytest

from controllers.config import (
    ScenarioError,
    draw_priors,
    scenario_from_mapping,
    scenario_to_mapping,
    with_variant,
)
from controllers.coverage import coverage_state
from controllers.dynamics import coverage_velocity
from controllers.tracker import CoverageTracker
from controllers.variants import VARIANT_FLAGS, VARIANTS
from robotarium_shim.app.cli import main
from robotarium_shim.app.experiment import sensing_cost
from robotarium_shim.app.scenario_io import load_scenario
from vehicles.targets import VirtualTargets, world_streams


def paper_mapping():
    text = (resources.files("robotarium_shim.app") / "scenarios" / "paper.toml").read_text()
    return tomllib.loads(text)


def drawn(variant: str):
    scenario = with_variant(load_scenario("paper"), variant)
    return draw_priors(scenario, np.random.default_rng(3))


def first_steps(variant: str, steps: int):
    """The tracker of ``variant`` after ``steps`` steps at the initial poses, its outputs, and
    the poses (the same measurements for every variant)."""
    scenario = drawn(variant)
    tracker = CoverageTracker.from_scenario(scenario)
    targets = VirtualTargets.from_scenario(scenario)
    target_rng, sensor_rng, _ = world_streams(5)
    poses = np.array([r.initial_pose for r in scenario.robots])
    outs = []
    for _ in range(steps):
        targets.step(target_rng)
        pts = tracker.sensor_points(poses)
        outs.append(tracker.step(poses, targets.measure(sensor_rng, pts, tracker.kalman.model)))
    return scenario, tracker, outs, poses


def independent_state(scenario, out, weights=None):
    w = scenario.sensing_weights() if weights is None else weights
    return coverage_state(out.points, w, scenario.arena.bounds, out.density)


@pytest.mark.parametrize("name", list(VARIANTS))
def test_a_variant_sets_its_flags_and_survives_the_round_trip(name):
    scenario = with_variant(load_scenario("paper"), name)
    c = scenario.controller
    assert c.variant == name
    assert {k: getattr(c, k) for k in VARIANT_FLAGS} == VARIANTS[name].flags()
    assert scenario_from_mapping(scenario_to_mapping(scenario)) == scenario


def test_the_variant_field_of_a_scenario_file_resolves_to_its_flags():
    data = paper_mapping()
    for key in ("neumann_terms", "centroid_rate"):
        del data["controller"][key]
    data["controller"]["variant"] = "lloyd"
    c = scenario_from_mapping(data).controller
    assert (c.variant, c.neumann_terms, c.centroid_rate) == ("lloyd", 0, False)


def test_without_a_variant_field_the_flags_name_their_variant():
    assert load_scenario("paper").controller.variant == "paper"
    data = paper_mapping()
    data["controller"]["centroid_rate"] = False
    assert scenario_from_mapping(data).controller.variant == "no-feedforward"
    data["controller"]["neumann_terms"] = 3
    custom = scenario_from_mapping(data)
    assert custom.controller.variant == "custom"
    mapping = scenario_to_mapping(custom)
    assert "variant" not in mapping["controller"]
    assert scenario_from_mapping(mapping) == custom


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (
            {"variant": "lloyd"},  # paper.toml says neumann_terms = 1
            r"controller\.neumann_terms: variant 'lloyd' sets 0, got 1",
        ),
        (
            {"variant": "paper", "equal_weights": True},
            r"controller\.equal_weights: variant 'paper' sets False, got True",
        ),
        ({"variant": "voronoi"}, r"controller\.variant: must be one of \['paper', .*'voronoi'"),
        ({"zones_for_all": "yes"}, r"controller\.zones_for_all: must be true or false"),
    ],
)
def test_contradicting_or_bad_variant_fields_are_rejected_by_name(edit, message):
    data = paper_mapping()
    data["controller"].update(edit)
    with pytest.raises(ScenarioError, match=message):
        scenario_from_mapping(data)
    with pytest.raises(ScenarioError, match=r"variant: must be one of"):
        with_variant(load_scenario("paper"), "voronoi")


def test_a_scenario_read_with_zones_for_all_cannot_be_given_back_its_own_zones():
    shared = with_variant(load_scenario("paper"), "no-heterogeneous-zones")
    assert with_variant(shared, "no-heterogeneous-zones") == shared
    with pytest.raises(ScenarioError, match=r"variant 'lloyd': needs each robot's own zones"):
        with_variant(shared, "lloyd")


def test_lloyd_is_kappa_times_centroid_offset_alone():
    scenario, _, outs, _ = first_steps("lloyd", 2)
    for out in outs:
        cov = independent_state(scenario, out)
        np.testing.assert_allclose(out.u_nominal, cov.centroids - out.points, atol=1e-12)


@pytest.mark.parametrize(("name", "terms"), [("neumann0", 0), ("paper", 1), ("neumann2", 2)])
def test_neumann_variants_sum_their_number_of_jacobian_powers(name, terms):
    scenario, _, (out,), _ = first_steps(name, 1)  # first step: no dc/dt yet
    cov = independent_state(scenario, out)
    J = cov.dc_dp
    series = sum(np.linalg.matrix_power(J, k) for k in range(terms + 1))
    expected = (series @ (cov.centroids - out.points).ravel()).reshape(-1, 2)
    np.testing.assert_allclose(out.u_nominal, expected, atol=1e-10)


def test_no_feedforward_drops_exactly_the_centroid_rate():
    scenario, _, outs, _ = first_steps("no-feedforward", 2)
    _, _, paper_outs, _ = first_steps("paper", 2)
    cov = independent_state(scenario, outs[1])
    plain = coverage_velocity(outs[1].points, cov.centroids, cov.dc_dp, None)
    np.testing.assert_allclose(outs[1].u_nominal, plain, atol=1e-10)
    # the paper's second step adds (I + J) dc/dt, which is not zero
    assert np.abs(paper_outs[1].u_nominal - plain).max() > 1e-4


def test_homogeneous_covers_ordinary_voronoi_cells_and_reports_the_weighted_cost():
    scenario, tracker, (out,), _ = first_steps("homogeneous", 1)
    np.testing.assert_allclose(tracker.weights, np.full(5, 7.0))  # 10 * mean(0.5..0.9)
    grid = coverage_state(out.points, np.ones(5), scenario.arena.bounds, out.density, "grid",
                          resolution=0.004)  # fmt: skip
    np.testing.assert_allclose(out.coverage.centroids, grid.centroids, atol=2e-3)
    weighted = coverage_state(out.points, scenario.sensing_weights(), scenario.arena.bounds,
                              out.density, "grid", resolution=0.004)  # fmt: skip
    cost = sensing_cost(scenario, tracker, out, lost=())
    assert cost == pytest.approx(weighted.cost, rel=2e-3)
    assert abs(out.coverage.cost - cost) > 1e-3 * cost  # the equal-weight cost is another one


@pytest.mark.parametrize(("name", "held"), [("paper", False), ("no-heterogeneous-zones", True)])
def test_without_heterogeneous_zones_an_aerial_robot_is_held_off_the_hill(name, held):
    scenario = drawn(name)
    tracker = CoverageTracker.from_scenario(scenario)
    poses = np.array([r.initial_pose for r in scenario.robots])
    poses[2] = [0.0, -0.45, np.pi / 2]  # robot 3 (aerial) facing the hill's rim (b = 0.4)
    points = tracker.sensor_points(poses)
    u = np.zeros((5, 2))
    u[2] = [0.0, 0.1]  # straight onto the hill
    result = tracker.safety.filter(points, u, poses)
    if held:
        assert scenario.robots[2].zones == ("hill",)
        assert result.u[2, 1] < 0.05
    else:
        assert result.u[2, 1] == pytest.approx(0.1, abs=1e-6)


def test_run_takes_a_variant_on_the_command_line(tmp_path, capsys):
    assert main(["run", "--variant", "lloyd", "--steps", "3", "--quiet", "--out",
                 str(tmp_path)]) == 0  # fmt: skip
    assert 'variant = "lloyd"' in (tmp_path / "scenario.toml").read_text()
    with pytest.raises(SystemExit) as exc:
        main(["run", "--variant", "voronoi"])
    assert exc.value.code == 2
    assert "invalid choice: 'voronoi'" in capsys.readouterr().err
