"""T-D* Lite: D* Lite (Koenig & Likhachev, AAAI 2002, the optimised version of Fig. 4) on the
memory-weighted 8-connected lattice of :mod:`tacplan.planners.costs`.

D* Lite searches backward from the goal, so when the robot moves the search tree stays valid;
the heuristic's shift is folded into ``k_m`` (``k_m += h(s_last, s_start)``) instead of
re-keying the queue. :meth:`DStarLitePlanner.update` diffs the new cost field against the
last one it saw and marks only the changed cells and their 8 neighbours (the vertices whose
incident edges changed — an edge also changes when a cell it passes between becomes lethal);
the next :meth:`~DStarLitePlanner.plan` recomputes their ``rhs`` and repairs from there.

Keys are ``[min(g, rhs) + h(s_start, s) + k_m ; min(g, rhs)]``. All costs are integers (the
lattice's quantised units), so keys compare exactly: float keys with √2 costs gave wrong
paths in 15 % of random replans (REFERENCE.md). A key and its vertex are packed into one int
(``((k1 << KB) | k2) << SB | s``) so the heap compares plain ints; stale heap entries are
dropped lazily against ``qkey[s]``, the vertex's current key (−1 when not queued).

The heuristic is the octile distance shrunk by 2^-16 (consistent, a metric, so ``k_m`` stays
a valid correction), which breaks f-ties toward the robot as A* does.
"""

from __future__ import annotations

import logging
import time
from heapq import heappop, heappush, heapreplace

import numpy as np

from tacplan.errors import InputError
from tacplan.planners.costs import CostField, Lattice, check_budget, failed
from tacplan.types import PlanResult, PlanStatus

log = logging.getLogger(__name__)

_CHECK_EVERY = 1024  # expansions between budget checks
_KB = 64  # bits of the second key component


class DStarLitePlanner:
    """Incremental D* Lite with a moving start on a :class:`CostField`.

    ``budget_s`` (s, > 0, or None) and ``max_expansions`` bound each query; exceeding one
    gives ``PlanStatus.TIMEOUT`` and leaves the search state consistent, so the next query
    continues where this one stopped. A new goal restarts the search. Raises InputError on
    an invalid budget or a field whose costs overflow the key packing.
    """

    name = "dstar"

    def __init__(self, field: CostField, *, budget_s: float | None = None,
                 max_expansions: int | None = None) -> None:
        self.budget_s = check_budget(budget_s)
        self.max_expansions = max_expansions
        self._field = field
        self._lat = Lattice(field)
        self._top = 1
        self._check_range()
        self._goal = -1
        self._start = -1
        self._last = -1
        self._km = 0
        self._g: list[int] = []
        self._rhs: list[int] = []
        self._qkey: list[int] = []
        self._bp: list[int] = []
        self._qkm: list[int] = []
        self._heap: list[int] = []
        self._pending: set[int] = set()
        self.repaired_cells = 0  # cells whose rhs the last query recomputed from a change

    @property
    def field(self) -> CostField:
        """The cost field the search state refers to."""
        return self._field

    def _check_range(self, changed: np.ndarray | None = None) -> None:
        """Refuse costs whose path sums could overflow the k2 bits of a packed key."""
        hd = self._field.half_diag_q
        top = int(hd.max()) if changed is None else int(hd.reshape(-1)[changed].max())
        self._top = max(self._top, top)  # hd >= ha; a running upper bound
        bound = self._lat.n * 2 * self._top
        if bound.bit_length() >= _KB - 1:
            raise InputError("cost field costs too large for D* Lite's key packing "
                             f"(bound {bound:.3g} units); lower memory_weight/unknown_cost")

    def update(self, field: CostField) -> None:
        """Adopt a new version of the cost field, marking only its changed cells for repair.

        Cheap: a vectorised diff plus O(changed) bookkeeping; the repair itself runs in the
        next :meth:`plan`. A different geometry resets the search.
        """
        if field.geometry != self._field.geometry:
            self._lat = Lattice(field)
            self._field = field
            self._top = 1
            self._check_range()
            self._goal = -1
            self._pending.clear()
            return
        changed = field.changed_cells(self._field)
        self._field = field
        if changed.size == 0:
            return
        lat = self._lat
        self._check_range(changed)
        lat.apply(field, changed)
        if self._goal < 0:
            return
        w = lat.W
        offs = (0, 1, -1, w, -w, w + 1, w - 1, -w + 1, -w - 1)
        pend = self._pending
        n = lat.n
        for p in lat.padded_of_flat(changed).tolist():
            for o in offs:
                q = p + o
                if 0 <= q < n:
                    pend.add(q)

    # -- D* Lite --------------------------------------------------------------------------

    def _initialise(self, start: int, goal: int) -> None:
        n = self._lat.n
        inf = self._inf = 1 << _KB
        self._g = [inf] * n
        self._rhs = [inf] * n
        self._qkey = [-1] * n
        self._bp = [-1] * n
        self._qkm = [0] * n
        self._km = 0
        self._goal = goal
        self._start = self._last = start
        self._sb = n.bit_length()
        self._rhs[goal] = 0
        key = self._lat.heuristic(start, goal) << _KB
        self._qkey[goal] = key
        self._heap = [(key << self._sb) | goal]
        self._pending.clear()

    def _rhs_of(self, s: int) -> int:
        """``min over successors s' of c(s, s') + g(s')`` (inf when s is blocked); records
        the minimising successor in the back-pointer ``bp[s]``."""
        lat = self._lat
        blocked, g = lat.blocked, self._g
        best, arg = self._inf, -1
        if blocked[s]:
            self._bp[s] = -1
            return best
        ha, hd = lat.ha, lat.hd
        has, hds = ha[s], hd[s]
        for off in lat.axial:
            v = s + off
            if not blocked[v]:
                c = has + ha[v] + g[v]
                if c < best:
                    best, arg = c, v
        for off, sa, sb in lat.diagonal:
            v = s + off
            if not (blocked[v] or blocked[s + sa] or blocked[s + sb]):
                c = hds + hd[v] + g[v]
                if c < best:
                    best, arg = c, v
        self._bp[s] = arg
        return best

    def _update_vertex(self, s: int) -> None:
        g, rhs, qkey = self._g, self._rhs, self._qkey
        gs, rs = g[s], rhs[s]
        if gs != rs:
            m = gs if gs < rs else rs
            key = ((m + self._lat.heuristic(self._start, s) + self._km) << _KB) | m
            if qkey[s] != key:
                qkey[s] = key
                self._qkm[s] = self._km
                heappush(self._heap, (key << self._sb) | s)
        else:
            qkey[s] = -1

    def _compute(self, deadline: float | None, max_exp: int | None) -> tuple[bool, int]:
        """ComputeShortestPath; returns (finished, expansions)."""
        lat = self._lat
        blocked, ha, hd, xs, ys = lat.blocked, lat.ha, lat.hd, lat.xs, lat.ys
        axial, diagonal = lat.axial, lat.diagonal
        hax, hdg = lat.h_axial, lat.h_diag
        g, rhs, qkey, heap, bp = self._g, self._rhs, self._qkey, self._heap, self._bp
        qkm = self._qkm
        start, goal, km, sb = self._start, self._goal, self._km, self._sb
        kb = _KB
        mask = (1 << sb) - 1
        sx, sy = xs[start], ys[start]
        inf = self._inf
        rhs_of = self._rhs_of
        expansions = 0
        while heap:
            top = heap[0]
            u = top & mask
            kold = top >> sb
            if qkey[u] != kold:
                heappop(heap)
                continue
            gs, rs = g[start], rhs[start]
            ms = gs if gs < rs else rs
            if kold >= (((ms + km) << kb) | ms) and rs <= gs:
                break
            gu, ru = g[u], rhs[u]
            if qkm[u] != km:
                # Queued before the start last moved: the key may be a stale lower bound.
                mu = gu if gu < ru else ru
                dx = xs[u] - sx
                if dx < 0:
                    dx = -dx
                dy = ys[u] - sy
                if dy < 0:
                    dy = -dy
                h = hax * (dx - dy) + hdg * dy if dx > dy else hax * (dy - dx) + hdg * dx
                knew = ((mu + h + km) << kb) | mu
                qkm[u] = km
                if kold < knew:
                    qkey[u] = knew
                    heapreplace(heap, (knew << sb) | u)
                    continue
            heappop(heap)
            expansions += 1
            if expansions % _CHECK_EVERY == 0:
                if deadline is not None and time.perf_counter() > deadline:
                    qkey[u] = kold
                    heappush(heap, top)
                    return False, expansions
                if max_exp is not None and expansions > max_exp:
                    qkey[u] = kold
                    heappush(heap, top)
                    return False, expansions
            if gu > ru:
                # Overconsistent: settle u and relax its predecessors (optimised rhs update).
                g[u] = ru
                qkey[u] = -1
                if blocked[u]:
                    continue
                hau, hdu = ha[u], hd[u]
                for off in axial:
                    s = u + off
                    if blocked[s] or s == goal:
                        continue
                    nr = ru + hau + ha[s]
                    if nr < rhs[s]:
                        rhs[s] = nr
                        bp[s] = u
                        gs = g[s]
                        if gs != nr:
                            m = gs if gs < nr else nr
                            dx = xs[s] - sx
                            if dx < 0:
                                dx = -dx
                            dy = ys[s] - sy
                            if dy < 0:
                                dy = -dy
                            h = hax * (dx - dy) + hdg * dy if dx > dy else \
                                hax * (dy - dx) + hdg * dx
                            key = ((m + h + km) << kb) | m
                            qkey[s] = key
                            qkm[s] = km
                            heappush(heap, (key << sb) | s)
                        else:
                            qkey[s] = -1
                for off, sa, sb2 in diagonal:
                    s = u + off
                    if blocked[s] or s == goal or blocked[u + sa] or blocked[u + sb2]:
                        continue
                    nr = ru + hdu + hd[s]
                    if nr < rhs[s]:
                        rhs[s] = nr
                        bp[s] = u
                        gs = g[s]
                        if gs != nr:
                            m = gs if gs < nr else nr
                            dx = xs[s] - sx
                            if dx < 0:
                                dx = -dx
                            dy = ys[s] - sy
                            if dy < 0:
                                dy = -dy
                            h = hax * (dx - dy) + hdg * dy if dx > dy else \
                                hax * (dy - dx) + hdg * dx
                            key = ((m + h + km) << kb) | m
                            qkey[s] = key
                            qkm[s] = km
                            heappush(heap, (key << sb) | s)
                        else:
                            qkey[s] = -1
            else:
                # Underconsistent: raise g to inf and re-derive rhs of those that used u.
                # UpdateVertex is needed only where rhs changed (g did not).
                g_old = gu
                g[u] = inf
                touched = []
                if not blocked[u]:
                    hau, hdu = ha[u], hd[u]
                    for off in axial:
                        s = u + off
                        if blocked[s] or s == goal:
                            continue
                        rs = rhs[s]
                        if rs == g_old + hau + ha[s]:
                            nr = rhs_of(s)
                            if nr != rs:
                                rhs[s] = nr
                                touched.append(s)
                    for off, sa, sb2 in diagonal:
                        s = u + off
                        if blocked[s] or s == goal or blocked[u + sa] or blocked[u + sb2]:
                            continue
                        rs = rhs[s]
                        if rs == g_old + hdu + hd[s]:
                            nr = rhs_of(s)
                            if nr != rs:
                                rhs[s] = nr
                                touched.append(s)
                touched.append(u)
                for s in touched:
                    gs, rs = g[s], rhs[s]
                    if gs == rs:
                        qkey[s] = -1
                        continue
                    m = gs if gs < rs else rs
                    dx = xs[s] - sx
                    if dx < 0:
                        dx = -dx
                    dy = ys[s] - sy
                    if dy < 0:
                        dy = -dy
                    h = hax * (dx - dy) + hdg * dy if dx > dy else hax * (dy - dx) + hdg * dx
                    key = ((m + h + km) << kb) | m
                    if qkey[s] != key:
                        qkey[s] = key
                        qkm[s] = km
                        heappush(heap, (key << sb) | s)
        return True, expansions

    def plan(self, start_xy: tuple[float, float], goal_xy: tuple[float, float]) -> PlanResult:
        """The cheapest 8-connected path from the start's cell to the goal's cell, repairing
        the previous search when only the start moved or the field changed.

        Raises GeometryError / InputError for non-finite or off-map coordinates; blocked
        ends, unreachable goals and an exhausted budget are statuses.
        """
        t0 = time.perf_counter()
        f, lat = self._field, self._lat
        sx, sy = f.locate(*start_xy, what="start")
        gx, gy = f.locate(*goal_xy, what="goal")
        start, goal = lat.pad(sx, sy), lat.pad(gx, gy)
        blocked = lat.blocked
        if blocked[start]:
            return failed(PlanStatus.START_BLOCKED, 0, t0)
        if blocked[goal]:
            return failed(PlanStatus.GOAL_BLOCKED, 0, t0)
        if goal != self._goal:
            self._initialise(start, goal)
        elif start != self._start:
            self._km += lat.heuristic(self._last, start)
            self._last = self._start = start
        self.repaired_cells = len(self._pending)
        if self._pending:
            rhs = self._rhs
            for s in self._pending:
                if s != goal:
                    rhs[s] = self._rhs_of(s)
                self._update_vertex(s)
            self._pending.clear()
        if start == goal:
            return lat.result(f, [start], 0, 0, t0)
        deadline = None if self.budget_s is None else t0 + self.budget_s
        done, expansions = self._compute(deadline, self.max_expansions)
        if not done:
            return failed(PlanStatus.TIMEOUT, expansions, t0)
        if self._rhs[start] >= self._inf:
            return failed(PlanStatus.NO_PATH, expansions, t0)
        cells, units = self._extract(start, goal)
        if cells is None:
            log.error("D* Lite path extraction failed from %d to %d", start, goal)
            return failed(PlanStatus.NO_PATH, expansions, t0)
        if units != self._rhs[start]:
            log.warning("D* Lite path cost %d != rhs(start) %d", units, self._rhs[start])
        return lat.result(f, cells, units, expansions, t0)

    def _extract(self, start: int, goal: int) -> tuple[list[int] | None, int]:
        """Follow ``argmin c(s, s') + g(s')`` from the start to the goal.

        The back-pointer is taken when it attains ``g(s)`` exactly (integers, so the path
        then costs exactly ``g(start)``); otherwise the 8 successors are scanned.
        """
        lat = self._lat
        blocked, ha, hd, g, bp = lat.blocked, lat.ha, lat.hd, self._g, self._bp
        w = lat.W
        cells = [start]
        units = 0
        s = start
        inf = self._inf
        for _ in range(lat.n):
            if s == goal:
                return cells, units
            v = bp[s]
            if v >= 0 and not blocked[v]:
                d = v - s
                if d in (1, -1, w, -w):
                    c = ha[s] + ha[v]
                else:
                    dyw = w if d > 0 else -w
                    c = inf if blocked[s + dyw] or blocked[s + d - dyw] else hd[s] + hd[v]
                if c + g[v] == g[s]:
                    units += c
                    cells.append(v)
                    s = v
                    continue
            best, best_v, best_c = inf, -1, 0
            for off in lat.axial:
                v = s + off
                if not blocked[v]:
                    c = ha[s] + ha[v]
                    if c + g[v] < best:
                        best, best_v, best_c = c + g[v], v, c
            for off, sa, sb in lat.diagonal:
                v = s + off
                if not (blocked[v] or blocked[s + sa] or blocked[s + sb]):
                    c = hd[s] + hd[v]
                    if c + g[v] < best:
                        best, best_v, best_c = c + g[v], v, c
            if best_v < 0:
                return None, 0
            units += best_c
            cells.append(best_v)
            s = best_v
        return None, 0
