"""T-VFH: the Vector Field Histogram+ on the tactile occupancy grid (the paper's histogram
baseline).

VFH+ after Ulrich & Borenstein, "VFH+: Reliable obstacle avoidance for fast mobile robots"
(ICRA 1998), run every tick on the world model's touch-built occupancy grid. Sectors are
fixed in the world frame (so the binary histogram's hysteresis survives turning): ``n =
360°/α`` sectors, sector ``k`` centred on ``c_k = −π + k·α``; a direction is a float sector
coordinate ``u`` (angle ``−π + u·α``).

1. **Active window**: the OCCUPIED cells (``p > p_occupied``) whose centres lie within
   ``window_radius_m = R`` of the body centre. Unknown and free cells add nothing.
2. **Primary polar histogram** ``H_k = Σ_ij m_ij·h_ij,k`` with certainty ``c = 2p − 1 =
   tanh(l/2)`` from the cell's log-odds ``l``, magnitude ``m = c²(a − b d²)`` with ``b =
   (a − 1)/R²`` (``a`` at the robot, 1 at the window edge), direction ``β = atan2(dy, dx)``,
   enlargement ``γ = arcsin((r_robot + d_safety)/d)`` (``π/2`` for a cell within
   ``r_robot + d_safety``), and ``h_ij,k = 1`` when ``|wrap(c_k − β)| ≤ γ``.
3. **Binary histogram** with hysteresis: blocked when ``H_k > τ_high``, free when ``H_k <
   τ_low``, otherwise as at the previous tick (free at the first).
4. **Masked histogram** (turning-radius mask): with ``r = |v|/ω_max`` the turning radius at the
   current speed, the left and right trajectory circles centred ``r`` to the body's left and
   right; an active cell blocks a side when it lies within ``r + r_robot + d_safety`` of that
   side's centre. ``φ_r`` (``φ_l``) is the blocking right (left) cell's direction nearest
   the heading (``∓π`` when none). Sectors outside ``[φ_r, φ_l]`` relative to the heading are
   blocked too.
5. **Valleys**: runs of free sectors (circular). A valley of more than ``s_max`` sectors is
   wide: candidates ``k_r + s_max/2`` and ``k_l − s_max/2`` (``k_r``/``k_l`` its right/left
   border sectors, CCW), and the target ``k_t`` when it lies between them; a narrow valley
   gives its centre ``(k_r + k_l)/2``. With no blocked sector at all the only candidate is
   ``k_t``.
6. **Selection**: ``g(c) = μ1·Δ(c, k_t) + μ2·Δ(c, k_θ) + μ3·Δ(c, k_prev)`` with ``Δ`` the
   circular distance in sectors, ``k_t`` the route reference θ_ref (the heading when None),
   ``k_θ`` the current heading, ``k_prev`` the previous choice (the heading at first);
   ``μ1 > μ2 + μ3`` (paper 5/2/2). Ties go to the smaller ``Δ(c, k_θ)``, then the lower
   coordinate. With every sector blocked the policy stops (v = ω = 0) facing its heading.

The chosen direction becomes a command through :class:`~tacplan.local.reactive.CommandShaper`
with the world model's ray free distances (the tactile stack's common speed limits and
contact reduction).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tacplan.config import Config
from tacplan.local.protocol import Decision, PolicyInput
from tacplan.local.reactive import CommandShaper, ContactTimer, half_bin
from tacplan.maps.grid import GridGeometry
from tacplan.maps.world import WorldModel
from tacplan.types import Command, Pose2, wrap_angle

_TWO_PI = 2.0 * math.pi


@dataclass(frozen=True, slots=True)
class VfhParams:
    """Resolved VFH+ parameters: sectors, window (m), enlargement radius (m), magnitude
    ``a, b`` (b in 1/m²), hysteresis thresholds, s_max (sectors) and the cost weights."""

    n_sectors: int
    sector_rad: float
    window_radius_m: float
    enlarge_m: float
    a: float
    b: float
    threshold_low: float
    threshold_high: float
    s_max: int
    mu1: float
    mu2: float
    mu3: float
    omega_max_radps: float

    @classmethod
    def from_config(cls, config: Config) -> VfhParams:
        """From ``[tvfh]`` and ``[robot].omega_max_radps``."""
        t = config.tvfh
        n = round(360.0 / t.sector_deg)
        a = t.magnitude_a
        return cls(n, _TWO_PI / n, t.window_radius_m, t.robot_radius_m + t.safety_m, a,
                   (a - 1.0) / t.window_radius_m ** 2, t.threshold_low, t.threshold_high,
                   t.wide_valley_sectors, t.mu1, t.mu2, t.mu3, config.robot.omega_max_radps)

    @property
    def centres_rad(self) -> np.ndarray:
        """Sector centre directions ``−π + k·α`` (world frame)."""
        return -math.pi + self.sector_rad * np.arange(self.n_sectors)

    def coord(self, angle_rad: float) -> float:
        """Float sector coordinate ``u ∈ [0, n)`` of a world direction."""
        return ((angle_rad + math.pi) % _TWO_PI) / self.sector_rad % self.n_sectors

    def angle(self, u: float) -> float:
        """World direction (rad, wrapped) of a float sector coordinate."""
        return wrap_angle(-math.pi + u * self.sector_rad)


def active_cells(logodds: np.ndarray, l_occupied: float, geom: GridGeometry, pose: Pose2,
                 radius_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Occupied cells of the active window: offsets ``dx, dy`` (m, world frame, cell centre
    minus body centre) and log-odds, for centres within ``radius_m`` (and not at the body
    centre itself). Vectorised over the window's bounding square."""
    r = geom.resolution_m
    fx = (pose.x_m - geom.origin_x_m) / r
    fy = (pose.y_m - geom.origin_y_m) / r
    w = radius_m / r
    ix0, ix1 = max(math.floor(fx - w), 0), min(math.ceil(fx + w) + 1, geom.nx)
    iy0, iy1 = max(math.floor(fy - w), 0), min(math.ceil(fy + w) + 1, geom.ny)
    empty = np.empty(0)
    if ix1 <= ix0 or iy1 <= iy0:
        return empty, empty, empty
    sub = logodds[iy0:iy1, ix0:ix1]
    jy, jx = np.nonzero(sub > l_occupied)
    dx = (jx + ix0 + 0.5 - fx) * r
    dy = (jy + iy0 + 0.5 - fy) * r
    d2 = dx * dx + dy * dy
    keep = (d2 <= radius_m * radius_m) & (d2 > 1e-18)
    return dx[keep], dy[keep], sub[jy[keep], jx[keep]]


def primary_histogram(dx: np.ndarray, dy: np.ndarray, logodds: np.ndarray,
                      p: VfhParams) -> np.ndarray:
    """The primary polar histogram ``H`` (n_sectors,) of active cells (module docstring 2)."""
    n = p.n_sectors
    if dx.size == 0:
        return np.zeros(n)
    d = np.hypot(dx, dy)
    beta = np.arctan2(dy, dx)
    c = np.maximum(np.tanh(0.5 * logodds), 0.0)
    m = c * c * (p.a - p.b * d * d)
    gamma = np.arcsin(np.minimum(p.enlarge_m / d, 1.0))
    # Sector k's centre −π + kα lies in [β − γ, β + γ] exactly for k in [k_lo, k_hi] below
    # (unwrapped: −n/4 ≤ k_lo, k_hi < 5n/4 since |β| ≤ π, γ ≤ π/2; 2γ ≤ π, so no interval
    # covers a sector twice). A difference array over 3n slots, offset n, summed over the
    # three laps, adds m to each covered sector without a cells × sectors matrix.
    base = beta + math.pi
    k_lo = np.ceil((base - gamma) / p.sector_rad).astype(np.int64) + n
    k_hi = np.floor((base + gamma) / p.sector_rad).astype(np.int64) + n
    ext = np.bincount(k_lo, weights=m, minlength=3 * n + 1) - np.bincount(
        k_hi + 1, weights=m, minlength=3 * n + 1)
    laps = np.cumsum(ext[:3 * n]).reshape(3, n)
    return laps.sum(axis=0)


def binary_histogram(h: np.ndarray, previous: np.ndarray, low: float, high: float
                     ) -> np.ndarray:
    """Blocked (True) above ``high``, free below ``low``, else the previous state."""
    return np.where(h > high, True, np.where(h < low, False, previous))


def turning_limits(dx: np.ndarray, dy: np.ndarray, yaw_rad: float, r_turn_m: float,
                   enlarge_m: float) -> tuple[float, float]:
    """``(φ_r, φ_l)``: the right and left limit directions relative to the heading (rad,
    ``−π ≤ φ_r ≤ 0 ≤ φ_l ≤ π``) of the turning-radius mask (module docstring 4)."""
    if dx.size == 0:
        return -math.pi, math.pi
    s, c = math.sin(yaw_rad), math.cos(yaw_rad)
    rel = (np.arctan2(dy, dx) - yaw_rad + math.pi) % _TWO_PI - math.pi
    reach2 = (r_turn_m + enlarge_m) ** 2
    # right circle centre (r sin θ, −r cos θ), left (−r sin θ, r cos θ), relative to the body
    block_r = (dx - r_turn_m * s) ** 2 + (dy + r_turn_m * c) ** 2 < reach2
    block_l = (dx + r_turn_m * s) ** 2 + (dy - r_turn_m * c) ** 2 < reach2
    right = block_r & (rel <= 0)
    left = block_l & (rel >= 0)
    phi_r = float(rel[right].max()) if right.any() else -math.pi
    phi_l = float(rel[left].min()) if left.any() else math.pi
    return phi_r, phi_l


def valleys(blocked: np.ndarray) -> list[tuple[int, int]]:
    """Runs of free sectors of a circular histogram as ``(k_r, width)``, ``k_r`` the right
    (lowest, CCW) border sector, in order of ``k_r``. Empty when all are blocked; ``[(0, n)]``
    when none is."""
    n = len(blocked)
    if not blocked.any():
        return [(0, n)]
    s0 = int(np.argmax(blocked))
    free = ~np.roll(blocked, -s0)
    edges = np.diff(np.concatenate(([0], free.view(np.int8), [0])))
    starts = np.flatnonzero(edges == 1)
    ends = np.flatnonzero(edges == -1)
    out = [(int((st + s0) % n), int(en - st)) for st, en in zip(starts, ends, strict=True)]
    return sorted(out)


def circ_dist(a, b, n: int):
    """Circular distance in sectors between float sector coordinates (arrays allowed)."""
    d = np.abs(np.asarray(a, dtype=np.float64) - b) % n
    return np.minimum(d, n - d)


def candidate_directions(vals: list[tuple[int, int]], k_t: float, s_max: int, n: int
                         ) -> np.ndarray:
    """Candidate float sector coordinates (in ``[0, n)``) of the valleys (docstring 5)."""
    if len(vals) == 1 and vals[0][1] == n:
        return np.array([k_t % n])
    out: list[float] = []
    half = s_max / 2.0
    for k_r, width in vals:
        k_l = k_r + width - 1
        if width > s_max:
            c_r, c_l = k_r + half, k_l - half
            out += [c_r, c_l]
            off = (k_t - k_r) % n
            if half <= off <= width - 1 - half:
                out.append(k_r + off)
        else:
            out.append((k_r + k_l) / 2.0)
    return np.unique(np.asarray(out) % n)


def select_direction(cands: np.ndarray, k_t: float, k_heading: float, k_prev: float,
                     p: VfhParams) -> tuple[int, np.ndarray]:
    """Index of the best candidate and every candidate's cost ``g`` (docstring 6)."""
    n = p.n_sectors
    dh = circ_dist(cands, k_heading, n)
    g = p.mu1 * circ_dist(cands, k_t, n) + p.mu2 * dh + p.mu3 * circ_dist(cands, k_prev, n)
    order = np.lexsort((cands, np.round(dh, 9), np.round(g, 9)))
    return int(order[0]), g


class TVFHPolicy:
    """VFH+ on the world model's tactile occupancy grid (module docstring)."""

    name = "tvfh"

    def __init__(self, config: Config, world: WorldModel) -> None:
        self.config = config
        self.world = world
        self.params = VfhParams.from_config(config)
        self.shaper = CommandShaper.from_config(config)
        self._contact = ContactTimer(config.policy.contact_hold_s)
        self._half_bin = half_bin(world.rays.rel_headings)
        self._centres = self.params.centres_rad
        self._binary = np.zeros(self.params.n_sectors, dtype=bool)
        self._k_prev: float | None = None
        self.last_histogram = np.zeros(self.params.n_sectors)  # for the recorder
        self.last_masked = np.zeros(self.params.n_sectors, dtype=bool)

    def decide(self, inp: PolicyInput) -> Decision:
        """One VFH+ step and its command (raises InputError on non-finite input)."""
        inp.check()
        p, world, pose = self.params, self.world, inp.pose
        occ = world.occupancy
        dx, dy, lo = active_cells(occ.logodds, occ.l_occupied, world.geometry, pose,
                                  p.window_radius_m)
        h = primary_histogram(dx, dy, lo, p)
        self._binary = binary_histogram(h, self._binary, p.threshold_low, p.threshold_high)
        r_turn = abs(inp.v_mps) / p.omega_max_radps
        phi_r, phi_l = turning_limits(dx, dy, pose.yaw_rad, r_turn, p.enlarge_m)
        rel_c = (self._centres - pose.yaw_rad + math.pi) % _TWO_PI - math.pi
        masked = self._binary | (rel_c < phi_r) | (rel_c > phi_l)
        self.last_histogram, self.last_masked = h, masked

        k_h = p.coord(pose.yaw_rad)
        k_t = k_h if inp.theta_ref_rad is None else p.coord(inp.theta_ref_rad)
        k_prev = k_h if self._k_prev is None else self._k_prev
        n = p.n_sectors
        sector_cost = (p.mu1 * circ_dist(np.arange(n), k_t, n)
                       + p.mu2 * circ_dist(np.arange(n), k_h, n)
                       + p.mu3 * circ_dist(np.arange(n), k_prev, n))
        costs = np.where(masked, np.inf, sector_cost)
        slowed = self._contact.update(inp.t_s, inp.in_contact)
        vals = valleys(masked)
        if not vals:
            k = round(k_h) % n
            return Decision(Command(0.0, 0.0), wrap_angle(pose.yaw_rad), 0.0, k,
                            self._centres.copy(), costs, 0.0, slowed, self.name)
        cands = candidate_directions(vals, k_t, p.s_max, n)
        best, _ = select_direction(cands, k_t, k_h, k_prev, p)
        u = float(cands[best])
        self._k_prev = u
        heading = p.angle(u)
        rel = wrap_angle(heading - pose.yaw_rad)
        rays = inp.rays if inp.rays is not None else world.evaluate_rays(pose)
        d_ahead = self.shaper.d_ahead(rel, rays.rel_headings_rad, rays.d_free_m,
                                      self._half_bin)
        cmd = self.shaper.command(rel, d_ahead, slowed)
        return Decision(cmd, heading, rel, round(u) % n, self._centres.copy(), costs,
                        d_ahead, slowed, self.name)

    def reset(self) -> None:
        """Clear the binary histogram's hysteresis, the previous direction and the timer."""
        self._binary = np.zeros(self.params.n_sectors, dtype=bool)
        self._k_prev = None
        self._contact.reset()
        self.last_histogram = np.zeros(self.params.n_sectors)
        self.last_masked = np.zeros(self.params.n_sectors, dtype=bool)
