"""T-D* Lite: D* Lite (Koenig & Likhachev, AAAI 2002, the optimised version of Fig. 4) on the
memory-weighted 8-connected lattice of :mod:`tacplan.planners.costs`.

D* Lite searches backward from the goal, so when the robot moves the search tree stays valid;
the heuristic's shift is folded into ``k_m`` (``k_m += h(s_last, s_start)``) instead of
re-keying the queue. :meth:`DStarLitePlanner.update` takes the cells whose costs changed —
given by the caller (:meth:`CostField.updated` reports them exactly, from the world model's
change list) or, failing that, from a diff against the last field it saw — and marks only
them and their 8 neighbours (the vertices whose incident edges changed — an edge also
changes when a cell it passes between becomes lethal); the next
:meth:`~DStarLitePlanner.plan` recomputes their ``rhs`` and repairs from there.

Keys are ``[min(g, rhs) + h(s_start, s) + k_m ; min(g, rhs)]``. All costs are integers (the
lattice's quantised units), so keys compare exactly: float keys with √2 costs gave wrong
paths in 15 % of random replans (REFERENCE.md). A key and its vertex are packed into one int
(``((k1 << KB) | k2) << SB | s``) so the heap compares plain ints; stale heap entries are
dropped lazily: an entry is current when its ``k1`` is the vertex's ``qk1`` (−1 when not
queued) and its ``k2`` is the vertex's ``min(g, rhs)`` (which every change of ``g`` or
``rhs`` re-keys, so the current entry always carries it).

**Back-pointers.** ``bp[s]`` is a successor attaining ``rhs[s]`` — every write of ``rhs``
writes it, and every change of an edge of ``s`` or of ``g(bp[s])`` re-derives ``rhs[s]`` —
so when ``g(u)`` rises only the predecessors with ``bp = u`` can lose their ``rhs``: the
others (ties through another successor are common on a grid) are skipped without a scan.

**Path extraction** follows ``argmin c(s, s') + g(s')`` from the start. It is lazy: the
previous path's tail is kept from the first cell after which no ``g`` and no edge changed
(the cells expanded or repaired since are recorded), so a repair re-walks only the cells
from the robot to where the new path rejoins the old one. The reused tail's cost is its
first cell's ``g``; the total is checked against ``rhs(start)`` and a mismatch falls back
to a full walk.

State lives in flat ``array('q')`` arrays (no per-cell Python objects for the garbage
collector to walk); the heuristic is one table look-up
(:meth:`~tacplan.planners.costs.Lattice.heuristic_table`). The heuristic is the octile
distance shrunk by 2^-16 (consistent, a metric, so ``k_m`` stays a valid correction), which
breaks f-ties toward the robot as A* does.
"""

from __future__ import annotations

import logging
import time
from array import array
from heapq import heappop, heappush

import numpy as np

from tacplan.errors import InputError
from tacplan.planners.costs import CostField, Lattice, check_budget, failed
from tacplan.types import PlanResult, PlanStatus

log = logging.getLogger(__name__)

_CHECK_EVERY = 1024  # expansions between budget checks
_KB = 60  # bits of the second key component (a 400² search's heap entries fit 4 digits)
_INF = 1 << 60  # g / rhs of unreached cells; finite costs stay below 2^59 (_check_range)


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
        self.repaired_cells = 0  # cells whose rhs the last query recomputed from a change
        self._field = field
        self._adopt_lattice(field)

    @property
    def field(self) -> CostField:
        """The cost field the search state refers to."""
        return self._field

    def _adopt_lattice(self, field: CostField) -> None:
        """Build the lattice and heuristic table of a new geometry; forget the search."""
        self._lat = Lattice(field)
        self._vc, self._htab, self._hoff = self._lat.heuristic_table()
        self._top = 1
        self._check_range()
        self._goal = -1
        self._start = self._last = -1
        self._km = 0
        self._pending: set[int] = set()  # rescan rhs (an edge may have got cheaper)
        self._pending_dearer: set[int] = set()  # only dearer edges: check bp's edge first
        self._forget_path()

    def _forget_path(self) -> None:
        self._path: list[int] | None = None
        self._path_at: dict[int, int] = {}
        self._exact_from = 0
        self._dirty: list[int] = []

    def _check_range(self, changed: np.ndarray | None = None) -> None:
        """Refuse costs whose path sums could reach ``_INF`` or overflow the key packing."""
        hd = self._field.half_diag_q
        top = int(hd.max()) if changed is None else int(hd.reshape(-1)[changed].max())
        self._top = max(self._top, top)  # hd >= ha; a running upper bound
        bound = self._lat.n * 2 * self._top
        if bound.bit_length() >= _KB:
            raise InputError("cost field costs too large for D* Lite's key packing "
                             f"(bound {bound:.3g} units); lower memory_weight/unknown_cost")

    def update(self, field: CostField, changed: np.ndarray | None = None) -> None:
        """Adopt a new version of the cost field, marking only its changed cells for repair.

        ``changed``: flat (unpadded, row-major) indices of every cell whose cost or
        lethality may differ from the field this planner last saw — what
        :meth:`CostField.updated` returns; listing unchanged cells is harmless, omitting a
        changed one is not. ``None`` diffs the two fields (O(cells), vectorised). The
        bookkeeping is O(changed); the repair itself runs in the next :meth:`plan`. A
        different geometry resets the search. Raises InputError for indices off the grid.
        """
        if field.geometry != self._field.geometry:
            self._field = field
            self._adopt_lattice(field)
            return
        if changed is None:
            changed = field.changed_cells(self._field)
        else:
            changed = np.asarray(changed, dtype=np.int64).ravel()
            size = field.geometry.size
            if changed.size and (changed.min() < 0 or changed.max() >= size):
                raise InputError(f"changed cells must be flat indices in [0, {size})")
        self._field = field
        if changed.size == 0:
            return
        lat = self._lat
        self._check_range(changed)
        if self._goal < 0:
            lat.apply(field, changed)
            return
        pad = lat.padded_of_flat(changed).tolist()
        ha, hd = lat.ha, lat.hd
        before = [(ha[p], hd[p]) for p in pad]
        lat.apply(field, changed)
        w = lat.W
        offs = (0, 1, -1, w, -w, w + 1, w - 1, -w + 1, -w - 1)
        full, dearer = self._pending, self._pending_dearer
        for p, (a, d) in zip(pad, before, strict=True):
            # Only dearer (or newly blocked: BLOCKED_Q is the largest cost) edges around p:
            # a neighbour keeps its rhs when its back-pointer edge kept its cost.
            into = dearer if ha[p] >= a and hd[p] >= d else full
            into.update([p + o for o in offs])  # the padding keeps them in range

    # -- D* Lite --------------------------------------------------------------------------

    def _initialise(self, start: int, goal: int) -> None:
        n = self._lat.n
        self._g = array("q", [_INF]) * n
        self._rhs = array("q", [_INF]) * n
        self._qk1 = array("q", [-1]) * n
        self._bp = array("q", [-1]) * n
        self._qkm = array("q", [0]) * n
        self._km = 0
        self._goal = goal
        self._start = self._last = start
        self._sb = n.bit_length()
        self._rhs[goal] = 0
        self._pending_dearer.clear()
        k1 = self._h(start, goal)
        self._qk1[goal] = k1
        self._heap = [(k1 << _KB) << self._sb | goal]
        self._pending.clear()
        self._forget_path()
        self._fresh = True  # the next search is the first: _compute_fresh

    def _h(self, a: int, b: int) -> int:
        """The octile lower bound between padded cells (the lattice's heuristic)."""
        return self._htab[self._vc[b] - self._vc[a] + self._hoff]

    def _rhs_of(self, s: int) -> int:
        """``min over successors s' of c(s, s') + g(s')`` (inf when s is blocked); records
        the minimising successor in the back-pointer ``bp[s]``."""
        if self._lat.blocked[s]:
            self._bp[s] = -1
            return _INF
        return _rhs_scan(s, self._lat, self._g, self._bp)

    def _update_vertex(self, s: int) -> None:
        gs, rs = self._g[s], self._rhs[s]
        if gs != rs:
            m = gs if gs < rs else rs
            k1 = m + self._h(self._start, s) + self._km
            if self._qk1[s] != k1:
                self._qk1[s] = k1
                self._qkm[s] = self._km
                heappush(self._heap, (((k1 << _KB) | m) << self._sb) | s)
        else:
            self._qk1[s] = -1

    def _compute_fresh(self, deadline: float | None,
                       max_exp: int | None) -> tuple[bool, int]:
        """The first ComputeShortestPath after :meth:`_initialise`, specialised.

        Nothing is underconsistent yet and ``k_m = 0``, so this is the paper's loop with the
        branches that cannot run removed: every vertex is expanded once, overconsistent
        (``g = ∞ → rhs``); ``rhs`` only drops, so a heap entry is current exactly when its
        ``k2`` equals the vertex's ``rhs`` (a settled vertex is never improved: the
        heuristic is consistent). ``qk1`` is not kept during the loop: on exit the
        current entries left in the heap get theirs, so the general loop takes over from
        an identical state. Returns (finished, expansions).
        """
        lat = self._lat
        blocked, ha, hd = lat.blocked, lat.ha, lat.hd
        w = lat.W
        wp, wm = w + 1, w - 1
        g, rhs, bp, heap = self._g, self._rhs, self._bp, self._heap
        vc, htab = self._vc, self._htab
        start, sb = self._start, self._sb
        hb = self._hoff - vc[start]
        kb = _KB
        mask = (1 << sb) - 1
        kmask = (1 << kb) - 1
        expansions = 0
        check_at = _CHECK_EVERY
        finished = True
        while heap:
            top = heappop(heap)
            u = top & mask
            kold = top >> sb
            ru = rhs[u]
            if kold & kmask != ru:
                continue  # superseded by a lower rhs
            rs = rhs[start]
            if kold >= ((rs << kb) | rs):  # key(start) = [rhs(start); rhs(start)]
                heappush(heap, top)
                break
            expansions += 1
            if expansions >= check_at:
                check_at += _CHECK_EVERY
                if (deadline is not None and time.perf_counter() > deadline) or \
                        (max_exp is not None and expansions > max_exp):
                    heappush(heap, top)
                    finished = False
                    break
            g[u] = ru
            if blocked[u]:
                continue
            hau = ru + ha[u]
            for s in (u + 1, u - 1, u + w, u - w):
                nr = hau + ha[s]  # a blocked s costs BLOCKED_Q: never below its rhs
                if nr < rhs[s]:
                    rhs[s] = nr
                    bp[s] = u
                    heappush(heap, ((((nr + htab[vc[s] + hb]) << kb) | nr) << sb) | s)
            be, bw, bn, bs = blocked[u + 1], blocked[u - 1], blocked[u + w], blocked[u - w]
            hdu = ru + hd[u]
            if not (be or bn):
                s = u + wp
                nr = hdu + hd[s]
                if nr < rhs[s]:
                    rhs[s] = nr
                    bp[s] = u
                    heappush(heap, ((((nr + htab[vc[s] + hb]) << kb) | nr) << sb) | s)
            if not (bw or bn):
                s = u + wm
                nr = hdu + hd[s]
                if nr < rhs[s]:
                    rhs[s] = nr
                    bp[s] = u
                    heappush(heap, ((((nr + htab[vc[s] + hb]) << kb) | nr) << sb) | s)
            if not (be or bs):
                s = u - wm
                nr = hdu + hd[s]
                if nr < rhs[s]:
                    rhs[s] = nr
                    bp[s] = u
                    heappush(heap, ((((nr + htab[vc[s] + hb]) << kb) | nr) << sb) | s)
            if not (bw or bs):
                s = u - wp
                nr = hdu + hd[s]
                if nr < rhs[s]:
                    rhs[s] = nr
                    bp[s] = u
                    heappush(heap, ((((nr + htab[vc[s] + hb]) << kb) | nr) << sb) | s)
        qk1, inf = self._qk1, _INF
        for e in heap:  # hand the queue to the general loop: mark the current entries
            v = e & mask
            k = e >> sb
            if k & kmask == rhs[v] and g[v] == inf:
                qk1[v] = k >> kb
        self._fresh = False
        return finished, expansions

    def _compute(self, deadline: float | None, max_exp: int | None) -> tuple[bool, int]:
        """ComputeShortestPath (Fig. 4 of the paper, optimised); returns (finished,
        expansions). The 8 relaxations are unrolled: an edge into a blocked cell costs
        ``BLOCKED_Q`` (never an improvement), so only diagonals test their side cells."""
        lat = self._lat
        blocked, ha, hd = lat.blocked, lat.ha, lat.hd
        w = lat.W
        wp, wm = w + 1, w - 1
        g, rhs, qk1, qkm, bp, heap = (self._g, self._rhs, self._qk1, self._qkm, self._bp,
                                      self._heap)
        vc, htab = self._vc, self._htab
        start, km, sb = self._start, self._km, self._sb
        hb = self._hoff - vc[start]  # h(start, s) = htab[vc[s] + hb]
        kb = _KB
        mask = (1 << sb) - 1
        kmask = (1 << kb) - 1
        inf = _INF
        mark = self._dirty.append
        around = (1, -1, w, -w, wp, wm, -wm, -wp)

        # Default arguments, not a closure: closed-over names would slow the whole loop.
        def relax(s: int, nr: int, u: int, rhs=rhs, bp=bp, g=g, qk1=qk1, qkm=qkm,
                  heap=heap, htab=htab, vc=vc, hb=hb, km=km, kb=kb, sb=sb) -> None:
            """rhs(s) drops to nr through u: record it and re-key s."""
            rhs[s] = nr
            bp[s] = u
            gs = g[s]
            if gs != nr:
                m = gs if gs < nr else nr
                k = m + htab[vc[s] + hb] + km
                qk1[s] = k
                qkm[s] = km
                heappush(heap, (((k << kb) | m) << sb) | s)
            else:
                qk1[s] = -1

        expansions = 0
        check_at = _CHECK_EVERY
        gs0 = rs0 = -1
        kstart = 0
        while heap:
            top = heappop(heap)
            u = top & mask
            kold = top >> sb
            k1 = kold >> kb
            if qk1[u] != k1:
                continue  # stale: the vertex was re-keyed or left the queue
            gu, ru = g[u], rhs[u]
            mu = gu if gu < ru else ru
            if kold & kmask != mu:
                continue  # stale with an equal k1
            gs, rs = g[start], rhs[start]
            if gs != gs0 or rs != rs0:
                gs0, rs0 = gs, rs
                ms = gs if gs < rs else rs
                kstart = ((ms + km) << kb) | ms
            if kold >= kstart and rs <= gs:
                heappush(heap, top)
                break
            if qkm[u] != km:
                # Queued before the start last moved: the key may be a stale lower bound.
                knew = mu + htab[vc[u] + hb] + km
                qkm[u] = km
                if k1 < knew:
                    qk1[u] = knew
                    heappush(heap, (((knew << kb) | mu) << sb) | u)
                    continue
            expansions += 1
            if expansions >= check_at:
                check_at += _CHECK_EVERY
                if (deadline is not None and time.perf_counter() > deadline) or \
                        (max_exp is not None and expansions > max_exp):
                    heappush(heap, top)
                    return False, expansions
            mark(u)  # g(u) changes: the cached path is invalid through u
            if gu > ru:
                # Overconsistent: settle u and relax its predecessors (optimised rhs update).
                g[u] = ru
                qk1[u] = -1
                if blocked[u]:
                    continue
                hau = ru + ha[u]
                s = u + 1
                nr = hau + ha[s]
                if nr < rhs[s]:
                    relax(s, nr, u)
                s = u - 1
                nr = hau + ha[s]
                if nr < rhs[s]:
                    relax(s, nr, u)
                s = u + w
                nr = hau + ha[s]
                if nr < rhs[s]:
                    relax(s, nr, u)
                s = u - w
                nr = hau + ha[s]
                if nr < rhs[s]:
                    relax(s, nr, u)
                be, bw, bn, bs = blocked[u + 1], blocked[u - 1], blocked[u + w], blocked[u - w]
                hdu = ru + hd[u]
                if not (be or bn):
                    s = u + wp
                    nr = hdu + hd[s]
                    if nr < rhs[s]:
                        relax(s, nr, u)
                if not (bw or bn):
                    s = u + wm
                    nr = hdu + hd[s]
                    if nr < rhs[s]:
                        relax(s, nr, u)
                if not (be or bs):
                    s = u - wm
                    nr = hdu + hd[s]
                    if nr < rhs[s]:
                        relax(s, nr, u)
                if not (bw or bs):
                    s = u - wp
                    nr = hdu + hd[s]
                    if nr < rhs[s]:
                        relax(s, nr, u)
            else:
                # Underconsistent: raise g to inf; only predecessors whose rhs came through
                # u (bp = u) can change. A blocked u's predecessors were repaired in plan().
                g[u] = inf
                if not blocked[u]:
                    for off in around:
                        s = u + off
                        if bp[s] != u:
                            continue
                        rs = rhs[s]
                        nr = _rhs_scan(s, lat, g, bp)
                        if nr == rs:
                            continue  # a tie through another successor
                        rhs[s] = nr
                        gs = g[s]
                        if gs == nr:
                            qk1[s] = -1
                            continue
                        m = gs if gs < nr else nr
                        k = m + htab[vc[s] + hb] + km
                        if qk1[s] != k or (gs if gs < rs else rs) != m:  # the key changed
                            qk1[s] = k
                            qkm[s] = km
                            heappush(heap, (((k << kb) | m) << sb) | s)
                if ru < inf:
                    k = ru + htab[vc[u] + hb] + km
                    qk1[u] = k
                    qkm[u] = km
                    heappush(heap, (((k << kb) | ru) << sb) | u)
                else:
                    qk1[u] = -1
        return True, expansions

    def plan(self, start_xy: tuple[float, float], goal_xy: tuple[float, float]) -> PlanResult:
        """The cheapest 8-connected path from the start's cell to the goal's cell, repairing
        the previous search when only the start moved or the field changed.

        Raises GeometryError / InputError for non-finite or off-map coordinates; blocked
        ends, unreachable goals and an exhausted budget are statuses.
        """
        t0 = time.perf_counter()
        f, lat = self._field, self._lat
        start, goal, refused = lat.ends(f, start_xy, goal_xy, t0)
        if refused is not None:
            return refused
        if goal != self._goal:
            self._initialise(start, goal)
        elif start != self._start:
            self._km += self._h(self._last, start)
            self._last = self._start = start
        self.repaired_cells = self._repair_changed(goal)
        if start == goal:
            return lat.result(f, [start], 0, 0, t0)
        deadline = None if self.budget_s is None else t0 + self.budget_s
        compute = self._compute_fresh if self._fresh else self._compute
        done, expansions = compute(deadline, self.max_expansions)
        if not done:
            return failed(PlanStatus.TIMEOUT, expansions, t0)
        best = self._rhs[start]
        if best >= _INF:
            return failed(PlanStatus.NO_PATH, expansions, t0)
        cells, units = self._extract(start, goal, reuse=True)
        if cells is not None and units != best:
            log.debug("D* Lite reused path tail cost %d != rhs(start) %d; full walk",
                      units, best)
            cells, units = self._extract(start, goal, reuse=False)
        if cells is None:
            log.error("D* Lite path extraction failed from %d to %d", start, goal)
            self._forget_path()
            return failed(PlanStatus.NO_PATH, expansions, t0)
        if units != best:
            log.warning("D* Lite path cost %d != rhs(start) %d", units, best)
        return lat.result(f, cells, units, expansions, t0)

    def _repair_changed(self, goal: int) -> int:
        """UpdateVertex for the vertices whose edges changed since the last query; returns
        how many there were. Around cells whose costs only rose, a vertex whose
        back-pointer edge kept its cost keeps its rhs (the minimum still attains it; every
        other edge only got dearer) and is skipped without a scan."""
        full, dearer = self._pending, self._pending_dearer
        if not full and not dearer:
            return 0
        lat = self._lat
        blocked, ha, hd, w = lat.blocked, lat.ha, lat.hd, lat.W
        g, rhs, bp = self._g, self._rhs, self._bp
        for s in dearer:
            if s in full or s == goal:
                continue
            v = bp[s]
            if v < 0:
                continue  # rhs = inf already; dearer edges cannot lower it
            if not blocked[s]:
                d = v - s
                if d in (1, -1, w, -w):
                    c = ha[s] + ha[v]
                else:
                    dyw = w if d > 0 else -w
                    c = _INF if blocked[s + dyw] or blocked[s + d - dyw] else hd[s] + hd[v]
                if c + g[v] == rhs[s]:
                    continue
            rhs[s] = self._rhs_of(s)
            self._update_vertex(s)
        for s in full:
            if s != goal:
                rhs[s] = self._rhs_of(s)
            self._update_vertex(s)
        full |= dearer
        self._dirty.extend(full)  # their edges changed: the cached path is invalid there
        n = len(full)
        full.clear()
        dearer.clear()
        return n

    def _extract(self, start: int, goal: int, *, reuse: bool) -> tuple[list[int] | None, int]:
        """Follow ``argmin c(s, s') + g(s')`` from the start to the goal; with ``reuse``,
        join the previous path's still-valid tail (see the module doc).

        The back-pointer is taken when it attains ``g(s)`` exactly (integers, so that step
        is an exact descent); otherwise the 8 successors are scanned. Records the path, the
        index from which every step is an exact descent, and clears the change record.
        """
        lat = self._lat
        blocked, ha, hd, g, bp = lat.blocked, lat.ha, lat.hd, self._g, self._bp
        w = lat.W
        old, at, cut = self._path, self._path_at, self._exact_from
        if reuse and old is not None:
            for c in self._dirty:  # old[j] stays joinable when j >= cut
                j = at.get(c)
                if j is not None and j >= cut:
                    cut = j + 1
        else:
            at = {}
        cells = [start]
        units = 0
        exact_from = 0
        s = start
        inf = _INF
        found = False
        for _ in range(lat.n):
            if s == goal:
                found = True
                break
            j = at.get(s)
            if j is not None and j >= cut:
                cells.extend(old[j + 1:])
                units += g[s]
                found = True
                break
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
            if best != g[s]:
                exact_from = len(cells)  # this step is not an exact descent
            units += best_c
            cells.append(best_v)
            s = best_v
        if not found:
            return None, 0
        self._path = cells
        self._path_at = dict(zip(cells, range(len(cells)), strict=True))
        self._exact_from = exact_from
        self._dirty = []
        return cells, units


def _rhs_scan(s: int, lat: Lattice, g: array, bp: array) -> int:
    """``min c(s, s') + g(s')`` over the successors of a free cell ``s``; sets ``bp[s]`` to
    the argmin (−1 and ``_INF`` when none is reachable). Edges into blocked cells cost
    ``BLOCKED_Q`` and so never win; diagonals also need both side cells free."""
    blocked, ha, hd, w = lat.blocked, lat.ha, lat.hd, lat.W
    best, arg = _INF, -1
    has = ha[s]
    for v in (s + 1, s - 1, s + w, s - w):
        c = has + ha[v] + g[v]
        if c < best:
            best, arg = c, v
    be, bw, bn, bs = blocked[s + 1], blocked[s - 1], blocked[s + w], blocked[s - w]
    hds = hd[s]
    if not (be or bn):
        v = s + w + 1
        c = hds + hd[v] + g[v]
        if c < best:
            best, arg = c, v
    if not (bw or bn):
        v = s + w - 1
        c = hds + hd[v] + g[v]
        if c < best:
            best, arg = c, v
    if not (be or bs):
        v = s - w + 1
        c = hds + hd[v] + g[v]
        if c < best:
            best, arg = c, v
    if not (bw or bs):
        v = s - w - 1
        c = hds + hd[v] + g[v]
        if c < best:
            best, arg = c, v
    bp[s] = arg
    return best
