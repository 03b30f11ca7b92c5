"""What the simulated fleet and the real fleet's controller share: the constants derived from the
parameters, and one step's decisions.

``FleetModel`` (the simulator) and ``FleetController`` (``control/controller.py``, which drives
camera-tracked robots) are both *hosts* of state machines (``agents/machine.py``). Each step both
do the same thing, written once here:

1. take the vision frame (where every robot and item on the belt is) and find, for the whole
   fleet at once, the items each robot may engage and which robots have a decision to make
   (``Perception``, ``kernels.perceive``);
2. under a central policy (beyond the paper) let the allocator choose the item of every
   free robot (``allocate_free``);
3. let the robots with a decision make their transition of Fig. 2c, in the order of Mesa's
   ``shuffle_do`` drawn from the host's ``random``;
4. then ``Kernel.move`` gives each robot's velocity under the forces of its state (Eq. 1-8, Eq. 4).

So a robot of the simulation and a robot driven by the controller take their decisions and
velocities from the same code; with an ideal camera the closed loop is the same run bit for bit
(``tests/test_controller.py``).
"""

from __future__ import annotations

import math

import numpy as np

from agents import allocation
from agents.forces import Motion, perception_radius, radii_by_state
from agents.state import State
from model.parameters import Parameters
from model.perception import Perception
from model.world import Floor


def configure(host, p: Parameters, seed=None) -> None:
    """Set on ``host`` the geometry and constants both hosts derive from ``p`` (lengths in the
    model's units, multiples of L): the floor of Fig. 2a, the step dt, the radii of Eq. 10 and
    Table 1, the grasping radius, the footprint, the belt speed and the constants of motion, with
    the actuation noise of a simulated fleet whose run has ``seed`` (None: none, as for the
    controller of a real fleet, whose robots err by themselves)."""
    host.p = p
    host.floor = Floor(p)  # `belts` copies of Fig. 2a side by side (one: the paper's world)
    host.world = host.floor.cells[0]  # the (first) belt's geometry
    host.dt = 1.0 / p.steps_per_second
    L = p.L
    host.r_perc = perception_radius(host.floor.working_area, p.n_robots)  # Eq. 10
    r_ea_reduced = p.r_perc_ea * L
    if p.r_perc_ea_mode == "capped":
        r_ea_reduced = min(r_ea_reduced, p.r_perc_ea_cap * host.r_perc)
    host.r_perc_ea = r_ea_reduced
    host.r_ea = p.r_ea * L
    host.grasp_radius = p.grasp_radius * L
    host.footprint = p.footprint_diameter * L
    host.belt_speed = p.belt_speed * L
    host.r_edge_nav = p.r_edge_nav * L
    #: (robots, edges) perception radius of each state (Eq. 1, Eq. 2, Eq. 6)
    host.radii = radii_by_state(host.r_perc, host.r_perc_ea, host.r_edge_nav, p.cover_factor)
    # constants per L (the model is scale-free in L): k_a, c_ua, c_ic, v_c, dt
    rigid = p.contact == "rigid"
    #: the footprint's radius where it counts for walls and arrivals (0: soft footprints)
    host.contact_radius = host.footprint / 2 if rigid else 0.0
    decay, kick, key = noise_constants(p, host.dt, seed)
    host.motion = Motion(p.k_a / (L * L), p.c_ua / L, p.c_ic / L, p.v_max * L, host.dt,
                         host.footprint if rigid else 0.0, decay, kick, key,
                         float(steps_of(p, p.stall_escape)),
                         p.contact_compliance if rigid else 0.0)


def steps_of(p: Parameters, seconds: float) -> int:
    """The fewest whole steps that last at least ``seconds`` (up to rounding)."""
    return math.ceil(seconds * p.steps_per_second - 1e-9)


#: the actuation noise's key beside the run's seed (``numpy.random.default_rng([seed, STREAM])``)
NOISE_STREAM = 0x4D4F5645  # "MOVE"


def noise_constants(p: Parameters, dt: float, seed) -> tuple[float, float, float]:
    """(a, b, key) of ``forces.heading_error`` for ``motion_noise`` sigma and
    ``motion_noise_time`` tau: a = exp(-dt / tau) (0 when tau = 0: a fresh error each step),
    b = sigma sqrt(1 - a^2), and the run's 32-bit noise key, drawn from its seed; (0, 0, 0)
    without noise or without a seed."""
    if p.motion_noise == 0.0 or seed is None:
        return 0.0, 0.0, 0.0
    decay = math.exp(-dt / p.motion_noise_time) if p.motion_noise_time > 0 else 0.0
    key = int(np.random.default_rng([int(seed), NOISE_STREAM]).integers(2 ** 32))
    return decay, p.motion_noise * math.sqrt(1.0 - decay * decay), float(key)


def decide(host, robot_xy: np.ndarray, items: list, item_xy: np.ndarray,
           item_belt: np.ndarray, random) -> None:
    """Steps 1-3 of one step (the module's docstring) on the fast path: ``robot_xy`` are the
    robots' positions in the frame (row order of ``host.fleet``), ``items`` the items on the
    belts in belt order, at ``item_xy`` on belts ``item_belt``. Sets ``host.perception``."""
    frame = host.kernel.perceive(robot_xy, host.belt_codes, item_xy, item_belt, host.r_ea,
                                 host.state_codes, host.area_codes)
    host.perception = Perception(robot_xy, items, item_xy, *frame)
    if host.p.policy != "paper":
        allocate_free(host, host.kernel.allocate)
    fleet = host.fleet
    # in the order Mesa's shuffle_do would use; robots with nothing to decide this step are
    # skipped: their step would do nothing
    for i in host.kernel.awake_in_order(random, host.perception.awake):
        fleet[i].step()


def allocate_free(host, allocator=allocation.allocate) -> None:
    """Under a central policy: the item each free (s1) robot engages this step, chosen from this
    frame's positions among the items no robot engages (``agents/allocation.py``; ``allocator``:
    ``allocation.allocate`` or ``Kernel.allocate``, the same choice compiled)."""
    perception = host.perception
    free = np.flatnonzero(host.state_codes == State.COVER)
    items = [it for it in perception.items if it.n_engaged == 0]
    assigned = {}
    if len(free) and items:
        robot_xy = perception.robot_xy[free]
        item_xy = perception.items_xy(items)
        item_belt = np.array([it.belt for it in items], dtype=np.int64)
        item_of = allocator(host.p.policy, robot_xy, host.belt_codes[free], item_xy, item_belt,
                            host.motion.v_c, host.belt_speed, host.grasp_radius)
        assigned = {int(free[i]): items[j] for i, j in enumerate(item_of.tolist()) if j >= 0}
    perception.assign(assigned, free)
