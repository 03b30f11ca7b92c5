"""``fleet run`` end to end, in a subprocess, as a user runs it."""

import json
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

FLEET = str(Path(sys.executable).parent / "fleet")
KEYS = {"n_robots", "seed", "duration_s", "steps", "items_total", "items_collected", "items_lost",
        "items_in_flight", "lost_ratio", "corridor_rule"}


def fleet(*args, cwd=None, env=None):
    return subprocess.run([FLEET, *args], capture_output=True, text=True, timeout=300, cwd=cwd,
                          env=env)


def test_run_json_summary():
    out = fleet("run", "--robots", "16", "--seed", "1", "--duration", "60", "--json")
    assert out.returncode == 0, out.stderr
    s = json.loads(out.stdout)
    assert KEYS <= set(s)
    assert (s["n_robots"], s["seed"], s["duration_s"], s["steps"]) == (16, 1, 60.0, 1200)
    assert s["corridor_rule"] is True
    assert s["items_total"] == s["items_collected"] + s["items_lost"] + s["items_in_flight"]
    assert s["parameters"]["n_robots"] == 16


def test_same_seed_gives_identical_json_in_separate_processes():
    args = ("run", "--robots", "12", "--seed", "7", "--duration", "90", "--json")
    a, b = fleet(*args), fleet(*args)
    c = fleet("run", "--robots", "12", "--seed", "8", "--duration", "90", "--json")
    assert a.returncode == b.returncode == c.returncode == 0
    assert a.stdout == b.stdout
    assert json.loads(a.stdout) != json.loads(c.stdout)


def test_scaled_world_from_the_command_line():
    out = fleet("run", "--robots", "48", "--set", "belts=3", "--seed", "2", "--duration", "60", "--json")
    assert out.returncode == 0, out.stderr
    s = json.loads(out.stdout)
    assert s["parameters"]["belts"] == 3 and s["items_total"] > 30  # three belts' arrivals
    bad = fleet("run", "--robots", "900", "--set", "belts=3", "--duration", "1")
    assert bad.returncode == 2 and "at most 381" in bad.stderr and "Traceback" not in bad.stderr


def test_human_summary_and_a_fresh_seed_is_reported():
    out = fleet("run", "--robots", "5", "--duration", "20", "--no-corridor-rule")
    assert out.returncode == 0, out.stderr
    assert "5 robots, corridor rule off, seed " in out.stdout
    assert "lost ratio" in out.stdout and "overlapping robot pairs" in out.stdout


def test_set_and_config_and_their_precedence(tmp_path):
    cfg = tmp_path / "p.toml"
    cfg.write_text("n_robots = 9\nbelt_speed = 0.08\nduration = 30\n")
    out = fleet("run", "--config", str(cfg), "--set", "belt_speed=0.07", "--seed", "2", "--json")
    assert out.returncode == 0, out.stderr
    p = json.loads(out.stdout)["parameters"]
    assert (p["n_robots"], p["belt_speed"], p["duration"]) == (9, 0.07, 30.0)
    table = tmp_path / "t.toml"
    table.write_text("[parameters]\nn_robots = 4\nduration = 10\n")
    out = fleet("run", "--config", str(table), "--robots", "6", "--seed", "2", "--json")
    assert json.loads(out.stdout)["n_robots"] == 6  # the dedicated flag beats the file


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_trace_file(tmp_path, suffix):
    path = tmp_path / f"trace{suffix}"
    out = fleet("run", "--robots", "4", "--seed", "3", "--duration", "30",
                "--set", "arrival_mean=1", "--trace", str(path))
    assert out.returncode == 0, out.stderr
    df = pd.read_csv(path) if suffix == ".csv" else pd.read_parquet(path)
    assert list(df.columns) == ["step", "time_s", "agent_id", "kind", "state", "x", "y"]
    assert df["step"].max() == 600 and df["step"].min() == 0
    robots = df[df["kind"] == "robot"]
    assert robots.groupby("step").size().eq(4).all()  # every step, every robot
    assert set(robots["state"]) <= {"s1", "s2", "s3", "s4"}
    assert (df["kind"] == "item").any()
    assert (df["time_s"] == df["step"] / 20).all()
    assert list(tmp_path.iterdir()) == [path]  # no temporary file left behind


def test_trace_is_deterministic(tmp_path):
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    for p in (a, b):
        assert fleet("run", "--robots", "6", "--seed", "4", "--duration", "20",
                     "--trace", str(p)).returncode == 0
    assert a.read_bytes() == b.read_bytes()


@pytest.mark.parametrize("args, message", [
    (["run", "--robots", "0"], "n_robots = 0: must be >= 1"),
    (["run", "--robots", "x"], "invalid int value: 'x'"),
    (["run", "--robots", "400"], "cannot fit without overlap"),
    (["run", "--seed", "-1"], "--seed -1: must be an integer >= 0"),
    (["run", "--duration", "nan"], "must be a finite number"),
    (["run", "--duration", "-5"], "duration = -5.0: must be > 0 s"),
    (["run", "--set", "n_robot=3"], "did you mean 'n_robots'"),
    (["run", "--set", "belt_speed"], "expected NAME=VALUE"),
    (["run", "--set", "belt_speed=fast"], "belt_speed = 'fast': must be a number"),
    (["run", "--set", "corridor_rule=maybe"], "must be true or false"),
    (["run", "--config", "/nonexistent/p.toml"], "not found"),
    (["run", "--trace", "out.txt"], "must end in .parquet or .csv"),
    (["run", "--trace", "/nonexistent/dir/t.csv"], "does not exist"),
    (["run", "--duration", "1e308"], "duration = 1e+308: must be between 1e-09 and 1e+09 s"),
    (["run", "--duration", "1e8", "--set", "steps_per_second=100"], "more than 1,000,000,000 steps"),
    (["run", "--set", "L=1e-300"], "L = 1e-300: must be between 1e-09 and 1e+09"),
    (["run", "--set", "footprint_diameter=1e-300"], "must be between 1e-09 and 1e+09"),
    (["run", "--set", "steps_per_second=100000"], "must be >= 1 and <= 10000"),
    (["run", "--set", "arrival_sd=1e-12"], "must be between 1e-09 and 1e+09 s (or 0)"),
    (["run", "--robots", "16", "--set", "n_robots=20"],
     "--robots 16 and --set n_robots=20 both set n_robots: give it once"),
    (["run", "--duration", "5", "--set", "duration=6"], "--duration 5.0 and --set duration=6"),
    (["run", "--no-corridor-rule", "--set", "corridor_rule=true"],
     "--no-corridor-rule and --set corridor_rule=True both set corridor_rule"),
    (["run", "--set", "n_robots=16", "--set", "n_robots=20"],
     "--set n_robots given twice (16 and 20): give it once"),
    (["sweep", "--robots", "4,8", "--set", "n_robots=20"],
     "--robots 4,8 and --set n_robots=20 both set n_robots"),
    (["sweep", "--rule", "on", "--set", "corridor_rule=false"],
     "--rule on and --set corridor_rule=False both set corridor_rule"),
    (["run", "--set", "contact=soft"], "contact = 'soft': must be one of 'none', 'rigid'"),
    (["run", "--set", "layout=left"], "layout = 'left': must be one of 'upper_unload', 'lower_unload'"),
    (["run", "--set", "edge_walls=all"], "edge_walls = 'all': must be one of 'area', 'region'"),
    (["run", "--set", "arrival_floor=redraw"],
     "arrival_floor = 'redraw': must be one of 'truncate', 'clip'"),
    (["run", "--set", "cover_factor=0"], "cover_factor = 0.0: must be > 0 and <= 10"),
    (["run", "--set", "cover_factor=11"], "cover_factor = 11.0: must be > 0 and <= 10"),
    (["run", "--set", "layout=lower_unload", "--set", "corridor_opening=0.7"],
     "corridor_opening = 0.7: must be at most the corridor's length k1 - k3 = 0.6"),
    (["run", "--set", "layout=lower_unload", "--set", "k3=2.5"],
     "k3 = 2.5: in layout 'lower_unload' the unload area's side must be shorter"),
    (["reproduce", "--set", "n_robots=3"], "fleet reproduce sweeps n_robots as the paper does"),
    (["reproduce", "--set", "corridor_rule=true"], "fleet reproduce sweeps corridor_rule"),
    (["reproduce", "--set", "motion_noise=-1"], "motion_noise = -1.0: must be >= 0"),
    (["reproduce", "--set", "motion_nose=0"], "did you mean 'motion_noise'"),
    (["run", "--bogus"], "unrecognized arguments: --bogus"),
    (["walk"], "invalid choice: 'walk'"),
    ([], "the following arguments are required"),
])
def test_bad_input_is_one_line_exit_2_no_traceback(args, message):
    out = fleet(*args)
    assert out.returncode == 2
    assert "Traceback" not in out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1, out.stderr
    assert message in lines[0]
    assert out.stdout == ""


@pytest.mark.parametrize("content, message", [
    ("n_robots = \n", "not valid TOML"),
    ("robots = 3\n", "unknown parameter 'robots'; did you mean 'n_robots'"),
    ("n_robots = 2.5\n", "must be a whole number"),
    ("n_robots = [4, 8]\n", "must be a single value"),
    ("[parameters]\nn_robots = 4\n[other]\nx = 1\n", "unexpected key 'other'"),
])
def test_bad_config_files(tmp_path, content, message):
    cfg = tmp_path / "bad.toml"
    cfg.write_text(content)
    out = fleet("run", "--config", str(cfg))
    assert out.returncode == 2 and "Traceback" not in out.stderr
    assert message in out.stderr and len(out.stderr.strip().splitlines()) == 1


def test_params_lists_every_parameter():
    from model.parameters import Parameters

    out = fleet("params")
    assert out.returncode == 0
    for name in Parameters.names():
        assert name in out.stdout


def test_app_refuses_a_port_in_use_with_one_line():
    import socket

    with socket.create_server(("127.0.0.1", 0)) as busy:
        port = busy.getsockname()[1]
        out = fleet("app", "--port", str(port))
    assert out.returncode == 2 and "cannot listen there" in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1 and "Traceback" not in out.stderr
    out = fleet("app", "--port", "70000")
    assert out.returncode == 2 and "must be between 1 and 65535" in out.stderr


def test_app_refuses_a_status_file_it_cannot_write_with_one_line(tmp_path):
    out = fleet("app", "--status", str(tmp_path / "missing" / "status.json"))
    assert out.returncode == 2 and "--status" in out.stderr and "not a writable folder" in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1 and "Traceback" not in out.stderr
    out = fleet("app", "--status", str(tmp_path))
    assert out.returncode == 2 and "is a folder; give a file name in it" in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1 and "Traceback" not in out.stderr


def test_run_in_the_closed_loop_says_what_the_camera_cost():
    """``fleet run --set closed_loop=true`` prints the closed loop's counts, and a camera setting
    without the closed loop is one clear line and status 2."""
    res = fleet("run", "--robots", "8", "--duration", "20", "--seed", "2", "--set", "closed_loop=true",
                "--set", "camera_noise=0.01", "--json")
    assert res.returncode == 0, res.stderr
    s = json.loads(res.stdout)
    assert s["closed_loop"] is True and s["grip_misses"] >= 0 and s["tracks_lost"] == 0
    text = fleet("run", "--robots", "8", "--duration", "20", "--seed", "2", "--set",
                 "closed_loop=true")
    assert "closed loop: grips missed 0, robots lost from view 0" in text.stdout
    bad = fleet("run", "--set", "camera_latency=3")
    assert bad.returncode == 2 and "Traceback" not in bad.stderr
    assert bad.stderr.strip().splitlines() == [
        "fleet: error: camera_latency = 3: the camera only exists in the closed loop; set "
        "closed_loop = true"]
