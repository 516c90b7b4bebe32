"""The paper's reactive tactile policies M1, M2, M3 and the heading → (v, ω) command shaping.

Mazurick & Ferworn, *Traversal by Touch* (Sensors 2025), Algorithms 1–3: every tick, for each
candidate heading θ ∈ Θ (the world model's ray fan, ``[rays]``), compute a cost and execute
the argmin. One implementation, parametrised by which terms are on:

- M1 (Alg. 1): ``J(θ) = 1/d_free(θ)`` (= J_clr, §4.1);
- M2 (Alg. 2): ``J(θ) = 1/d_free(θ) + λ_τ τ̂(θ)`` (§4.2);
- M3 (Alg. 3): ``J(θ) = 1/d_free(θ) + λ_τ τ̂(θ) + λ_m J̃_mem(θ)`` (§4.3),

each plus the route term ``λ_g·|wrap(θ − θ_ref)|/π ∈ [0, λ_g]`` (DESIGN.md; absent when
``λ_g = 0`` or there is no θ_ref, which is then the paper's cost exactly).

**Memory over the body's strip.** The paper integrates M along the ray, a line from the body
centre; memory sits on touched cells, which are also OCCUPIED, so a ray through memory is
already cut short by d_free there and the line integral only adds cost to rays that lose
anyway. The body (``[robot] width_m``) sweeps a strip, and §5 credits M3 with discouraging
revisits of contacted regions: with ``[policy] mem_strip_width_m = w > 0`` (e.g. the body
width, 0.28 m) M3's ``J_mem`` is ``RayEval.j_mem_strip``, the ray integral of
``M ∗ disk(w/2)`` — the memory the body would brush along the ray. ``w = 0`` (the default) is
the paper's line integral exactly (``RayEval.j_mem``); so is a ``RayEval`` that carries no
strip integral. M1 and M2 do not read memory.

**Memory on the contact arc.** The other reading of §4.3 ("the CNT flexure localizes contact
arcs along the arm … so that ∫_ray(θ) M_t(x) dx penalizes recently contacted regions") keeps
the line integral and changes where a contact deposits: ``[memory] contact_arc_m`` puts α on
the bent arm's arc, in free space, and ``[memory] arm_contact_bend_deg`` adds the mid-arm
contacts only the flexure sees (:mod:`tacplan.maps.world`). The cost is unchanged:
``J_mem = ∫_ray M_t dx`` over the whole ray to the horizon (not cut at ``d_free``). Measured
figures, and why neither reading makes M1 reverse more than M3 on every course, are in
``docs/memory.md``.

**Memory normalisation.** The ray integral ``J_mem = ∫_ray M_t dx`` (memory units × m) is
unbounded in practice: under constant contact a cell tends to α/ρ (≈ 1200 α at 83 Hz with a
10 s half-life), which would drown every other term. With ``mem_norm = "saturate"`` (default)
it enters as ``J̃ = J_mem / (J_mem + j_mem_half) ∈ [0, 1)`` — monotone (the ordering of rays
by memory is kept), ≈ J_mem/j_mem_half for light memory, 1/2 at ``j_mem_half``, bounded like
τ̂. ``mem_norm = "raw"`` uses ``J̃ = J_mem`` (the literal equation).

**Selection.** ``argmin`` with a deterministic tie-break: costs within ``1e-9·max(1, |J_min|)``
of the minimum tie, and among tied rays the one with the smallest ``|θ − yaw|`` (least
turning) wins, then the lowest ray index (rays run CCW from −π, so the right-hand one of a
symmetric pair). The paper leaves ties open; numpy's first-index rule would turn a robot in
uniform free space around (index 0 is −π). No hysteresis: M1 stays the paper's M1, whose
reversals the memory term of M3 is there to damp.

**Speed.** Algorithm 1 says "reduced v if contact detected"; Algorithms 2–3 say "Execute(θ*,
v)" only. All three apply the same contact reduction (``contact_speed_factor`` for
``contact_hold_s`` after the last tick with a tip contact) so that the cost is the only
difference between M1, M2 and M3. :class:`CommandShaper` turns the chosen heading into (v, ω).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tacplan.config import Config
from tacplan.local.protocol import Decision, PolicyInput
from tacplan.maps.world import RayEval, WorldModel
from tacplan.types import Command, wrap_angle

_TIE_REL = 1e-9
_RAW_BAD = 1e12  # a non-finite raw J_mem enters as this (hugely penalised, finite)


@dataclass(frozen=True, slots=True)
class CommandShaper:
    """Heading error → body command, always finite and within the robot's limits.

    With the heading error ``e = wrap(θ* − yaw)`` (rad, body frame):

    - ``ω = clip(omega_gain·e, −ω_max, ω_max)``;
    - ``v = v_max · max(0, 1 − |e|/v_zero_heading)`` (no forward motion while facing far
      off the chosen heading), times ``contact_speed_factor`` when slowed by contact;
    - capped by ``sqrt(2·a_max·(d_ahead − stop_distance))`` and 0 when ``d_ahead ≤
      stop_distance``: ``d_ahead`` is the smallest free distance over the rays between the
      body heading and θ* (± half a ray spacing) — the sector the body sweeps while it turns
      toward θ* — so the body never drives into less free distance than it can stop in.
      Keep ``stop_distance < [rays].optimism_m``: unknown ground alone then slows the body
      but never stops it (a stopped body cannot re-mark its footprint and would deadlock).
      Distances are from the body centre; non-finite free distances count as 0.

    The result lies in ``[0, v_max] × [−ω_max, ω_max]``.
    """

    v_max_mps: float
    omega_max_radps: float
    accel_max_mps2: float
    omega_gain_per_s: float
    v_zero_heading_rad: float
    stop_distance_m: float
    contact_speed_factor: float

    @classmethod
    def from_config(cls, config: Config) -> CommandShaper:
        """From ``[robot]`` limits and ``[policy]`` shaping keys."""
        p, r = config.policy, config.robot
        return cls(r.v_max_mps, r.omega_max_radps, r.accel_max_mps2, p.omega_gain_per_s,
                   math.radians(p.v_zero_heading_deg), p.stop_distance_m,
                   p.contact_speed_factor)

    def d_ahead(self, rel_heading_rad: float, rel_headings_rad: np.ndarray,
                d_free_m: np.ndarray, half_bin_rad: float) -> float:
        """Smallest free distance (m) over the rays from the body heading to ``rel_heading``."""
        e = rel_heading_rad
        lo, hi = min(0.0, e) - half_bin_rad, max(0.0, e) + half_bin_rad
        sel = (rel_headings_rad >= lo) & (rel_headings_rad <= hi)
        d = d_free_m[sel] if sel.any() else d_free_m
        if d.size == 0:
            return 0.0
        d_min = float(d.min())
        return d_min if math.isfinite(d_min) and d_min > 0 else 0.0

    def command(self, rel_heading_rad: float, d_ahead_m: float, slowed: bool) -> Command:
        """The body command toward ``rel_heading_rad`` (body frame) given ``d_ahead_m``."""
        e = rel_heading_rad if math.isfinite(rel_heading_rad) else 0.0
        w_max = self.omega_max_radps
        omega = min(max(self.omega_gain_per_s * e, -w_max), w_max)
        v = self.v_max_mps * max(0.0, 1.0 - abs(e) / self.v_zero_heading_rad)
        if slowed:
            v *= self.contact_speed_factor
        room = d_ahead_m - self.stop_distance_m if math.isfinite(d_ahead_m) else 0.0
        v = min(v, math.sqrt(2.0 * self.accel_max_mps2 * room)) if room > 0 else 0.0
        v = min(max(v, 0.0), self.v_max_mps)
        return Command(v, omega)


def half_bin(rel_headings_rad: np.ndarray) -> float:
    """Half the smallest spacing of a ray fan plus a hair (rad); π for a single ray."""
    if len(rel_headings_rad) < 2:
        return math.pi
    return 0.5 * float(np.diff(np.sort(rel_headings_rad)).min()) + 1e-9


def route_term(headings_rad: np.ndarray, theta_ref_rad: float) -> np.ndarray:
    """``|wrap(θ − θ_ref)|/π ∈ [0, 1]`` per heading (both in the world frame)."""
    return np.abs((headings_rad - theta_ref_rad + math.pi) % (2.0 * math.pi) - math.pi) / math.pi


def reactive_costs(rays: RayEval, theta_ref_rad: float | None, *, lambda_tau: float | None,
                   lambda_m: float | None, lambda_g: float, mem_norm: str, j_mem_half: float,
                   d_min_m: float, mem_strip: bool = False) -> np.ndarray:
    """Per-ray cost of M1/M2/M3 (module docstring); a term is off when its λ is None.

    ``mem_strip`` takes the memory term from ``rays.j_mem_strip`` (when present) instead of
    the paper's line integral ``rays.j_mem``.

    ``d_free`` below ``d_min_m`` (or NaN) is taken as ``d_min_m`` (the ray step: never 1/0);
    a non-finite τ̂ counts as 1 (hardest) and a non-finite or negative J_mem as saturated,
    so the result is always finite.
    """
    d = rays.d_free_m
    d = np.where(d >= d_min_m, d, d_min_m)
    cost = 1.0 / d
    if lambda_tau is not None:
        tau = rays.terrain.tau
        cost = cost + lambda_tau * np.where(np.isfinite(tau), tau, 1.0)
    if lambda_m is not None:
        jm = rays.j_mem_strip if mem_strip and rays.j_mem_strip is not None else rays.j_mem
        ok = np.isfinite(jm) & (jm >= 0)
        if mem_norm == "saturate":
            jm = np.where(ok, jm, 0.0)
            term = np.where(ok, jm / (jm + j_mem_half), 1.0)
        else:
            term = np.where(ok, jm, _RAW_BAD)
        cost = cost + lambda_m * term
    if lambda_g > 0 and theta_ref_rad is not None:
        cost = cost + lambda_g * route_term(rays.headings_rad, theta_ref_rad)
    return cost


def select_min(costs: np.ndarray, rel_headings_rad: np.ndarray) -> int:
    """Index of the argmin of ``costs`` with the documented tie-break (least turning, then
    lowest index). NaN never wins; all non-finite costs tie."""
    c = np.where(np.isnan(costs), np.inf, costs)
    j_min = float(c.min())
    if math.isfinite(j_min):
        cand = np.flatnonzero(c <= j_min + _TIE_REL * max(1.0, abs(j_min)))
    else:
        cand = np.arange(len(c))
    if cand.size == 1:
        return int(cand[0])
    return int(cand[np.argmin(np.abs(rel_headings_rad[cand]))])


class ContactTimer:
    """Whether a tip contact happened within ``hold_s`` of now (speed reduction on contact)."""

    def __init__(self, hold_s: float) -> None:
        self.hold_s = hold_s
        self._last_t_s: float | None = None

    def update(self, t_s: float, in_contact: bool) -> bool:
        """Record this tick and return True while the reduction applies."""
        if in_contact:
            self._last_t_s = t_s
        if self._last_t_s is None:
            return False
        return 0.0 <= t_s - self._last_t_s <= self.hold_s

    def reset(self) -> None:
        """Forget the last contact."""
        self._last_t_s = None


class ReactivePolicy:
    """M1 / M2 / M3 on a :class:`~tacplan.maps.world.WorldModel` (module docstring).

    ``terrain`` switches the λ_τ τ̂ term on (M2, M3), ``memory`` the λ_m J̃_mem term (M3),
    over the body-wide strip when ``[policy] mem_strip_width_m > 0``.
    """

    def __init__(self, config: Config, world: WorldModel, *, terrain: bool, memory: bool,
                 name: str) -> None:
        self.name = name
        self.config = config
        self.world = world
        p = config.policy
        self._lambda_tau = p.lambda_tau if terrain else None
        self._lambda_m = p.lambda_m if memory else None
        self._lambda_g = p.lambda_g
        self._mem_norm = p.mem_norm
        self._j_half = p.j_mem_half
        self._mem_strip = memory and p.mem_strip_width_m > 0
        self._d_min = world.rays.step_m
        self._half_bin = half_bin(world.rays.rel_headings)
        self.shaper = CommandShaper.from_config(config)
        self._contact = ContactTimer(p.contact_hold_s)

    def costs(self, rays: RayEval, theta_ref_rad: float | None) -> np.ndarray:
        """This policy's per-ray cost for a ray evaluation (see :func:`reactive_costs`)."""
        return reactive_costs(rays, theta_ref_rad, lambda_tau=self._lambda_tau,
                              lambda_m=self._lambda_m, lambda_g=self._lambda_g,
                              mem_norm=self._mem_norm, j_mem_half=self._j_half,
                              d_min_m=self._d_min, mem_strip=self._mem_strip)

    def decide(self, inp: PolicyInput) -> Decision:
        """argmin of the cost over the rays, shaped into a command (raises InputError)."""
        inp.check()
        rays = inp.rays if inp.rays is not None else self.world.evaluate_rays(inp.pose)
        cost = self.costs(rays, inp.theta_ref_rad)
        rel_all = rays.rel_headings_rad
        k = select_min(cost, rel_all)
        rel = float(rel_all[k])
        slowed = self._contact.update(inp.t_s, inp.in_contact)
        d_ahead = self.shaper.d_ahead(rel, rel_all, rays.d_free_m, self._half_bin)
        cmd = self.shaper.command(rel, d_ahead, slowed)
        return Decision(cmd, wrap_angle(inp.pose.yaw_rad + rel), rel, k, rays.headings_rad,
                        cost, d_ahead, slowed, self.name)

    def reset(self) -> None:
        """Forget the contact timer (the world model is the stack's to reset)."""
        self._contact.reset()
