"""The path follower of T-D* Lite (the paper's tactile replanner baseline).

No clearance, terrain or memory term: the candidate ray nearest the reference heading
θ_ref (the D* Lite path's lookahead direction) is chosen, and the command is shaped as for
M1–M3 (:class:`~tacplan.local.reactive.CommandShaper`: slower when facing off the heading,
never driving into less free distance than it can stop in, slowed after a contact). All
avoidance comes from replanning on the tactile map.
"""

from __future__ import annotations

import numpy as np

from tacplan.config import Config
from tacplan.local.protocol import Decision, PolicyInput
from tacplan.local.reactive import CommandShaper, ContactTimer, half_bin, route_term, select_min
from tacplan.maps.world import WorldModel
from tacplan.types import wrap_angle


class PathFollower:
    """Follows θ_ref; with no reference it holds the body heading."""

    name = "follower"

    def __init__(self, config: Config, world: WorldModel) -> None:
        self.world = world
        self.shaper = CommandShaper.from_config(config)
        self._contact = ContactTimer(config.policy.contact_hold_s)
        self._half_bin = half_bin(world.rays.rel_headings)

    def decide(self, inp: PolicyInput) -> Decision:
        """The ray nearest θ_ref, shaped into a command (raises InputError on bad input)."""
        inp.check()
        rays = inp.rays if inp.rays is not None else self.world.evaluate_rays(inp.pose)
        ref = inp.theta_ref_rad if inp.theta_ref_rad is not None else inp.pose.yaw_rad
        cost = route_term(rays.headings_rad, ref)
        rel_all = rays.rel_headings_rad
        k = select_min(cost, rel_all)
        rel = float(rel_all[k])
        slowed = self._contact.update(inp.t_s, inp.in_contact)
        d_ahead = self.shaper.d_ahead(rel, rel_all, rays.d_free_m, self._half_bin)
        cmd = self.shaper.command(rel, d_ahead, slowed)
        return Decision(cmd, wrap_angle(inp.pose.yaw_rad + rel), rel, k, rays.headings_rad,
                        np.asarray(cost, dtype=np.float64), d_ahead, slowed, self.name)

    def reset(self) -> None:
        """Forget the contact timer."""
        self._contact.reset()
