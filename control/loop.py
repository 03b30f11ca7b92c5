"""The closed loop: a simulated world run as a real fleet is run.

Each step the simulated camera (``control/camera.py``) takes a frame of the world's true positions,
the ``FleetController`` answers each robot's velocity and the events of its state machine, and the
world follows: its robots make the same transitions (``agents/machine.py``'s operations, called by
name) and move one step at the commanded velocity. Under rigid contact they achieve the closest
velocity that keeps the footprints clear (``Kernel.contact_filter``); ``World.confine`` keeps each
in the areas its state allows. With an ideal camera this is the run of ``fleet run`` bit for bit,
but for actuation noise under rigid contact.

With actuation noise (``motion_noise``) each robot drives the velocity the controller commanded
turned by its heading error, before contact. Under rigid contact the controller's velocity is
already clear of contact, so the closed loop then differs from ``fleet run``, which turns the
command before its one contact step: the same noise, a different run. On soft footprints the two
are the same run.

What the world does that the controller cannot know: a grip catches the item only if it really is
in the grasping area (else the robot goes on in s3 empty: a missed grip), and a robot the
controller lost track of stops where it is, shown as failed (the item it carried falls), until it
is tracked again.
"""

from __future__ import annotations

import numpy as np

from agents.forces import distance
from agents.state import State
from control.camera import Camera
from control.controller import FleetController
from model.fleet import FleetModel


class ClosedLoopModel(FleetModel):
    """A ``FleetModel`` whose robots a ``FleetController`` drives from a camera's frames
    (``closed_loop = true``; ``ClosedLoopModel(rng=1, n_robots=8)`` switches it on).

    ``actions`` (for learning, ``learning/env.py``): {robot id: (vx, vy)} to use instead of the
    controller's velocities (at every step until changed), each kept to at most v_c; or a function
    of the step's ``Commands`` (None when no frame arrived) returning such a dict; None: the
    controller's velocities. ``frame_log``: set to a list to record every frame.
    """

    runs_closed_loop = True
    quiet_steps = False  # (the controller decides every step)

    def __init__(self, parameters=None, *, rng=None, **overrides):
        super().__init__(parameters, rng=rng, **{"closed_loop": True, **overrides})
        self.controller = FleetController(self.p, seed=self.seed)
        self.camera = Camera(self)
        self.commands = None  # the controller's last Commands
        self.actions = None
        self.frame_log: list | None = None
        self.untracked = 0  # robots the controller has lost track of, now
        self._row_of = {r.unique_id: r.row for r in self.fleet}

    def decide_and_move(self) -> None:
        """Phases 2-4: the camera's frame goes to the controller, the world follows its events
        and moves the robots at its velocities (the module's docstring)."""
        n = self.p.n_robots
        P = self.space.agent_positions[:n].copy()
        V, commanded = np.zeros((n, 2)), np.zeros(n)
        frame = self.camera.frame(self)
        commands = None
        if frame is not None:
            if self.frame_log is not None:
                self.frame_log.append(frame)
            self.commands = commands = self.controller.tick(frame)
            self._follow(commands.events)
            rows = [self._row_of[i] for i in commands.ids]
            V[rows], commanded[rows] = commands.velocity, commands.commanded
        actions = self.actions(commands) if callable(self.actions) else self.actions
        if actions:
            self._use_actions(actions, V, commanded)
        if self.motion.noise_kick > 0.0:
            self._actuate(V)
        if self.motion.footprint > 0.0:
            V = self.kernel.contact_filter(P, V, self.state_codes, self.area_codes,
                                           self.belt_codes)
        new = P + V * self.dt
        b = self.kernel.bounds[self.belt_codes, self.area_codes]  # (n, 4): each robot's area
        inside = (b[:, 0] <= new[:, 0]) & (new[:, 0] <= b[:, 1]) & (b[:, 2] <= new[:, 1]) & (
            new[:, 1] <= b[:, 3])
        self.commanded = commanded
        self.apply_moves(P, new, np.flatnonzero(~inside))

    def _actuate(self, V) -> None:
        """Actuation noise (``motion_noise``): each robot that moves drives the velocity it was
        commanded turned by its heading error of this step, before contact, as in ``fleet run``
        (``kernels.actuate``: ``forces.heading_error``, ``forces.turned``; here the controller's
        velocity is already its contact-safe one)."""
        self.kernel.actuate(V, self.state_codes, self.heading, self.steps)

    def _use_actions(self, actions: dict, V, commanded) -> None:
        """The given velocities replace the controller's, each kept to at most v_c."""
        v_c = self.motion.v_c
        for rid, (vx, vy) in actions.items():
            speed = float(np.hypot(vx, vy))
            if not np.isfinite(speed):
                raise ValueError(f"action of robot {rid!r}: ({vx}, {vy}) is not a finite velocity")
            row = self._row_of[rid]
            if self.fleet[row].state is State.FAILED:  # (untracked: it has no command)
                continue
            scale = v_c / speed if speed > v_c else 1.0
            V[row] = (vx * scale, vy * scale)
            commanded[row] = v_c if speed > 0 else 0.0

    def _follow(self, events) -> None:
        """Each robot makes the transition the controller's event says (the module's docstring)."""
        items = {it.unique_id: it for it in self.belt} if events else {}
        for event in events:
            robot = self.fleet[self._row_of[event.robot]]
            kind, item = event.kind, robot.item
            if kind == "engage":
                item = items.get(event.item)  # (None: the world lost it already)
                robot.engage(item, item.x if item is not None else robot.target_x)
            elif kind == "release":
                robot.release()
            elif kind == "grip":
                caught = item is not None and item.on_belt and distance(
                    robot.x, robot.y, item.x, item.y) <= self.grasp_radius
                robot.grasp(caught)
                if not caught:
                    self.stats.grip_misses += 1
            elif kind == "unload":
                robot.unload()
            elif kind == "rejoin":
                robot.rejoin()
            elif kind == "lost":
                robot.fail()  # (an engaged item is free again, a carried one falls)
                self.untracked += 1
                self.stats.tracks_lost += 1
            elif kind == "track" and robot.state is State.FAILED:
                robot.resume(event.state)
                self.untracked -= 1
