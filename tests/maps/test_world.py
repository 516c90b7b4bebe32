"""WorldModel updates against an oracle world written from the module docstring.

The oracle keeps a plain log-odds array and a naive memory (whole grid × 2^(−dt/T½) per
sample, + α at the contact cell) and applies, per sample: the contact (tip of the arc
tentacle, floor to a cell, off-grid contacts dropped), ``l_hit`` at the contact cell; while
the tip touches nothing, once the joint has turned ``resolution / arm_length`` rad since the
anchor (the last contact-free sample swept from; a contact clears it), the triangle (mount,
anchor tip, this tip — tips pulled back one cell toward the mount) lowered by ``l_swept``.
Per update call, when the body moved half a cell or turned 2° since the footprint was last
marked, the footprint box lowered by ``l_footprint``. All clamped to ``[l_min, l_max]``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from tacplan.config import DEFAULT
from tacplan.maps.grid import GridGeometry
from tacplan.maps.occupancy import FREE
from tacplan.maps.world import UpdateReport, WorldModel
from tacplan.types import Contact, Pose2, TactileSample

GEOM = GridGeometry(0.025, -1.0, -1.0, 80, 80)  # [-1, 1]² in 2.5 cm cells
THR = DEFAULT.terrain.contact_force_n


# -- oracle geometry ----------------------------------------------------------------------
def to_world(pose: Pose2, x: float, y: float) -> tuple[float, float]:
    c, s = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)
    return pose.x_m + c * x - s * y, pose.y_m + s * x + c * y


def tip_robot(cfg, joint: float, bend: float) -> tuple[float, float]:
    t = cfg.tentacle
    if t.bend_model == "rigid" or bend == 0.0:
        ax, ay = t.arm_length_m, 0.0
    else:
        ax = t.arm_length_m * math.sin(bend) / bend
        ay = t.arm_length_m * (1.0 - math.cos(bend)) / bend
    c, s = math.cos(joint), math.sin(joint)
    return t.mount_x_m + c * ax - s * ay, t.mount_y_m + s * ax + c * ay


def wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def cell_of(geom: GridGeometry, x: float, y: float) -> tuple[int, int] | None:
    ix = math.floor((x - geom.origin_x_m) / geom.resolution_m)
    iy = math.floor((y - geom.origin_y_m) / geom.resolution_m)
    return (iy, ix) if 0 <= ix < geom.nx and 0 <= iy < geom.ny else None


def centres(geom: GridGeometry) -> tuple[np.ndarray, np.ndarray]:
    ix, iy = np.meshgrid(np.arange(geom.nx), np.arange(geom.ny))
    return (geom.origin_x_m + (ix + 0.5) * geom.resolution_m,
            geom.origin_y_m + (iy + 0.5) * geom.resolution_m)


def triangle_mask(geom, a, b, c) -> np.ndarray:
    px, py = centres(geom)
    d = [(q[0] - p[0]) * (py - p[1]) - (q[1] - p[1]) * (px - p[0])
         for p, q in ((a, b), (b, c), (c, a))]
    return ((d[0] >= 0) & (d[1] >= 0) & (d[2] >= 0)) | ((d[0] <= 0) & (d[1] <= 0) & (d[2] <= 0))


def box_mask(geom, pose: Pose2, length: float, width: float) -> np.ndarray:
    px, py = centres(geom)
    c, s = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)
    dx, dy = px - pose.x_m, py - pose.y_m
    lx, ly = c * dx + s * dy, -s * dx + c * dy
    return (np.abs(lx) <= length / 2) & (np.abs(ly) <= width / 2)


def swept_mask(cfg, geom, pose, a: TactileSample, b: TactileSample) -> np.ndarray:
    m = to_world(pose, cfg.tentacle.mount_x_m, cfg.tentacle.mount_y_m)
    pts = [m]
    for smp in (a, b):
        t = to_world(pose, *tip_robot(cfg, smp.joint_rad, smp.bend_rad))
        d = math.hypot(t[0] - m[0], t[1] - m[1])
        f = max(d - geom.resolution_m, 0.0) / d
        pts.append((m[0] + (t[0] - m[0]) * f, m[1] + (t[1] - m[1]) * f))
    return triangle_mask(geom, *pts)


class OracleWorld:
    def __init__(self, cfg, geom, t_s: float = 0.0) -> None:
        self.cfg, self.geom = cfg, geom
        self.lo = np.zeros(geom.shape)
        self.mem = np.zeros(geom.shape)
        self.t_s = t_s
        self.anchor: TactileSample | None = None
        self.footprint_pose: Pose2 | None = None
        self.sweep_step = geom.resolution_m / cfg.tentacle.arm_length_m
        self.sweeps = 0

    def _add(self, mask_or_cell, delta: float) -> None:
        occ = self.cfg.occupancy
        self.lo[mask_or_cell] = np.clip(self.lo[mask_or_cell] + delta, occ.l_min, occ.l_max)

    def _decay(self, t_s: float) -> None:
        dt = max(t_s - self.t_s, 0.0)
        self.mem *= 0.5 ** (dt / self.cfg.memory.half_life_s)
        self.t_s = max(self.t_s, t_s)

    def mark_footprint(self, pose: Pose2) -> None:
        self._add(box_mask(self.geom, pose, self.cfg.robot.length_m, self.cfg.robot.width_m),
                  self.cfg.occupancy.l_footprint)
        self.footprint_pose = pose

    def update(self, pose: Pose2, samples) -> tuple[list[tuple], int]:
        contacts, dropped = [], 0
        for smp in samples:
            touching = smp.fsr_n >= THR
            cell = None
            if touching:
                rx, ry = tip_robot(self.cfg, smp.joint_rad, smp.bend_rad)
                wx, wy = to_world(pose, rx, ry)
                cell = cell_of(self.geom, wx, wy)
                if cell is None:
                    dropped += 1
                else:
                    contacts.append((smp, wx, wy, rx, ry, cell))
            self._decay(smp.t_s)
            if cell is not None:
                self.mem[cell] += self.cfg.memory.alpha
                self._add(cell, self.cfg.occupancy.l_hit)
            if touching:
                self.anchor = None
            elif self.anchor is None:
                self.anchor = smp
            elif abs(wrap(smp.joint_rad - self.anchor.joint_rad)) >= self.sweep_step:
                mask = swept_mask(self.cfg, self.geom, pose, self.anchor, smp)
                self._add(mask, self.cfg.occupancy.l_swept)
                self.mem[mask] *= self.cfg.memory.sweep_clear_factor
                self.anchor = smp
                self.sweeps += 1
        fp = self.footprint_pose
        if (fp is None or
                math.hypot(pose.x_m - fp.x_m, pose.y_m - fp.y_m) >= 0.5 * self.geom.resolution_m
                or abs(wrap(pose.yaw_rad - fp.yaw_rad)) >= math.radians(2.0)):
            self.mark_footprint(pose)
        return contacts, dropped


def _flat(cell: tuple[int, int]) -> int:
    return cell[0] * GEOM.nx + cell[1]


def _samples(rng, t0: float, n: int, p_contact: float, joints=None) -> list[TactileSample]:
    out, t = [], t0
    for k in range(n):
        t += (1 / 83) * rng.uniform(0.7, 1.3)
        touch = rng.random() < p_contact
        joint = float(rng.choice(joints)) if joints is not None and touch else \
            float(rng.uniform(-1.2, 1.2))
        bend = 0.0 if joints is not None and touch else float(rng.uniform(-0.6, 0.6))
        out.append(TactileSample(t, k, float(rng.uniform(THR, 20.0)) if touch else
                                 float(rng.uniform(0.0, 0.49)), bend, joint))
    return out


# -- tests --------------------------------------------------------------------------------
def test_contact_raises_occupancy_and_adds_alpha():
    cfg = DEFAULT
    world = WorldModel(cfg, GEOM)
    pose = Pose2(0.1, -0.2, 0.7)
    smp = TactileSample(0.5, 0, 3.0, 0.4, 0.3)
    rep = world.update(pose, [smp])
    rx, ry = tip_robot(cfg, 0.3, 0.4)
    wx, wy = to_world(pose, rx, ry)
    cell = cell_of(GEOM, wx, wy)
    assert cell is not None
    assert not box_mask(GEOM, pose, cfg.robot.length_m, cfg.robot.width_m)[cell]
    assert isinstance(rep, UpdateReport)
    assert rep.dropped == 0 and len(rep.contacts) == 1
    con = rep.contacts[0]
    assert isinstance(con, Contact)
    assert (con.x_m, con.y_m, con.rx_m, con.ry_m) == pytest.approx((wx, wy, rx, ry), abs=1e-12)
    assert con.bearing_rad == pytest.approx(math.atan2(ry, rx), abs=1e-12)
    assert (con.t_s, con.force_n, con.bend_rad, con.joint_rad) == (0.5, 3.0, 0.4, 0.3)
    assert world.contacts == [con] and world.dropped_contacts == 0
    assert world.occupancy.logodds[cell] == pytest.approx(cfg.occupancy.l_hit)
    assert world.occupancy.state()[cell] == 1  # OCCUPIED
    mem = world.memory.values()
    assert mem[cell] == pytest.approx(cfg.memory.alpha, rel=1e-12)
    assert np.count_nonzero(mem) == 1
    assert world.t_s == 0.5
    # a second contact at the same spot 0.1 s later: clamped log-odds, decayed α + α
    rep = world.update(pose, [TactileSample(0.6, 1, 5.0, 0.4, 0.3)])
    assert world.occupancy.logodds[cell] == min(2 * cfg.occupancy.l_hit, cfg.occupancy.l_max)
    keep = 0.5 ** (0.1 / cfg.memory.half_life_s)
    assert world.memory.values()[cell] == pytest.approx(cfg.memory.alpha * (keep + 1),
                                                        rel=1e-12)
    assert len(world.contacts) == 2


def test_repeated_sweeps_mark_the_triangle_free():
    cfg = DEFAULT
    world = WorldModel(cfg, GEOM)
    oracle = OracleWorld(cfg, GEOM)
    pose = Pose2(-0.3, 0.15, -0.4)
    samples = [TactileSample(0.01 * (k + 1), k, 0.1, 0.05 if k % 2 else 0.12,
                             -0.6 if k % 2 else 0.5) for k in range(12)]
    world.update(pose, samples)
    oracle.update(pose, samples)
    np.testing.assert_allclose(world.occupancy.logodds, oracle.lo, rtol=0, atol=1e-12)
    tri = swept_mask(cfg, GEOM, pose, samples[0], samples[1])
    assert tri.sum() > 50
    st = world.occupancy.state()
    assert np.all(st[tri] == FREE)  # 11 sweeps of -0.4: clamped at l_min
    np.testing.assert_allclose(world.occupancy.logodds[tri], cfg.occupancy.l_min, atol=1e-12)
    untouched = ~tri & ~box_mask(GEOM, pose, cfg.robot.length_m, cfg.robot.width_m)
    assert np.all(world.occupancy.logodds[untouched] == 0.0)
    # memory is not touched by sweeps when sweep clearing is off
    assert world.memory.max() == 0.0


def test_sweep_pulls_tips_back_one_cell_and_skips_contacts():
    cfg = DEFAULT.replace("tentacle", bend_model="rigid")
    world = WorldModel(cfg, GEOM)
    pose = Pose2(0.0, 0.0, 0.0)
    # a free sample at joint 0.5, a contact at 0.3, a free one at -0.5: no sweep touches
    # the contact (neither pair is contact-free) ...
    world.update(pose, [TactileSample(0.01, 0, 0.0, 0.0, 0.5),
                        TactileSample(0.02, 1, 2.0, 0.0, 0.3),
                        TactileSample(0.03, 2, 0.0, 0.0, -0.5)])
    foot = box_mask(GEOM, pose, cfg.robot.length_m, cfg.robot.width_m)
    lo = world.occupancy.logodds
    assert np.count_nonzero(lo[~foot] < 0) == 0
    # ... the next free sample sweeps (mount, tip(-0.5), tip(-0.2)) with tips at L - r
    world.update(pose, [TactileSample(0.04, 3, 0.0, 0.0, -0.2)])
    m = (cfg.tentacle.mount_x_m, 0.0)
    reach = cfg.tentacle.arm_length_m - GEOM.resolution_m
    tri = triangle_mask(GEOM, m, (m[0] + reach * math.cos(-0.5), reach * math.sin(-0.5)),
                        (m[0] + reach * math.cos(-0.2), reach * math.sin(-0.2)))
    swept = (world.occupancy.logodds < 0) & ~foot
    np.testing.assert_array_equal(swept, tri & ~foot)


def test_no_sweep_until_the_joint_turns_one_cell_at_the_tip():
    cfg = DEFAULT
    world = WorldModel(cfg, GEOM)
    oracle = OracleWorld(cfg, GEOM)
    pose = Pose2(-0.4, -0.3, 0.9)
    step = GEOM.resolution_m / cfg.tentacle.arm_length_m  # 0.0714 rad
    foot = box_mask(GEOM, pose, cfg.robot.length_m, cfg.robot.width_m)
    # the arm creeps by 0.3 step per sample: the anchor stays, a sweep every 4th sample
    joints = [0.2 + 0.3 * step * k for k in range(9)]
    smp = [TactileSample(0.01 * (k + 1), k, 0.0, 0.1, j) for k, j in enumerate(joints)]
    world.update(pose, smp[:3])
    assert np.all(world.occupancy.logodds[~foot] == 0.0)  # turned 0.6 step: nothing yet
    world.update(pose, smp[3:])
    oracle.update(pose, smp)
    assert oracle.sweeps == 2  # anchor 0 -> 4 (1.2 step), 4 -> 8 (1.2 step)
    np.testing.assert_allclose(world.occupancy.logodds, oracle.lo, rtol=0, atol=1e-12)
    tri = swept_mask(cfg, GEOM, pose, smp[0], smp[4])
    assert np.any(tri & ~foot)
    assert np.all(world.occupancy.logodds[tri & ~foot] < 0)
    # a stationary arm never sweeps
    world2 = WorldModel(cfg, GEOM)
    world2.update(pose, [TactileSample(0.01 * (k + 1), k, 0.0, 0.2, 0.35) for k in range(20)])
    assert np.all(world2.occupancy.logodds[~foot] == 0.0)


def test_degenerate_sweep_marks_the_arm_line_once():
    """The joint turns 0.1 rad but the bend turns the tip back onto the same bearing from
    the mount (an arc tip lies at β/2 in the arm frame): the swept triangle has no area and
    the arm's own line is marked free, each cell once."""
    cfg = DEFAULT.replace("memory", sweep_clear_factor=0.5)
    world = WorldModel(cfg, GEOM)
    init = np.ones(GEOM.shape)
    world.memory.set_values(init, 0.0)
    pose = Pose2(-0.4, -0.3, 0.9)
    a = TactileSample(0.01, 0, 0.0, 0.2, 0.0)  # tip bearing 0 + 0.2/2 = 0.1 from the mount
    b = TactileSample(0.02, 1, 0.0, 0.0, 0.1)  # tip bearing 0.1 + 0 = 0.1
    world.update(pose, [a, b])
    foot = box_mask(GEOM, pose, cfg.robot.length_m, cfg.robot.width_m)
    marked = set(np.flatnonzero((world.occupancy.logodds < 0) & ~foot).tolist())
    lo = world.occupancy.logodds.ravel()
    assert all(lo[c] == pytest.approx(cfg.occupancy.l_swept, abs=1e-12) for c in marked)
    m = to_world(pose, cfg.tentacle.mount_x_m, cfg.tentacle.mount_y_m)
    # the line runs to the nearer of the two pulled-back tips (the straight arm's is longer)
    t = to_world(pose, *tip_robot(cfg, 0.0, 0.2))
    d = math.hypot(t[0] - m[0], t[1] - m[1])
    f = (d - GEOM.resolution_m) / d
    e = (m[0] + (t[0] - m[0]) * f, m[1] + (t[1] - m[1]) * f)
    n = 20000  # chord length of the segment m -> e in every cell, by dense sampling
    chord: dict[int, float] = {}
    for k in range(n):
        u = (k + 0.5) / n
        c = _flat(cell_of(GEOM, m[0] + u * (e[0] - m[0]), m[1] + u * (e[1] - m[1])))
        chord[c] = chord.get(c, 0.0) + d * f / n
    foot_flat = set(np.flatnonzero(foot).tolist())
    # sound: only cells on the arm's line; complete: every cell it crosses for >= 0.55 cell
    assert marked <= set(chord)
    assert {c for c, ln in chord.items() if ln >= 0.55 * GEOM.resolution_m} - foot_flat <= marked
    assert len(marked) > 5
    # sweep clearing halves the memory of the line's cells once (memory decayed 0.02 s)
    keep = 0.5 ** (0.02 / cfg.memory.half_life_s)
    mem = world.memory.values().ravel()
    for c in marked:
        assert mem[c] == pytest.approx(0.5 * keep, rel=1e-12)
    assert mem[~np.isin(np.arange(GEOM.size), list(marked | foot_flat))] == pytest.approx(keep)


def test_degenerate_sweep_reaches_the_farther_tip():
    cfg = DEFAULT
    world = WorldModel(cfg, GEOM)
    pose = Pose2(-0.4, -0.3, 0.0)
    a = TactileSample(0.01, 0, 0.0, 0.0, 1.0)  # straight arm at 1.0 rad: tip at 0.35 m
    b = TactileSample(0.02, 1, 0.0, 2.0, 0.0)  # bent arm, tip bearing 0 + 2/2 = 1.0, 0.29 m
    world.update(pose, [a, b])
    foot = box_mask(GEOM, pose, cfg.robot.length_m, cfg.robot.width_m)
    marked = set(np.flatnonzero((world.occupancy.logodds < 0) & ~foot).tolist())
    m = to_world(pose, cfg.tentacle.mount_x_m, cfg.tentacle.mount_y_m)
    t = to_world(pose, *tip_robot(cfg, 1.0, 0.0))  # the farther tip
    d = math.hypot(t[0] - m[0], t[1] - m[1])
    f = (d - GEOM.resolution_m) / d
    e = (m[0] + (t[0] - m[0]) * f, m[1] + (t[1] - m[1]) * f)
    n = 20000
    chord: dict[int, float] = {}
    for k in range(n):
        u = (k + 0.5) / n
        c = _flat(cell_of(GEOM, m[0] + u * (e[0] - m[0]), m[1] + u * (e[1] - m[1])))
        chord[c] = chord.get(c, 0.0) + d * f / n
    foot_flat = set(np.flatnonzero(foot).tolist())
    assert {c for c, ln in chord.items() if ln >= 0.55 * GEOM.resolution_m} - foot_flat <= marked


@pytest.mark.parametrize("sweep_clear", [1.0, 0.5])
@pytest.mark.parametrize("seed", range(3))
def test_random_updates_match_oracle_world(seed, sweep_clear):
    rng = np.random.default_rng(seed)
    cfg = DEFAULT.replace("memory", half_life_s=float(rng.uniform(0.5, 5.0)),
                          alpha=float(rng.uniform(0.5, 2.0)), sweep_clear_factor=sweep_clear)
    world = WorldModel(cfg, GEOM)
    oracle = OracleWorld(cfg, GEOM)
    init_mem = rng.exponential(1.0, GEOM.shape) * (rng.random(GEOM.shape) < 0.3)
    world.memory.set_values(init_mem, 0.0)
    oracle.mem[...] = init_mem
    t = 0.0
    n_contacts = n_dropped = 0
    for _ in range(25):
        pose = Pose2(float(rng.uniform(-1.0, 1.0)), float(rng.uniform(-1.0, 1.0)),
                     float(rng.uniform(-math.pi, math.pi)))
        smp = _samples(rng, t, int(rng.integers(0, 12)), float(rng.uniform(0.0, 0.6)),
                       joints=[-0.4, 0.0, 0.4] if rng.random() < 0.5 else None)
        t = smp[-1].t_s if smp else t
        rep = world.update(pose, smp)
        want, dropped = oracle.update(pose, smp)
        assert rep.dropped == dropped
        assert len(rep.contacts) == len(want)
        for con, (s, wx, wy, rx, ry, _) in zip(rep.contacts, want, strict=True):
            assert (con.x_m, con.y_m, con.rx_m, con.ry_m) == pytest.approx((wx, wy, rx, ry),
                                                                           abs=1e-12)
            assert (con.t_s, con.force_n) == (s.t_s, s.fsr_n)
        n_contacts += len(want)
        n_dropped += dropped
        np.testing.assert_allclose(world.occupancy.logodds, oracle.lo, rtol=0, atol=1e-12)
        np.testing.assert_allclose(world.memory.values(), oracle.mem, rtol=1e-9, atol=1e-300)
    assert world.dropped_contacts == n_dropped and len(world.contacts) == n_contacts
    assert n_contacts > 10 and n_dropped > 0 and oracle.sweeps > 20


def test_footprint_cells_become_free():
    cfg = DEFAULT
    world = WorldModel(cfg, GEOM)
    pose = Pose2(0.31, -0.27, 0.6)
    for _ in range(3):
        world.mark_footprint(pose)
    box = box_mask(GEOM, pose, cfg.robot.length_m, cfg.robot.width_m)
    assert box.sum() > 150
    expect = np.where(box, max(3 * cfg.occupancy.l_footprint, cfg.occupancy.l_min), 0.0)
    np.testing.assert_allclose(world.occupancy.logodds, expect, rtol=0, atol=1e-12)
    assert np.all(world.occupancy.state()[box] == FREE)
    # update() at the pose last marked does not re-observe it ...
    world.update(pose, [])
    np.testing.assert_allclose(world.occupancy.logodds, expect, rtol=0, atol=1e-12)
    # ... nor after moving less than half a cell or turning less than 2 degrees ...
    r = GEOM.resolution_m
    world.update(Pose2(pose.x_m + 0.3 * r, pose.y_m + 0.3 * r, pose.yaw_rad), [])
    world.update(Pose2(pose.x_m, pose.y_m, pose.yaw_rad + math.radians(1.5)), [])
    np.testing.assert_allclose(world.occupancy.logodds, expect, rtol=0, atol=1e-12)
    # ... but it does after a turn of 2 degrees or more, at the new pose
    turned = Pose2(pose.x_m, pose.y_m, pose.yaw_rad + math.radians(2.5))
    world.update(turned, [])
    expect = expect + np.where(box_mask(GEOM, turned, cfg.robot.length_m, cfg.robot.width_m),
                               cfg.occupancy.l_footprint, 0.0)
    np.testing.assert_allclose(world.occupancy.logodds, np.maximum(expect, cfg.occupancy.l_min),
                               atol=1e-12)
    # and after moving half a cell (measured from the last marked pose, not the last pose)
    moved = Pose2(turned.x_m + 0.3 * r, turned.y_m, turned.yaw_rad)
    world.update(moved, [])
    np.testing.assert_allclose(world.occupancy.logodds, np.maximum(expect, cfg.occupancy.l_min),
                               atol=1e-12)
    moved2 = Pose2(turned.x_m + 0.6 * r, turned.y_m, turned.yaw_rad)
    world.update(moved2, [])
    expect = expect + np.where(box_mask(GEOM, moved2, cfg.robot.length_m, cfg.robot.width_m),
                               cfg.occupancy.l_footprint, 0.0)
    np.testing.assert_allclose(world.occupancy.logodds, np.maximum(expect, cfg.occupancy.l_min),
                               atol=1e-12)
    # a first update always marks
    fresh = WorldModel(cfg, GEOM)
    fresh.update(pose, [])
    np.testing.assert_allclose(fresh.occupancy.logodds,
                               np.where(box, cfg.occupancy.l_footprint, 0.0), atol=1e-12)


@pytest.mark.parametrize("seed", range(3))
def test_changed_since_is_exactly_the_changed_cells(seed):
    rng = np.random.default_rng(50 + seed)
    world = WorldModel(DEFAULT, GEOM)
    t = 0.0
    versions, changed = [], []
    for _ in range(40):
        before = world.occupancy.logodds.copy()
        v = world.version
        contact_cells: set[int] = set()
        kind = rng.random()
        pose = Pose2(float(rng.uniform(-1.0, 1.0)), float(rng.uniform(-1.0, 1.0)),
                     float(rng.uniform(-math.pi, math.pi)))
        if kind < 0.55:
            smp = _samples(rng, t, int(rng.integers(0, 10)), 0.5, joints=[-0.3, 0.3])
            t = smp[-1].t_s if smp else t
            rep = world.update(pose, smp)
            contact_cells = {_flat(cell_of(GEOM, c.x_m, c.y_m)) for c in rep.contacts}
        elif kind < 0.8:
            t += 0.012
            xs = rng.uniform(-1.2, 1.2, int(rng.integers(1, 6)))
            ys = rng.uniform(-1.2, 1.2, xs.size)
            if rng.random() < 0.5:  # repeat points: hits on saturated cells
                xs, ys = np.r_[xs, xs, xs], np.r_[ys, ys, ys]
            world.add_contact_points(t, xs, ys)
            contact_cells = {_flat(c) for c in (cell_of(GEOM, x, y) for x, y in
                                                zip(xs, ys, strict=True)) if c is not None}
        elif kind < 0.9:
            world.mark_footprint(pose)
        else:
            t += 0.5
            world.advance(t)  # decay alone: no change
            assert world.version == v
        diff = set(np.flatnonzero(world.occupancy.logodds.ravel() != before.ravel()).tolist())
        versions.append(v)
        changed.append(diff | contact_cells)
    for k, v in enumerate(versions):
        want = set().union(*changed[k:])
        got = world.changed_since(v)
        assert np.all(np.diff(got) > 0)  # sorted, unique
        assert set(got.tolist()) == want, k
    assert world.changed_since(world.version).size == 0
    assert set(world.changed_since(0).tolist()) == set().union(*changed)


def test_off_grid_contacts_are_dropped_not_applied():
    cfg = DEFAULT
    world = WorldModel(cfg, GEOM)
    init = np.zeros(GEOM.shape)
    init[10, 10] = 2.0
    world.memory.set_values(init, 0.0)
    pose = Pose2(0.85, 0.0, 0.0)  # the tip reaches x = 0.85 + 0.57 > 1: off the grid
    rep = world.update(pose, [TactileSample(0.5, 0, 9.0, 0.0, 0.0)])
    assert rep == UpdateReport((), 1)
    assert world.dropped_contacts == 1 and world.contacts == []
    box = box_mask(GEOM, pose, cfg.robot.length_m, cfg.robot.width_m)
    np.testing.assert_allclose(world.occupancy.logodds,
                               np.where(box, cfg.occupancy.l_footprint, 0.0), atol=1e-12)
    keep = 0.5 ** (0.5 / cfg.memory.half_life_s)
    np.testing.assert_allclose(world.memory.values(), init * keep, rtol=1e-12)
    v = world.version
    # world points: three inside (two in one cell), two outside
    xs = np.array([0.01, 0.011, -0.5, 1.3, 0.2])
    ys = np.array([0.01, 0.012, 0.7, 0.0, -1.01])
    assert world.add_contact_points(1.0, xs, ys, np.array([1.0, 2.0, 3.0, 4.0, 5.0])) == 2
    assert world.dropped_contacts == 3
    assert [(c.x_m, c.y_m, c.force_n) for c in world.contacts] == [
        (0.01, 0.01, 1.0), (0.011, 0.012, 2.0), (-0.5, 0.7, 3.0)]
    a, b = cell_of(GEOM, 0.01, 0.01), cell_of(GEOM, -0.5, 0.7)
    assert a == cell_of(GEOM, 0.011, 0.012)
    mem = world.memory.values()
    keep2 = 0.5 ** (1.0 / cfg.memory.half_life_s)
    expect = init * keep2
    expect[a] += cfg.memory.alpha  # once, though touched twice in the tick
    expect[b] += cfg.memory.alpha
    np.testing.assert_allclose(mem, expect, rtol=1e-12)
    assert world.occupancy.logodds[a] == pytest.approx(cfg.occupancy.l_hit)
    assert world.occupancy.logodds[b] == pytest.approx(cfg.occupancy.l_hit)
    assert set(world.changed_since(v).tolist()) == {_flat(a), _flat(b)}
    assert world.t_s == 1.0
