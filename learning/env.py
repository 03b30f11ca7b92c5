"""FleetEnv: a PettingZoo ``ParallelEnv`` over the closed loop, for learning.

Every robot is an agent (``robot_<unique_id>``) and every step of the env is one step of a
``ClosedLoopModel`` (``control/loop.py``): the camera's frame goes to the ``FleetController``,
which commands each robot's velocity; each agent's action *corrects* that command. The all-zero
action follows the controller exactly, so the default action is the controller's and a run of
zero actions is the closed-loop run (with an ideal camera ``fleet run``'s), bit for bit.

* **action** (per agent): ``Box(-1, 1, (2,), float32)``, a correction (ax, ay) to the
  controller's velocity in units of v_c (``v_max``): the robot is sent ``v + a * v_c``, where v
  is the controller's command of the same step, and the model keeps that to at most v_c
  (``model.actions``). Actions outside [-1, 1] are clipped; a non-finite one raises
  ``ValueError``; an agent left out of the actions gets the zero action.
* **observation** (per agent): ``Box(float32)`` of ``9 + 3 * (n_items + n_robots)`` numbers (see
  ``FleetEnv.observation_layout``): its position in its belt's world scaled to [0, 1]; its state
  one-hot (s1, s2, s3, s4, failed); the controller's last command to it / v_c; the nearest
  ``n_items`` items on its belt and the nearest ``n_robots`` other robots, each as (dx, dy) / S
  (S = the larger side of one belt's world, ``L + k3`` or ``k1 + k2``) clipped to [-1, 1] and a
  1 (a 0 and zeros for a padded slot), nearest first.
* **reward**: the fleet's items collected minus items lost (dropped ones included) in the step,
  the same for every agent, so a run's rewards add up to collected - lost.
* **end**: no terminations; every agent is truncated at the model's end (``duration``).

The controller's command of a step is computed inside ``ClosedLoopModel.step``, so the env applies its
corrections from within the step: ``model.actions`` is ``_corrected``, which the model calls with
the step's Commands once the controller has answered and which returns the corrected velocities
of that same step. A robot with a zero correction is left out of them (it keeps the
controller's velocity untouched). ``docs/learning.md`` has the
rest.
"""

from __future__ import annotations

import math

import numpy as np

try:
    from gymnasium import spaces
    from pettingzoo import ParallelEnv
except ImportError as err:  # an optional extra: nothing else in the package needs it
    raise ImportError(
        f"learning.env needs PettingZoo and Gymnasium ({err.name or err} is missing): install the "
        "extra with `pip install 'upside-down-fleet[learning]'`") from err

from agents.state import State
from control.loop import ClosedLoopModel
from model import mesa_adapter
from model.parameters import Parameters

#: the states of the one-hot, in order (s1..s4, failed)
STATES = tuple(State)


class FleetEnv(ParallelEnv):
    """A PettingZoo ``ParallelEnv`` of one closed-loop fleet (module docstring).

    ``FleetEnv(n_robots=4, duration=60)``: keyword arguments are the fields of ``Parameters``
    (``parameters=`` takes a whole one); ``closed_loop`` is always on. ``n_items`` and
    ``n_robots_seen`` are how many items and other robots each observation lists.
    ``reset(seed=s)`` starts the run ``ClosedLoopModel(rng=s, ...)``; ``reset()``
    without a seed draws the next run's seed from the last seed given (or at random).
    """

    metadata = {"name": "upside_down_fleet_v0", "render_modes": []}

    def __init__(self, parameters: Parameters | None = None, *, n_items: int = 4,
                 n_robots_seen: int = 4, render_mode: str | None = None, **overrides):
        if render_mode is not None:
            raise ValueError(f"render_mode = {render_mode!r}: FleetEnv draws nothing; use None "
                             "(app.py and analysis/snapshot.py draw the world)")
        for name, k in (("n_items", n_items), ("n_robots_seen", n_robots_seen)):
            if isinstance(k, bool) or not isinstance(k, int) or k < 0:
                raise ValueError(f"{name} = {k!r}: must be a whole number >= 0")
        if overrides.get("closed_loop", True) is not True:
            raise ValueError("closed_loop = False: FleetEnv runs the closed loop (its actions "
                             "correct the controller's commands)")
        base = parameters if parameters is not None else Parameters()
        self.parameters = base.replace(**{**overrides, "closed_loop": True})
        self.render_mode = None
        self.n_items, self.n_robots_seen = n_items, n_robots_seen
        p = self.parameters
        self.v_c = p.v_max * p.L
        probe = ClosedLoopModel(self.parameters, rng=0)  # (the ids and sizes only)
        (x0, x1), (y0, y1) = probe.world.dimensions
        self._size = np.array([x1 - x0, y1 - y0])  # one belt's world: (L + k3, k1 + k2) L
        self._scale = float(self._size.max())  # relative positions are divided by this
        self._ids = [r.unique_id for r in probe.fleet]
        self.possible_agents = [f"robot_{i}" for i in self._ids]
        self._id_of = dict(zip(self.possible_agents, self._ids))
        self._row_of = {rid: row for row, rid in enumerate(self._ids)}  # (fixed: none leaves)
        self.agents: list[str] = []
        size = len(self.observation_layout())
        low, high = np.zeros(size, dtype=np.float32), np.ones(size, dtype=np.float32)
        low[7:9] = -1.0  # the command
        rel = np.arange(9, size)
        low[rel[(rel - 9) % 3 != 2]] = -1.0  # (dx, dy) of each item and robot slot
        self.observation_spaces = {a: spaces.Box(low, high, dtype=np.float32)
                                   for a in self.possible_agents}
        self.action_spaces = {a: spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
                              for a in self.possible_agents}
        self.model: ClosedLoopModel | None = None
        self._run_seeds = np.random.default_rng()
        self._corrections: dict = {}

    # -- spaces ---------------------------------------------------------------------------------------
    def observation_space(self, agent):
        return self.observation_spaces[agent]

    def action_space(self, agent):
        return self.action_spaces[agent]

    def observation_layout(self) -> list[str]:
        """The name of each number of an observation, in order."""
        names = ["x", "y"] + [f"state_{s.label}" for s in STATES] + ["command_vx", "command_vy"]
        for what, k in (("item", self.n_items), ("robot", self.n_robots_seen)):
            for j in range(k):
                names += [f"{what}{j}_dx", f"{what}{j}_dy", f"{what}{j}_present"]
        return names

    # -- the episode ----------------------------------------------------------------------------------
    def reset(self, seed: int | None = None, options: dict | None = None):
        """Start a new run: ``ClosedLoopModel(rng=seed, ...)``."""
        if seed is not None:
            self._run_seeds = np.random.default_rng(seed)
            run_seed = seed
        else:
            run_seed = int(self._run_seeds.integers(2**31))
        model = ClosedLoopModel(self.parameters, rng=run_seed)
        assert [r.unique_id for r in model.fleet] == self._ids
        model.actions = self._corrected  # (called inside each step with its Commands)
        self.model = model
        self._corrections = {}
        self.agents = list(self.possible_agents)
        return self._observe(), {a: self._info(a) for a in self.agents}

    def step(self, actions: dict):
        """Step the model once with each agent's correction; rewards, truncation at the end."""
        model = self.model
        if model is None or not self.agents:
            raise RuntimeError("FleetEnv.step: no episode is running; call reset() first")
        live = set(self.agents)
        corrections = {}
        for agent, action in actions.items():
            if agent not in live:
                raise ValueError(f"action for {agent!r}: not a live agent (agents: "
                                 f"{self.possible_agents[0]} ... {self.possible_agents[-1]})")
            a = np.asarray(action, dtype=float)
            if a.shape != (2,):
                raise ValueError(f"action of {agent}: shape {a.shape}; expected (2,), a "
                                 "correction (ax, ay) in units of v_c")
            if not np.isfinite(a).all():
                raise ValueError(f"action of {agent}: {a.tolist()} is not finite; a correction "
                                 "(ax, ay) in [-1, 1] (units of v_c) is expected")
            a = np.clip(a, -1.0, 1.0)
            if a.any():
                corrections[self._id_of[agent]] = (float(a[0]) * self.v_c, float(a[1]) * self.v_c)
        score = model.items_collected - model.items_lost
        self._corrections = corrections
        try:
            model.step()
        finally:
            self._corrections = {}
        reward = float(model.items_collected - model.items_lost - score)
        agents = self.agents
        observations = self._observe()
        rewards = dict.fromkeys(agents, reward)
        terminations = dict.fromkeys(agents, False)
        truncations = dict.fromkeys(agents, not model.running)
        infos = {a: self._info(a) for a in agents}
        if not model.running:
            self.agents = []
        return observations, rewards, terminations, truncations, infos

    def render(self):
        """Nothing to draw (``render_mode`` is None)."""
        return None

    def close(self):
        self.model = None
        self.agents = []

    # -- inside the step ------------------------------------------------------------------------------
    def _corrected(self, commands) -> dict | None:
        """``model.actions`` for this step: for each robot with a non-zero correction that the
        controller commands, its command plus the correction (the model keeps it to v_c)."""
        corrections = self._corrections
        if not corrections or commands is None:
            return None
        actions = {}
        for rid, (vx, vy) in zip(commands.ids, commands.velocity.tolist()):
            c = corrections.get(rid)
            if c is not None:
                actions[rid] = (vx + c[0], vy + c[1])
        return actions or None

    # -- what each agent sees -------------------------------------------------------------------------
    def _info(self, agent) -> dict:
        robot = self.model.fleet[self._row_of[self._id_of[agent]]]
        return {"state": robot.state.label}

    def _observe(self) -> dict:
        model = self.model
        n = model.p.n_robots
        fleet = model.fleet
        P = model.space.agent_positions[:n].copy()
        origin = np.array([[r.cell.dimensions[0][0], r.cell.dimensions[1][0]] for r in fleet])
        own = (P - origin) / self._size
        onehot = np.zeros((n, len(STATES)))
        onehot[np.arange(n), [STATES.index(r.state) for r in fleet]] = 1.0
        command = np.zeros((n, 2))
        commands = model.commands
        if commands is not None and commands.ids:
            command[[self._row_of[rid] for rid in commands.ids]] = commands.velocity / self.v_c
        parts = [own, onehot, command]

        items = model.belt
        if self.n_items:
            if items:
                item_xy = model.space.agent_positions[mesa_adapter.rows(model.space, items)]
                item_belt = np.array([it.belt for it in items])
                robot_belt = np.array([r.belt for r in fleet])
                far = item_belt[None, :] != robot_belt[:, None]  # items on other belts: unseen
            else:
                item_xy, far = np.zeros((0, 2)), np.zeros((n, 0), dtype=bool)
            parts.append(self._nearest(P, item_xy, far, self.n_items))
        if self.n_robots_seen:
            parts.append(self._nearest(P, P, np.eye(n, dtype=bool), self.n_robots_seen))
        obs = np.concatenate(parts, axis=1).astype(np.float32)
        space = self.observation_spaces[self.possible_agents[0]]
        np.clip(obs, space.low, space.high, out=obs)
        return {agent: obs[k] for k, agent in enumerate(self.possible_agents)}

    def _nearest(self, P, Q, skip, k) -> np.ndarray:
        """(n, 3k): for each row of ``P`` the nearest k points of ``Q`` (leaving out ``skip``)
        as (dx, dy) / scale, present; padded with zeros."""
        n, m = len(P), len(Q)
        out = np.zeros((n, k, 3))
        if m:
            rel = Q[None, :, :] - P[:, None, :]
            d2 = (rel ** 2).sum(axis=2)
            d2[skip] = math.inf
            order = np.argsort(d2, axis=1, kind="stable")[:, :k]
            rows = np.arange(n)[:, None]
            seen = np.isfinite(d2[rows, order])
            j = order.shape[1]
            out[:, :j, :2] = np.where(seen[:, :, None], rel[rows, order] / self._scale, 0.0)
            out[:, :j, 2] = seen
        return out.reshape(n, 3 * k)
