"""The shape of the code: packages import one way, Mesa's internals are touched in one module, the
kernels are recompiled when a rule changes, and the kernels' plain-Python form gives the same run."""

import ast
import json
import random
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from mesa import Agent, Model
from mesa.agentset import AgentSet

from model import mesa_adapter
from model.errors import MesaVersionError

ROOT = Path(__file__).resolve().parents[1]

#: agents <- model <- control <- batch, learning / analysis <- viz <- cli and app: what each may
#: import (the real fleet's control sits right above the simulated world, since a sweep may run
#: the closed loop; the app's parts in viz/ draw with analysis/)
LAYERS = {
    "agents": set(),
    "model": {"agents"},
    "control": {"model", "agents"},
    "learning": {"control", "model", "agents"},
    "batch": {"control", "model", "agents"},
    "analysis": {"model", "agents"},
    "viz": {"analysis", "model", "agents"},
    "cli": {"batch", "analysis", "control", "model", "agents"},
    "app": {"viz", "analysis", "control", "model", "agents"},
}


def project_imports(path: Path) -> set[str]:
    """The project's packages that ``path`` imports, at top level or inside a function."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.add(node.module.split(".")[0])
    return found & set(LAYERS)


def sources(unit: str) -> list[Path]:
    return [ROOT / "app.py"] if unit == "app" else sorted((ROOT / unit).rglob("*.py"))


@pytest.mark.parametrize("unit", sorted(LAYERS))
def test_packages_import_only_the_layers_below_them(unit):
    for path in sources(unit):
        wrong = project_imports(path) - LAYERS[unit] - {unit}
        assert not wrong, f"{path.relative_to(ROOT)} imports {sorted(wrong)}"


def test_the_import_check_sees_imports_inside_functions(tmp_path):
    planted = tmp_path / "robot.py"
    planted.write_text("def f():\n    from model.world import Area\n    import cli.main\n")
    assert project_imports(planted) == {"model", "cli"}


MESA_PRIVATE = ("_agent_to_index", "_index_to_agent", "._seed", "make_initial_grid_layout",
                "._agents", "_max_workers")


def test_mesa_internals_are_touched_only_by_the_adapter():
    for unit in LAYERS:
        for path in sources(unit):
            if path.name in ("mesa_adapter.py", "solara_adapter.py"):
                continue
            text = path.read_text(encoding="utf-8")
            used = [name for name in MESA_PRIVATE if name in text]
            assert not used, f"{path.relative_to(ROOT)} uses {used}"


@pytest.mark.parametrize("version", ["3.6.0", "4.0.0a0", "3.4.2", "dev"])
def test_another_mesa_release_is_refused_in_one_line(version):
    with pytest.raises(MesaVersionError) as err:
        mesa_adapter.check_version(version)
    assert f"Mesa {version} is installed" in str(err.value) and "\n" not in str(err.value)
    mesa_adapter.check_version("3.5.1")  # the release it was written for


def test_the_command_line_reports_another_mesa_release_in_one_line():
    code = ("import sys, mesa; mesa.__version__ = '3.6.0'; from cli.main import main; "
            "sys.exit(main(['run', '--duration', '1']))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 2 and out.stdout == ""
    assert len(out.stderr.strip().splitlines()) == 1
    assert out.stderr.startswith("fleet: error: Mesa 3.6.0 is installed")


class Caller(Agent):
    def call(self, calls):
        calls.append(self)


@pytest.mark.parametrize("n", [1, 2, 5, 34, 100])
def test_the_adapters_order_is_the_order_shuffle_do_calls_the_agents(n):
    model = Model(rng=3)
    agents = [Caller(model) for _ in range(n)]
    for seed in range(4):
        calls = []
        AgentSet(agents, random=random.Random(seed)).shuffle_do("call", calls)
        order = mesa_adapter.shuffle_do_order(random.Random(seed), n)
        assert calls == [agents[i] for i in order]


PROBE = """
import hashlib, json, sys
from model import kernels
from model.fleet import FleetModel
runs = {}
for perception in ("vectorised", "reference"):
    m = FleetModel(rng=5, n_robots=16, duration=20, perception=perception)
    m.run()
    runs[perception] = hashlib.sha256(m.space.agent_positions.tobytes()).hexdigest()
hits = sum(kernels.move.stats.cache_hits.values()) if hasattr(kernels.move, "stats") else None
print(json.dumps({**runs, "cache": kernels._CACHE, "hits": hits}))
"""


def probe(tree: Path, env=None) -> dict:
    out = subprocess.run([sys.executable, "-c", PROBE], cwd=tree, capture_output=True, text=True,
                         timeout=600, env=env)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


@pytest.fixture
def tree(tmp_path):
    """A copy of the simulator's packages, to edit."""
    for name in ("agents", "model"):
        shutil.copytree(ROOT / name, tmp_path / name,
                        ignore=shutil.ignore_patterns("__pycache__"))
    return tmp_path


def test_editing_a_rule_recompiles_the_kernels(tree):
    before = probe(tree)
    assert before["vectorised"] == before["reference"]
    assert probe(tree)["hits"] > 0  # the second process uses the cache
    forces = tree / "agents" / "forces.py"
    text = forces.read_text()
    planted = text.replace("weight = 1.0 / (d * d)  # f(d, r) / d", "weight = 1.0 / (d * d * d)")
    assert planted != text
    forces.write_text(planted)  # Eq. 1 with 1/d^2: numba's own cache would not notice
    after = probe(tree)
    assert after["cache"] != before["cache"] and after["hits"] == 0
    assert after["vectorised"] == after["reference"] != before["vectorised"]


def test_the_kernels_plain_python_form_gives_the_same_run(tree):
    compiled = probe(tree)
    plain = probe(tree, env={**__import__("os").environ, "NUMBA_DISABLE_JIT": "1"})
    assert plain["hits"] is None  # nothing was compiled
    assert plain["vectorised"] == compiled["vectorised"] == plain["reference"]
