"""Actuation noise (``motion_noise``, beyond the paper; agents/forces.py): the normal numbers, the
heading error's process, the turn, a head-on stall that only noise undoes, both paths the same run
with noise on, common random numbers, and noise 0 drawing nothing."""

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from agents import forces
from agents.forces import Motion, heading_error, motion, standard_normal, turned
from agents.state import State
from model.fleet import FleetModel
from model.parameters import Parameters
from model.rules import noise_constants

FLEET = [str(Path(sys.executable).parent / "fleet")]
QUIET = dict(arrival_mean=1e6, arrival_sd=0.0)


# -- the numbers --------------------------------------------------------------------------------------
def test_the_normal_numbers_are_standard_normal_and_independent_across_steps_and_rows():
    z = np.array([[standard_normal(12345, step, row) for row in range(40)] for step in range(500)])
    n = z.size
    assert abs(z.mean()) < 4 / math.sqrt(n)
    assert abs(z.std() - 1.0) < 0.03
    assert abs((np.abs(z) > 1.96).mean() - 0.05) < 0.01  # (the tails of a normal)
    for a, b in ((z[1:], z[:-1]), (z[:, 1:], z[:, :-1])):  # the next step, the next row
        assert abs(np.corrcoef(a.ravel(), b.ravel())[0, 1]) < 4 / math.sqrt(a.size)
    other = np.array([[standard_normal(54321, step, row) for row in range(40)] for step in range(500)])
    assert abs(np.corrcoef(z.ravel(), other.ravel())[0, 1]) < 4 / math.sqrt(n)  # another run's key
    assert standard_normal(12345, 7, 3) == z[7, 3]  # (a function of key, step and row alone)


def test_the_heading_error_is_the_exact_ornstein_uhlenbeck_step():
    p = Parameters(motion_noise=0.2, motion_noise_time=0.5)
    a, b, key = noise_constants(p, 0.05, seed=3)
    assert a == math.exp(-0.05 / 0.5) and b == 0.2 * math.sqrt(1 - a * a)
    assert key == int(key) and 0 <= key < 2 ** 32
    k = Motion(0.0, 0.0, 0.0, 0.1, 0.05, 0.0, a, b, key)
    assert heading_error(0.3, 11, 2, k) == a * 0.3 + b * standard_normal(int(key), 11, 2)
    white = Motion(0.0, 0.0, 0.0, 0.1, 0.05, 0.0, *noise_constants(
        Parameters(motion_noise=0.2, motion_noise_time=0.0), 0.05, seed=3))
    assert heading_error(0.3, 11, 2, white) == 0.2 * standard_normal(int(key), 11, 2)  # (a = 0)


@pytest.mark.parametrize("sps", [10, 40])
def test_the_heading_error_has_sigma_and_tau_at_any_step_rate(sps):
    """Its spread is sigma and its correlation after 1 s is exp(-1 / tau), at 10 or 40 steps/s."""
    sigma, tau, dt = 0.3, 0.5, 1.0 / sps
    k = Motion(0.0, 0.0, 0.0, 0.1, dt, 0.0, *noise_constants(
        Parameters(motion_noise=sigma, motion_noise_time=tau), dt, seed=1))
    e = np.zeros((4000, 30))
    for step in range(1, 4000):
        e[step] = [heading_error(e[step - 1, row], step, row, k) for row in range(30)]
    e = e[400:]  # (from rest: stationary after a few tau)
    assert abs(e.std() - sigma) < 0.03
    lag = sps  # one second
    corr = np.corrcoef(e[lag:].ravel(), e[:-lag].ravel())[0, 1]
    assert abs(corr - math.exp(-1.0 / tau)) < 0.05


def test_without_noise_nothing_is_drawn(monkeypatch):
    monkeypatch.setattr(forces, "standard_normal", lambda *a: pytest.fail("a number was drawn"))
    assert noise_constants(Parameters(motion_noise=0.0), 0.05, seed=1) == (0.0, 0.0, 0.0)
    assert noise_constants(Parameters(motion_noise=0.1), 0.05, seed=None) == (0.0, 0.0, 0.0)
    k = Motion(0.0, 0.0, 0.0, 0.1, 0.05, 0.0)
    assert forces.heading_error(0.0, 5, 1, k) == 0.0
    m = FleetModel(rng=1, n_robots=8, duration=20, perception="reference", motion_noise=0.0,
                   **QUIET)
    m.run()  # (the reference path calls the Python functions: none draws)
    assert not m.heading.any()


def test_turned_turns_by_the_angle_and_keeps_the_length():
    assert turned(1.0, 0.0, math.pi / 2) == pytest.approx((0.0, 1.0), abs=1e-15)
    assert turned(0.0, 2.0, math.pi / 2) == pytest.approx((-2.0, 0.0), abs=1e-15)
    x, y = turned(0.06, 0.08, 0.3)
    assert math.hypot(x, y) == pytest.approx(0.1, rel=1e-15)
    assert math.atan2(y, x) == pytest.approx(math.atan2(0.08, 0.06) + 0.3, rel=1e-14)


def test_motion_turns_the_command_before_contact():
    """A robot pulled straight at a robot it touches achieves nothing (its displacement projected
    to zero); turned by 0.3 rad it slides along the other's rim, at v_c sin(0.3) per second."""
    k = Motion(k_a=100.0, c_ua=10.0, c_ic=10.0, v_c=0.1, dt=0.05, footprint=0.1)
    limits = np.empty((1, 3))
    # the other robot straight ahead (+x) at exactly a diameter: the limit u . (1, 0) <= 0
    limits[0] = (1.0, 0.0, -forces.CONTACT_SLACK * 0.1)
    goals = (2.0, 0.5, 0.0, 0.0)  # U far along +x
    stalled = motion(State.UNLOAD, 0.5, 0.5, 0.0, 0.0, (), 0.1, 0.0, goals, k, (), limits, 1, 0.0)
    assert stalled == (0.0, 0.0, 0.1)  # commanded v_c, achieved nothing
    vx, vy, commanded = motion(State.UNLOAD, 0.5, 0.5, 0.0, 0.0, (), 0.1, 0.0, goals, k, (),
                               limits, 1, 0.3)
    assert commanded == 0.1 and vx == pytest.approx(0.0, abs=1e-9)
    assert vy == pytest.approx(0.1 * math.sin(0.3), rel=1e-9)


# -- in a run -------------------------------------------------------------------------------------------
def head_on(noise: float, **options) -> FleetModel:
    """An s3 robot carrying an item at x = 0.5 on the line to U (1.25, 0.85), touching a failed
    robot at x = 0.6 that stays where it is; every force along that line; 30 s."""
    m = FleetModel(rng=2, n_robots=2, contact="rigid", duration=30, motion_noise=noise,
                   failure_rate=1e-9, **QUIET, **options)
    y = m.world.U[1]
    m.place_robots([(0.5, y), (0.6, y)])
    m.failure_times.fails_at[1] = 0.0  # (fails at the first step)
    carrier, item = m.fleet[0], m.add_item(0.5, y)
    carrier.engage(item, item.x)
    carrier.grasp()
    assert carrier.state is State.UNLOAD and item.carrier is carrier
    return m


def test_a_head_on_stall_lasts_for_good_without_noise_and_parts_with_it():
    still = head_on(0.0)
    still.run()
    carrier = still.fleet[0]
    assert still.fleet[1].state is State.FAILED
    assert carrier.state is State.UNLOAD and carrier.y == still.world.U[1]  # never off the line
    assert abs(carrier.x - 0.5) < 1e-6 and still.items_collected == 0  # (where it was)
    noisy = head_on(0.2)
    noisy.run()
    assert noisy.fleet[0].state is not State.UNLOAD and noisy.items_collected == 1  # around it


@pytest.mark.parametrize("n_robots", [16, 30, 34])
@pytest.mark.parametrize("rule", [True, False])
def test_both_paths_give_the_same_run_with_noise(n_robots, rule):
    runs = []
    for perception in ("vectorised", "reference"):
        m = FleetModel(rng=n_robots, n_robots=n_robots, corridor_rule=rule, duration=40,
                       motion_noise=0.3, perception=perception)
        runs.append((m.run(), m.space.agent_positions.copy(), m.heading.copy()))
    (s1, p1, h1), (s2, p2, h2) = runs
    assert s1 == s2 and np.array_equal(p1, p2) and np.array_equal(h1, h2)
    assert h1.any()


def test_the_same_seed_at_twice_the_noise_draws_the_same_numbers_twice_as_large():
    """Common random numbers: after one step every robot that moved has twice the heading error."""
    errors = []
    for sigma in (0.1, 0.2):
        m = FleetModel(rng=4, n_robots=16, motion_noise=sigma, **QUIET)
        m.step()
        errors.append(m.heading.copy())
    assert errors[0].any() and np.array_equal(errors[1], 2 * errors[0])


def test_a_seed_fixes_a_noisy_run_and_another_seed_changes_it():
    def run(seed):
        m = FleetModel(rng=seed, n_robots=16, duration=30, motion_noise=0.2)
        m.run()
        return m.space.agent_positions.copy()

    assert np.array_equal(run(5), run(5)) and not np.array_equal(run(5), run(6))


def test_noise_changes_the_run_only_through_the_heading():
    """Noise on, the robots move differently; the belt's items arrive at the same times (their
    stream is not touched)."""
    plain = FleetModel(rng=3, n_robots=16, duration=60)
    noisy = FleetModel(rng=3, n_robots=16, duration=60, motion_noise=0.2)
    a, b = plain.run(), noisy.run()
    assert a["items_total"] == b["items_total"]
    assert not np.array_equal(plain.space.agent_positions[:16], noisy.space.agent_positions[:16])


@pytest.mark.slow  # (a subprocess)
def test_a_noisy_run_is_the_same_in_a_fresh_process():
    code = ("import json; from model.fleet import FleetModel; "
            "m = FleetModel(rng=9, n_robots=20, duration=30, motion_noise=0.25); m.run(); "
            "print(json.dumps(m.space.agent_positions[:20].tolist()))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    m = FleetModel(rng=9, n_robots=20, duration=30, motion_noise=0.25)
    m.run()
    assert np.array(__import__("json").loads(out.stdout)).tolist() == m.space.agent_positions[:20].tolist()


@pytest.mark.slow  # (a subprocess each)
@pytest.mark.parametrize("option, value, says", [
    ("motion_noise", "-0.1", "motion_noise"), ("motion_noise", "4", "motion_noise"),
    ("motion_noise", "nan", "motion_noise"), ("motion_noise", "abc", "motion_noise"),
    ("motion_noise_time", "-1", "motion_noise_time"), ("motion_noise_time", "inf", "motion_noise_time")])
def test_bad_noise_values_are_one_clear_line_and_exit_2(option, value, says):
    res = subprocess.run([*FLEET, "run", "--duration", "1", "--set", f"{option}={value}"],
                         capture_output=True, text=True)
    assert res.returncode == 2, res.stderr
    assert says in res.stderr and "Traceback" not in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1, res.stderr


def test_the_closed_loop_turns_the_controller_s_commands_and_a_seed_fixes_it():
    from control.loop import ClosedLoopModel

    def run(sigma):
        m = ClosedLoopModel(rng=7, n_robots=12, duration=20, motion_noise=sigma)
        m.run()
        return m.space.agent_positions[:12].copy(), m.heading.copy(), m.controller.motion

    plain, _, _ = run(0.0)
    noisy, heading, controller_motion = run(0.3)
    again, _, _ = run(0.3)
    assert heading.any() and controller_motion.noise_kick == 0.0  # (the world errs, not it)
    assert np.array_equal(noisy, again) and not np.array_equal(noisy, plain)


# -- stepping aside (stall_escape, an extension of the paper's controller) --------------------------
def test_a_robot_steps_aside_once_stalled_for_stall_escape_seconds():
    k = Motion(0.0, 0.0, 0.0, 0.1, 0.05, 0.0, escape_steps=40.0)  # (2 s at 20 steps/s)
    assert not forces.steps_aside(39, k) and forces.steps_aside(40, k) and forces.steps_aside(41, k)
    assert not forces.steps_aside(10 ** 6, Motion(0.0, 0.0, 0.0, 0.1, 0.05, 0.0))  # (0: never)
    m = FleetModel(rng=1, n_robots=2, stall_escape=2.0, steps_per_second=10)
    assert m.motion.escape_steps == 20.0


def test_stepping_aside_turns_the_command_to_the_right():
    k = Motion(k_a=100.0, c_ua=10.0, c_ic=10.0, v_c=0.1, dt=0.05, footprint=0.0)
    goals = (2.0, 0.5, 0.0, 0.0)  # U along +x: the command is (v_c, 0)
    assert motion(State.UNLOAD, 0.5, 0.5, 0.0, 0.0, (), 0.1, 0.0, goals, k, (), np.empty((0, 3)), 0,
                  0.0, False) == (0.1, 0.0, 0.1)
    assert motion(State.UNLOAD, 0.5, 0.5, 0.0, 0.0, (), 0.1, 0.0, goals, k, (), np.empty((0, 3)), 0,
                  0.0, True) == (0.0, -0.1, 0.1)  # (to its right: -y)


def test_a_head_on_stall_parts_when_the_robot_steps_aside():
    m, m2 = head_on(0.0), head_on(0.0, stall_escape=2.0)
    m.run()
    m2.run()
    assert m.items_collected == 0 and m2.items_collected == 1


@pytest.mark.parametrize("n_robots", [32])
def test_both_paths_give_the_same_run_when_robots_step_aside(n_robots):
    runs = []
    for perception in ("vectorised", "reference"):
        m = FleetModel(rng=1, n_robots=n_robots, duration=120, stall_escape=2.0,
                       perception=perception)
        runs.append((m.run(), m.space.agent_positions.copy()))
    assert runs[0][0] == runs[1][0] and np.array_equal(runs[0][1], runs[1][1])
    never = FleetModel(rng=1, n_robots=n_robots, duration=120)
    never.run()
    assert not np.array_equal(never.space.agent_positions, runs[0][1])  # (some robot stepped aside)


def test_stall_escape_is_refused_in_the_closed_loop():
    from model.parameters import ParameterError

    with pytest.raises(ParameterError, match="stall_escape"):
        Parameters(closed_loop=True, stall_escape=2.0)
