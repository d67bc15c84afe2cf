"""The tracking task as a PettingZoo / Gymnasium environment: the API checkers, seeds,
the paper's policy against ``hetcov run``, observations, rewards, terminations."""

from __future__ import annotations

import warnings

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

pytest.importorskip("pettingzoo")
gymnasium = pytest.importorskip("gymnasium")

from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test  # noqa: E402

from controllers.coverage import coverage_state  # noqa: E402
from robotarium_shim.app.envs.gym_wrapper import ENV_ID, CentralisedTrackingEnv  # noqa: E402
from robotarium_shim.app.envs.layout import neighbour_slots  # noqa: E402
from robotarium_shim.app.envs.policies import (  # noqa: E402
    CoverageTrackerPolicy,
    RandomPolicy,
    rollout,
)
from robotarium_shim.app.envs.tracking import env as aec_env  # noqa: E402
from robotarium_shim.app.envs.tracking import parallel_env  # noqa: E402
from robotarium_shim.app.experiment import run_experiment  # noqa: E402
from robotarium_shim.app.metrics import compute_metrics  # noqa: E402
from robotarium_shim.app.scenario_io import load_scenario  # noqa: E402

SHORT = 20


def test_pettingzoo_parallel_api_and_seed_tests_pass():
    parallel_api_test(parallel_env(max_steps=SHORT), num_cycles=1000)
    parallel_seed_test(lambda: parallel_env(max_steps=SHORT))


def test_the_aec_form_passes_pettingzoos_api_test():
    api_test(aec_env(max_steps=SHORT), num_cycles=3 * SHORT)


def test_gymnasium_check_env_passes_on_the_centralised_wrapper():
    from gymnasium.utils.env_checker import check_env

    e = gymnasium.make(ENV_ID, max_steps=SHORT)
    with warnings.catch_warnings():
        # infinite Box bounds (positions, estimates and covariances are unbounded) and the
        # 'human' mode on a headless backend are warned about, by design
        warnings.simplefilter("ignore", UserWarning)
        check_env(e.unwrapped)
    e.close()


def _episode(env, seed, policy_seed=5, steps=None):
    obs, infos = env.reset(seed=seed)
    for space in (env.action_space(a) for a in env.possible_agents):
        space.seed(policy_seed)
    frames = [(obs, infos)]
    while env.agents:
        actions = {a: env.action_space(a).sample() for a in env.agents}
        frames.append(env.step(actions))
    return frames


def _same(a, b):
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, tuple | list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, np.ndarray):
        return a.dtype == b.dtype and np.array_equal(a, b)
    return a == b


def test_the_same_seed_gives_the_identical_episode_and_reset_without_one_takes_the_next():
    one, two = parallel_env(max_steps=SHORT), parallel_env(max_steps=SHORT)
    first = _episode(one, seed=11)
    assert _same(first, _episode(two, seed=11))  # bit for bit, infos included
    assert not _same(first[1][0], _episode(two, seed=12)[1][0])  # another world
    one.reset(seed=11)
    following = one.reset()  # no seed: the next one, 12
    assert one.episode_seed == 12
    assert _same(following, two.reset(seed=12))


@pytest.mark.parametrize(("variant", "steps"), [(None, 60), ("homogeneous", 25)])
def test_the_paper_policy_through_the_env_is_hetcov_run(tmp_path, variant, steps):
    """Same scenario and seed: the poses (and every logged array) equal hetcov run's."""
    from controllers.config import with_variant

    scenario = load_scenario("paper")
    if variant is not None:
        scenario = with_variant(scenario, variant)
    ref = run_experiment(scenario, tmp_path, steps=steps, seed=3, progress=False, figures=False)
    for share in (True, False):  # the environment's coverage memo, or the policy's own
        env = parallel_env(scenario=scenario, max_steps=steps)
        policy = (CoverageTrackerPolicy.for_env(env) if share else CoverageTrackerPolicy(
            env.scenario, env.layout, env.possible_agents, coverage_state))  # fmt: skip
        episode = rollout(env, policy, seed=3)
        assert episode.steps == steps and not episode.terminated
        a, b = ref.log.arrays(), env.log.arrays()
        assert np.abs(a["poses"] - b["poses"]).max() <= 1e-9
        for name in a.keys() - {"step_time"}:
            np.testing.assert_array_equal(a[name], b[name], err_msg=name)
        m = compute_metrics(env.loop.scenario, env.log, env.loop.robotarium.errors, 3,
                            env.loop.current.plan.points)  # fmt: skip
        for key in ("cost", "final_rmse", "nees", "min_pairwise_distance", "collisions"):
            assert m[key] == ref.metrics[key], key
        if share:
            assert env.coverage_memo.hits == steps  # the policy computed no coverage
        # the return is the negated cost (17) of the states the actions led to
        costs = [*ref.metrics["cost"][1:], float(env.loop.current.sensing.cost)]
        assert episode.team_return == pytest.approx(-sum(costs), rel=1e-12)


def test_observation_holds_the_loops_state_exactly():
    env = parallel_env(max_steps=SHORT)
    obs, _ = env.reset(seed=4)
    for _ in range(8):
        obs, *_ = env.step({a: np.array([0.05, 0.02]) for a in env.agents})
    s = env.loop.current
    L = env.layout
    stack = np.stack([obs[a] for a in env.possible_agents])
    assert stack.shape == (5, L.size) and all(obs[a] in env.observation_space(a) for a in obs)
    np.testing.assert_array_equal(L.field(stack, "point"), s.plan.points)
    pose = L.field(stack, "pose")
    np.testing.assert_array_equal(pose[:, :2], s.poses[:, :2])
    np.testing.assert_allclose(np.arctan2(pose[:, 3], pose[:, 2]),
                               np.arctan2(np.sin(s.poses[:, 2]), np.cos(s.poses[:, 2])))  # fmt: skip
    kinds = [r.kind for r in env.scenario.robots]
    np.testing.assert_array_equal(L.field(stack, "kind")[:, 1], [k == "aerial" for k in kinds])
    np.testing.assert_array_equal(
        L.field(stack, "sensing_radius")[:, 0], [r.sensing_radius for r in env.scenario.robots]
    )
    est = env.loop.controller.kalman.estimates
    for i in range(5):  # every robot sees the one team filter
        np.testing.assert_array_equal(L.field(stack[i], "estimates"), [e.x for e in est])
        np.testing.assert_array_equal(L.field(stack[i], "covariances"), [e.P for e in est])


@settings(max_examples=40, deadline=None)
@given(
    st.integers(2, 8).flatmap(
        lambda n: st.tuples(
            st.lists(st.tuples(st.floats(-1.5, 1.5), st.floats(-1, 1)), min_size=n, max_size=n),
            st.lists(st.floats(0.0, 1.2), min_size=n, max_size=n),
            st.integers(0, n + 1),
        )
    )
)
def test_neighbour_slots_are_the_robots_within_range_nearest_first(case):
    pts, radii, slots = case
    p, r = np.array(pts), np.array(radii)
    out = neighbour_slots(p, r, np.empty((len(p), slots, 3)))
    for i in range(len(p)):
        others = [(float(np.hypot(*(p[j] - p[i]))), j) for j in range(len(p)) if j != i]
        within = sorted((d, j) for d, j in others if d <= r[i])[:slots]
        expected = np.zeros((slots, 3))
        for k, (_, j) in enumerate(within):
            expected[k] = [*(p[j] - p[i]), 1.0]
        np.testing.assert_array_equal(out[i], expected)


def test_rewards_are_the_robots_shares_of_17_plus_the_chosen_terms():
    env = parallel_env(max_steps=SHORT, tracking_weight=2.0)
    env.reset(seed=1)
    obs, rewards, *_, infos = env.step({a: np.array([0.1, 0.0]) for a in env.agents})
    s = env.loop.current
    est = np.array([e.x[:2] for e in env.loop.controller.kalman.estimates])
    e = float(np.mean(np.linalg.norm(est - s.truth[:, :2], axis=1)))
    r = np.array([rewards[a] for a in env.possible_agents])
    np.testing.assert_allclose(r, -s.sensing.cell_costs - 2.0 * e, rtol=1e-14, atol=0)
    assert (-r - 2.0 * e).sum() == pytest.approx(s.sensing.cost, rel=1e-12)
    assert infos["robot_1"]["tracking_error"] == pytest.approx(e)


def _drive(env, velocity_of, steps, until=lambda infos: False, after=0):
    """Step with a per-robot velocity rule, at most ``steps`` steps or ``after`` steps past
    the first whose infos satisfy ``until``; returns the (rewards, terms, truncs, infos)."""
    obs = env.reset(seed=0)[0]
    out, stop = [], steps
    while env.agents and len(out) < stop:
        points = env.layout.field(np.stack([obs[a] for a in env.possible_agents]), "point")
        obs, *rest = env.step({a: velocity_of(i, points) for i, a in enumerate(env.agents)})
        out.append(rest)
        if stop == steps and until(rest[3]):
            stop = min(steps, len(out) + after)
    return out


def _into_the_hill(i, points):  # robot 1 heads for the hill's centre, the others stay
    if i != 0:
        return np.zeros(2)
    d = -points[0]
    return 0.19 * d / np.linalg.norm(d)


def test_without_the_filter_zone_violations_are_counted_and_penalised():
    def inside(infos):
        return infos["robot_1"]["violations"]["zone"]

    off = parallel_env(max_steps=300, safety_filter=False, violation_penalty=3.0)
    steps = _drive(off, _into_the_hill, 300, until=inside)
    assert inside(steps[-1][3]), "robot 1 never entered the hill without the filter"
    rewards, _, _, info = steps[-1]
    assert rewards["robot_1"] == pytest.approx(-info["robot_1"]["cost_share"] - 3.0, abs=1e-12)
    assert not any(s[3]["robot_2"]["violations"]["zone"] for s in steps)
    on = parallel_env(max_steps=300, violation_penalty=3.0)
    guarded = _drive(on, _into_the_hill, len(steps) + 20)
    assert not any(inside(s[3]) for s in guarded)


def _head_on(i, points):  # robots 1 and 2 drive at each other, the others stay
    if i > 1:
        return np.zeros(2)
    d = points[1 - i] - points[i]
    return 0.19 * d / np.linalg.norm(d)


@pytest.mark.parametrize("on_error", ["terminate", "penalty"])
def test_a_collision_as_the_robotarium_counts_it_ends_or_costs_the_episode(on_error):
    def collided(infos):
        return infos["robot_1"]["robotarium_errors"]["collision"] > 0

    env = parallel_env(max_steps=300, safety_filter=False, on_error=on_error, error_penalty=7.0)
    steps = _drive(env, _head_on, 300, until=collided, after=3)
    first = next(
        i for i, s in enumerate(steps) if s[3]["robot_1"]["robotarium_errors"]["collision"]
    )
    rewards, terms, truncs, info = steps[first]
    count = info["robot_1"]["robotarium_errors"]["collision"]
    assert rewards["robot_3"] == pytest.approx(-info["robot_3"]["cost_share"] - 7.0 * count)
    assert info["robot_1"]["violations"]["pair"]  # far inside D = 0.6 by then
    if on_error == "terminate":
        assert all(terms.values()) and first == len(steps) - 1 and env.agents == []
        with pytest.raises(RuntimeError, match="call reset"):
            env.step({})
    else:
        assert not any(terms.values()) and len(steps) > first + 1
    assert env.loop.robotarium.errors["collision"] >= count
    with_filter = _drive(parallel_env(max_steps=300), _head_on, first + 10)
    assert sum(s[3]["robot_1"]["robotarium_errors"]["collision"] for s in with_filter) == 0


def test_truncation_at_max_steps_and_the_scenarios_steps_by_default():
    env = parallel_env(max_steps=5)
    steps = _drive(env, lambda i, p: np.zeros(2), 10)
    assert len(steps) == 5 and all(steps[-1][2].values()) and not any(steps[-1][1].values())
    assert parallel_env().max_steps == load_scenario("paper").run.steps


@pytest.mark.parametrize(
    ("actions", "message"),
    [
        ({"robot_1": [0.0, 0.0]}, r"missing \['robot_2'"),
        (
            {**{f"robot_{i}": [0, 0] for i in range(1, 6)}, "robot_9": [0, 0]},
            r"unknown \['robot_9'\]",
        ),
        (
            {**{f"robot_{i}": [0, 0] for i in range(1, 5)}, "robot_5": [np.nan, 0]},
            "action of robot_5",
        ),
        (
            {**{f"robot_{i}": [0, 0] for i in range(1, 5)}, "robot_5": [1, 2, 3]},
            "action of robot_5",
        ),
    ],
)
def test_bad_actions_are_refused_naming_the_agent(actions, message):
    env = parallel_env(max_steps=5)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=message):
        env.step(actions)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"on_error": "ignore"}, "on_error must be 'terminate' or 'penalty', got 'ignore'"),
        ({"error_penalty": -1}, "error_penalty must be a number >= 0, got -1"),
        ({"max_steps": 0}, "max_steps must be an integer >= 1, got 0"),
        ({"render_mode": "ansi"}, "render_mode must be None"),
        ({"max_neighbours": -2}, "max_neighbours must be an integer >= 0, got -2"),
        ({"safety_filter": "no"}, "safety_filter must be True or False"),
    ],
)
def test_bad_options_are_refused_naming_the_field(kwargs, message):
    with pytest.raises(ValueError, match=message):
        parallel_env(**kwargs)


def test_rgb_array_frames_show_the_snapshot_and_human_mode_draws_headless():
    env = parallel_env(render_mode="rgb_array", max_steps=SHORT)
    env.reset(seed=0)
    env.step({a: np.zeros(2) for a in env.agents})
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    colours = np.unique(frame.reshape(-1, 3), axis=0)
    assert len(colours) > 50  # arena, hill, cells, robots, targets, ellipses, text
    hill = np.array([0xDA, 0xA5, 0x20])  # the snapshots' goldenrod hill outline
    assert np.any(np.all(np.abs(frame.astype(int) - hill) < 30, axis=-1))
    env.close()
    human = parallel_env(render_mode="human", max_steps=SHORT)
    human.reset(seed=0)
    with pytest.warns(UserWarning, match="no window"):
        assert human.render() is None
    human.close()
    assert parallel_env().reset(seed=0) and parallel_env().render_mode is None


def test_the_gym_wrapper_scales_actions_and_sums_the_rewards():
    g = CentralisedTrackingEnv(max_steps=SHORT)
    p = parallel_env(max_steps=SHORT)
    flat, _ = g.reset(seed=2)
    obs, _ = p.reset(seed=2)
    np.testing.assert_array_equal(flat, np.concatenate([obs[a] for a in p.possible_agents]))
    a = np.tile([1.0, -0.5], 5)
    flat, reward, terminated, truncated, info = g.step(a)
    high = p.action_space("robot_1").high
    obs, rewards, *_ = p.step({x: np.array([1.0, -0.5]) * high for x in p.possible_agents})
    np.testing.assert_array_equal(flat, np.concatenate([obs[x] for x in p.possible_agents]))
    assert reward == pytest.approx(sum(rewards.values()), rel=1e-15)
    assert not terminated and not truncated and set(info["agents"]) == set(p.possible_agents)


def test_the_paper_policy_runs_through_the_gym_wrapper_as_through_the_parallel_env():
    g = CentralisedTrackingEnv(max_steps=SHORT)
    p = parallel_env(max_steps=SHORT)
    gp, pp = CoverageTrackerPolicy.for_env(g), CoverageTrackerPolicy.for_env(p)
    flat, _ = g.reset(seed=6)
    obs, _ = p.reset(seed=6)
    total_g = total_p = 0.0
    for _ in range(SHORT):
        flat, reward, *_ = g.step(g.join(gp(g.split(flat))))
        obs, rewards, *_ = p.step(pp(obs))
        total_g, total_p = total_g + reward, total_p + sum(rewards.values())
    assert total_g == pytest.approx(total_p, rel=1e-9)
    np.testing.assert_allclose(g.parallel.log.arrays()["poses"], p.log.arrays()["poses"],
                               rtol=0, atol=1e-12)  # fmt: skip


def test_the_paper_policy_beats_a_random_one():
    env = parallel_env(max_steps=100)
    paper = rollout(env, CoverageTrackerPolicy.for_env(env), seed=0)
    random = rollout(env, RandomPolicy(env, seed=0), seed=0)
    assert paper.team_return > random.team_return
    assert paper.robotarium_errors == {"collision": 0, "boundary": 0, "actuator": 0}
