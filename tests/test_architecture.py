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


# -- between files: the project's modules import one way too -----------------------------------------
def module_name(path: Path, root: Path = ROOT) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def module_imports(path: Path, modules: set[str]) -> set[str]:
    """The project's modules that ``path`` imports (``from model import world`` is model.world,
    ``from model.world import Area`` model.world), at top level or inside a function."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [f"{node.module}.{alias.name}" for alias in node.names] + [node.module]
            names = [n for n in names[:-1] if n in modules] or names[-1:]
        else:
            continue
        found |= {n for n in names if n in modules}
    return found


def import_graph(root: Path = ROOT) -> dict[str, set[str]]:
    paths = [path for unit in LAYERS for path in (
        [root / "app.py"] if unit == "app" else sorted((root / unit).rglob("*.py")))
        if path.exists()]
    modules = {module_name(path, root): path for path in paths}
    return {name: module_imports(path, set(modules)) - {name} for name, path in modules.items()}


def a_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of the graph (its modules in order, the first again at the end), or None."""
    done, path = set(), []

    def visit(name: str) -> list[str] | None:
        if name in path:
            return path[path.index(name):] + [name]
        if name in done:
            return None
        path.append(name)
        for other in sorted(graph.get(name, ())):
            cycle = visit(other)
            if cycle:
                return cycle
        path.pop()
        done.add(name)
        return None

    for name in sorted(graph):
        cycle = visit(name)
        if cycle:
            return cycle
    return None


def test_no_two_files_import_each_other_even_through_others():
    graph = import_graph()
    assert {"model.fleet", "control.loop", "cli.main"} <= set(graph)  # (it sees the files)
    assert "model.kernels" in graph["model.fleet"]
    cycle = a_cycle(graph)
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


def test_the_cycle_check_finds_a_planted_cycle(tmp_path):
    for name in LAYERS:
        if name != "app":
            (tmp_path / name).mkdir()
    (tmp_path / "cli" / "commands.py").write_text("def f():\n    from cli.control import g\n")
    (tmp_path / "cli" / "control.py").write_text("from cli import helpers\n")
    (tmp_path / "cli" / "helpers.py").write_text("import cli.commands\n")
    (tmp_path / "model" / "fleet.py").write_text("from model import helpers\n")  # no such module
    graph = import_graph(tmp_path)
    assert graph["model.fleet"] == set()
    assert a_cycle(graph) == ["cli.commands", "cli.control", "cli.helpers", "cli.commands"]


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
from model import compiling, kernels
from model.fleet import FleetModel
runs = {}
for perception in ("vectorised", "reference"):
    m = FleetModel(rng=5, n_robots=16, duration=20, perception=perception)
    m.run()
    runs[perception] = hashlib.sha256(m.space.agent_positions.tobytes()).hexdigest()
hits = sum(kernels.move.stats.cache_hits.values()) if hasattr(kernels.move, "stats") else None
print(json.dumps({**runs, "cache": compiling.CACHE, "hits": hits}))
"""


def probe(tree: Path, env=None) -> dict:
    out = subprocess.run([sys.executable, "-c", PROBE], cwd=tree, capture_output=True, text=True,
                         timeout=600, env=env)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


@pytest.fixture(scope="module")
def tree(tmp_path_factory):
    """A copy of the simulator's packages, to edit, with no compiled kernels at first. One for
    the tests below: each compiling of the kernels takes half a minute, and the test that edits a
    rule compiles the kernels of the edited tree, which the plain-Python test then reads from the
    cache (its checks hold for any rule)."""
    path = tmp_path_factory.mktemp("tree")
    for name in ("agents", "model"):
        shutil.copytree(ROOT / name, path / name, ignore=shutil.ignore_patterns("__pycache__"))
    return path


@pytest.mark.slow  # (it compiles the kernels)
def test_editing_a_rule_recompiles_the_kernels(tree):
    # before the edit: the tree's code is this checkout's, whose kernels the suite has compiled
    # already (the same sources, so the same folder name; one compile less for the test)
    before = probe(ROOT)
    if not before["hits"]:  # (run alone on a clean clone: this process compiled them)
        before = probe(ROOT)
    assert before["vectorised"] == before["reference"]
    assert before["hits"] > 0  # a process after the first uses the cache
    forces = tree / "agents" / "forces.py"
    text = forces.read_text()
    planted = text.replace("weight = 1.0 / (d * d)  # f(d, r) / d", "weight = 1.0 / (d * d * d)")
    assert planted != text
    forces.write_text(planted)  # Eq. 1 with 1/d^2: numba's own cache would not notice
    after = probe(tree)
    assert Path(after["cache"]).name != Path(before["cache"]).name and after["hits"] == 0
    assert after["vectorised"] == after["reference"] != before["vectorised"]


@pytest.mark.slow  # (it compiles the kernels)
def test_the_kernels_plain_python_form_gives_the_same_run(tree):
    compiled = probe(tree)
    plain = probe(tree, env={**__import__("os").environ, "NUMBA_DISABLE_JIT": "1"})
    assert plain["hits"] is None  # nothing was compiled
    assert plain["vectorised"] == compiled["vectorised"] == plain["reference"]


# -- the state machine once ---------------------------------------------------------------------------
#: where a robot's state or an item's engagement count may be set outside agents/machine.py: the
#: constructors that give them their first value
FIRST_VALUES = {"__init__", "_start"}


def machine_writes(path: Path) -> list[str]:
    """Where ``path`` changes a robot's ``state`` or an item's ``n_engaged`` or calls the
    machine's private ``_go``, outside a constructor (``FIRST_VALUES``)."""
    found = []

    def walk(node, function: str | None) -> None:
        for child in ast.iter_child_nodes(node):
            name = child.name if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)) else function
            targets = (child.targets if isinstance(child, ast.Assign) else
                       [child.target] if isinstance(child, (ast.AugAssign, ast.AnnAssign)) else [])
            for target in targets:
                for part in (target.elts if isinstance(target, (ast.Tuple, ast.List)) else [target]):
                    if isinstance(part, ast.Attribute) and part.attr in ("state", "n_engaged") \
                            and name not in FIRST_VALUES:
                        found.append(f"{path.name}:{child.lineno} sets .{part.attr}")
            if isinstance(child, ast.Call) and isinstance(child.func, ast.Attribute) and \
                    child.func.attr == "_go":
                found.append(f"{path.name}:{child.lineno} calls ._go")
            walk(child, name)

    walk(ast.parse(path.read_text(encoding="utf-8")), None)
    return found


def test_only_the_state_machine_changes_a_robots_state_or_an_items_engagement():
    for unit in LAYERS:
        for path in sources(unit):
            if path.relative_to(ROOT).as_posix() != "agents/machine.py":
                assert not machine_writes(path), machine_writes(path)


def test_the_state_machine_check_finds_a_planted_write(tmp_path):
    planted = tmp_path / "loop.py"
    planted.write_text("class A:\n    def __init__(self):\n        self.state = 1\n"
                       "    def follow(self, robot, item):\n        robot._go(2)\n"
                       "        item.n_engaged -= 1\n        robot.state, x = 3, 4\n")
    assert machine_writes(planted) == ["loop.py:5 calls ._go", "loop.py:6 sets .n_engaged",
                                       "loop.py:7 sets .state"]
