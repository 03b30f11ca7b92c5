"""learning/env.py: the PettingZoo environment over the closed loop, an optional extra.

PettingZoo's own API test; the zero action is the closed loop (and with an ideal camera
``fleet run``) bit for bit; a correction acts in the step it is given; rewards add up to
collected - lost; seeding; bad actions; the extra stays optional."""

import ast
import importlib
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test  # (the test extra brings the learning extra)

from control.loop import ClosedLoopModel
from learning.env import FleetEnv
from model.fleet import FleetModel
from model.parameters import Parameters

ROOT = Path(__file__).resolve().parents[1]
SMALL = dict(n_robots=4, duration=20)
#: items collected and lost within 30 s with 3 robots
BUSY = dict(n_robots=3, duration=30, belt_speed=0.15, arrival_mean=1.0, arrival_sd=0.5)


def zero(env):
    return {a: np.zeros(2, dtype=np.float32) for a in env.agents}


def run(env, seed, policy=zero):
    """One episode from reset(seed); (observations, total reward per agent) along the way."""
    obs, _ = env.reset(seed=seed)
    seen, total = [obs], dict.fromkeys(env.agents, 0.0)
    while env.agents:
        obs, rewards, terminations, truncations, _ = env.step(policy(env))
        assert not any(terminations.values())
        seen.append(obs)
        for agent, r in rewards.items():
            total[agent] += r
    return seen, total


def test_parallel_api_test_passes_without_warnings():
    env = FleetEnv(**SMALL)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the test warns, not fails, on missing keys
        parallel_api_test(env, num_cycles=500)  # 400 steps: both episodes run to truncation
    assert env.agents == []


def test_the_zero_action_is_the_closed_loop_and_fleet_run():
    env = FleetEnv(**BUSY)
    _, total = run(env, seed=3)
    summary = env.model.summary()
    assert summary == ClosedLoopModel(rng=3, **BUSY).run()
    fleet_run = FleetModel(rng=3, **BUSY).run()  # the open loop: an ideal camera changes nothing
    assert ({k: v for k, v in summary.items() if k != "closed_loop"}
            == {k: v for k, v in fleet_run.items() if k != "closed_loop"})
    assert summary["items_collected"] > 0 and summary["items_lost"] > 0
    assert set(total.values()) == {summary["items_collected"] - summary["items_lost"]}


def test_the_zero_action_is_the_closed_loop_through_an_imperfect_camera():
    camera = dict(camera_noise=0.01, camera_latency=2, camera_drop=0.1, camera_every=2)
    env = FleetEnv(**SMALL, **camera)
    run(env, seed=5)
    assert env.model.summary() == ClosedLoopModel(rng=5, **SMALL, **camera).run()


def test_rewards_add_up_to_collected_minus_lost_under_any_actions():
    env = FleetEnv(**BUSY)
    rng = np.random.default_rng(0)
    _, total = run(env, seed=1, policy=lambda e: {a: rng.uniform(-1, 1, 2) for a in e.agents})
    m = env.model
    assert m.items_collected + m.items_lost > 0
    assert set(total.values()) == {m.items_collected - m.items_lost}


def test_a_correction_moves_the_robot_in_the_step_it_is_given():
    # (robots that drive exactly their commands, so that a position can be worked out)
    env = FleetEnv(n_robots=3, duration=5, contact="none", motion_noise=0.0)
    env.reset(seed=2)
    model = env.model
    before = model.space.agent_positions[:3].copy()
    a = np.array([0.5, -0.25])
    env.step({"robot_2": a})
    after = model.space.agent_positions[:3]
    v = dict(zip(model.commands.ids, model.commands.velocity))  # this step's commands
    want = v[2] + a * env.v_c
    want *= min(1.0, env.v_c / np.hypot(*want))  # the model keeps it to v_c
    np.testing.assert_allclose((after[1] - before[1]) / model.dt, want, rtol=1e-9)
    for row, rid in ((0, 1), (2, 3)):  # the others follow their commands exactly
        np.testing.assert_array_equal(after[row], before[row] + v[rid] * model.dt)
    # nothing is left over: a step run outside the env follows the controller exactly
    before = model.space.agent_positions[:3].copy()
    model.step()
    v = dict(zip(model.commands.ids, model.commands.velocity))
    for row, rid in ((0, 1), (1, 2), (2, 3)):
        np.testing.assert_array_equal(model.space.agent_positions[row], before[row] + v[rid] * model.dt)


def test_observations_lie_in_their_spaces_and_the_spaces_are_cached():
    env = FleetEnv(**BUSY, n_items=3, n_robots_seen=1)
    rng = np.random.default_rng(4)
    seen, _ = run(env, seed=4, policy=lambda e: {a: rng.uniform(-1, 1, 2) for a in e.agents})
    agent = env.possible_agents[0]
    space = env.observation_space(agent)
    assert space is env.observation_space(agent) and env.action_space(agent) is env.action_space(agent)
    assert space.shape == (len(env.observation_layout()),) == (9 + 3 * 3 + 3 * 1,)
    assert env.action_space(agent).shape == (2,) and env.action_space(agent).dtype == np.float32
    for obs in seen:
        for a, o in obs.items():
            assert o.dtype == np.float32 and space.contains(o), (a, o)
    assert any(o[env.observation_layout().index("item2_present")] for obs in seen for o in obs.values())


def test_the_same_seed_gives_the_same_run_and_unseeded_resets_follow_it():
    def actions(seed):
        rng = np.random.default_rng(seed)
        return lambda e: {a: rng.uniform(-1, 1, 2) for a in e.agents}

    env, other = FleetEnv(**SMALL), FleetEnv(**SMALL)
    first, _ = run(env, seed=7, policy=actions(0))
    again, _ = run(other, seed=7, policy=actions(0))
    assert all(np.array_equal(x[a], y[a]) for x, y in zip(first, again, strict=True) for a in x)
    next_a, _ = env.reset()  # the next seed is drawn from the last one given
    next_b, _ = other.reset()
    assert all(np.array_equal(next_a[a], next_b[a]) for a in next_a)
    assert env.model.seed == other.model.seed != 7
    different, _ = env.reset(seed=8)
    assert any(not np.array_equal(different[a], first[0][a]) for a in different)


def test_bad_actions_and_calls_are_refused_clearly():
    env = FleetEnv(n_robots=2, duration=1)
    with pytest.raises(RuntimeError, match="reset"):
        env.step({})
    env.reset(seed=1)
    with pytest.raises(ValueError, match=r"action of robot_1: \[nan, 0.0\] is not finite"):
        env.step({"robot_1": np.array([np.nan, 0.0], dtype=np.float32)})
    with pytest.raises(ValueError, match="robot_2: .*inf.* is not finite"):
        env.step({"robot_2": [0.0, np.inf]})
    with pytest.raises(ValueError, match=r"shape \(3,\)"):
        env.step({"robot_1": [0.0, 0.0, 0.0]})
    with pytest.raises(ValueError, match="'robot_9': not a live agent"):
        env.step({"robot_9": [0.0, 0.0]})
    assert env.model.steps == 0  # nothing ran
    while env.agents:
        env.step({})  # a missing action is the zero action
    with pytest.raises(RuntimeError, match="reset"):
        env.step({})
    with pytest.raises(ValueError, match="render_mode"):
        FleetEnv(render_mode="human")
    with pytest.raises(ValueError, match="closed_loop"):
        FleetEnv(closed_loop=False)


def test_a_parameters_object_is_taken_and_run_in_the_closed_loop():
    env = FleetEnv(Parameters(n_robots=2, duration=1), n_robots_seen=0)
    obs, infos = env.reset(seed=1)
    assert env.parameters.closed_loop and env.possible_agents == ["robot_1", "robot_2"]
    assert obs["robot_1"].shape == (9 + 3 * 4,) and infos["robot_1"] == {"state": "s1"}


def test_pettingzoo_is_optional(monkeypatch):
    monkeypatch.setitem(sys.modules, "pettingzoo", None)  # as if it were not installed
    monkeypatch.delitem(sys.modules, "learning.env")
    with pytest.raises(ImportError, match=r"pip install 'upside-down-fleet\[learning\]'"):
        importlib.import_module("learning.env")
    for path in sorted((ROOT / "model").glob("*.py")):  # no other module of model/ imports it
        if path.name == "env.py":
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            assert not any(n.split(".")[0] in ("pettingzoo", "gymnasium") for n in names), path
    loaded = subprocess.run(
        [sys.executable, "-c", "import sys, model.fleet, control.controller, cli.main; "
         "print('pettingzoo' in sys.modules, 'gymnasium' in sys.modules)"],
        cwd=ROOT, capture_output=True, text=True, check=True).stdout.split()
    assert loaded == ["False", "False"]
