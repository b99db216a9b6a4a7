"""Compiled (numba) kernels of the site roadmap (:mod:`planner.routing.roadmap`): the lattice's
nodes, the table of its edge words, the connections of a leg's ends and the lazy weighted A*.

Conventions as :mod:`planner.routing.kernels`: poses (x_m, y_m, yaw_rad) in the site's local
frame; a segment's code (:func:`segment_code`) is its steering and direction as one number
0..5; a search state is node · 6 + the code of the segment the vehicle arrives on.
"""

from __future__ import annotations

import heapq
import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from planner.routing import kernels as K

__all__ = [
    "connect",
    "cost_to_go_m",
    "join_cost",
    "lattice_nodes",
    "lattice_yaw",
    "primitives",
    "search",
    "segment_code",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@njit(cache=True)
def lattice_yaw(h: int, headings: int, yaw0: float) -> float:  # pragma: no cover - compiled
    """Yaw of heading index ``h``, in (−π, π], rad."""
    yaw = yaw0 + 2.0 * math.pi * h / headings
    while yaw > math.pi:
        yaw -= 2.0 * math.pi
    while yaw <= -math.pi:
        yaw += 2.0 * math.pi
    return yaw


@njit(cache=True)
def lattice_nodes(
    x0: float,
    y0: float,
    step: float,
    nx: int,
    ny: int,
    headings: int,
    yaw0: float,
    vp: FloatArray,
    clear: FloatArray,
    dzdx: FloatArray,
    dzdy: FloatArray,
    circ: FloatArray,
    tdist: FloatArray,
    tneed: FloatArray,
    hitch: FloatArray,
) -> tuple[FloatArray, IntArray, IntArray]:  # pragma: no cover - compiled
    grid = -np.ones((ny, nx, headings), np.int64)
    buf = np.empty((ny * nx * headings, 3))
    cell = np.empty((ny * nx * headings, 3), np.int64)
    n = 0
    for i in range(ny):
        y = y0 + i * step
        for j in range(nx):
            x = x0 + j * step
            for h in range(headings):
                yaw = lattice_yaw(h, headings, yaw0)
                if K.state_valid(x, y, yaw, vp, clear, dzdx, dzdy, circ, tdist, tneed, hitch):
                    grid[i, j, h] = n
                    buf[n, 0], buf[n, 1], buf[n, 2] = x, y, yaw
                    cell[n, 0], cell[n, 1], cell[n, 2] = i, j, h
                    n += 1
    return buf[:n].copy(), cell[:n].copy(), grid


@njit(cache=True)
def segment_code(kind: int | np.int64, length: float) -> int:  # pragma: no cover - compiled
    """Steering and direction of a segment as one number 0..5: (kind + 1)·2 + forward (as
    :func:`~planner.routing.kernels.chain_cost` reads them: a zero length is forward)."""
    return int((kind + 1) * 2 + (1 if length >= 0 else 0))


@njit(cache=True)
def join_cost(
    c_in: int | np.int64, c_out: int | np.int64, cp: FloatArray
) -> float:  # pragma: no cover - compiled
    """The time :func:`~planner.routing.kernels.chain_cost` charges where a segment of code
    ``c_in`` is followed by one of ``c_out``: a cusp, or the steering time its ramp does not
    cover, s."""
    radius = cp[K.C_RADIUS]
    k_in, k_out = (c_in // 2 - 1) / radius, (c_out // 2 - 1) / radius
    d_in, d_out = c_in % 2, c_out % 2
    v_nom = cp[K.C_VMAX] if d_out == 1 else cp[K.C_VREV]
    if k_out != 0.0:
        v_nom = min(v_nom, math.sqrt(cp[K.C_ALAT] * radius))
    dk = abs(k_out - k_in)
    if d_out != d_in:
        return (
            max(2.0 * cp[K.C_SHIFT], dk / cp[K.C_KRATE])
            + cp[K.C_BRAKE]
            + 0.5 * v_nom / cp[K.C_ATHR]
            + 0.5 * v_nom / cp[K.C_ADEC]
        )
    if dk > 1e-12:
        ell = math.sqrt(24.0 * cp[K.C_ALLOW] / dk)
        return max(0.0, dk / cp[K.C_KRATE] - ell / v_nom)
    return 0.0


@njit(cache=True)
def primitives(
    headings: int,
    yaw0: float,
    step: float,
    offs: IntArray,
    cos_cone: float,
    reverse: bool,
    towing: bool,
    cp_flat: FloatArray,
    hazard: FloatArray,
    dzdx: FloatArray,
    dzdy: FloatArray,
) -> tuple[NDArray[np.bool_], FloatArray, IntArray]:  # pragma: no cover - compiled
    """Which offsets each heading connects to, shape (headings, m); each edge's lower bound,
    shape (headings, m, 3) (yaw change −1, 0, +1 step), s: the objective of its motion already
    moving (:func:`~planner.routing.kernels.chain_cost`) on level ground without hazards
    (``cp_flat``), which no slope or hazard lowers; and the codes (:func:`segment_code`) of its
    first and last segments, shape (headings, m, 3, 2). A motion's word does not depend on
    where it starts, only on the relative pose."""
    nq = offs.shape[0]
    allowed = np.zeros((headings, nq), np.bool_)
    lb = np.full((headings, nq, 3), np.inf)
    ends = np.zeros((headings, nq, 3, 2), np.int64)
    kinds = np.empty(5, np.int64)
    lens = np.empty(5)
    for h in range(headings):
        ath = lattice_yaw(h, headings, yaw0)
        ca, sa = math.cos(ath), math.sin(ath)
        for q in range(nq):
            di, dj = offs[q, 0], offs[q, 1]
            along = (dj * ca + di * sa) / math.sqrt(di * di + dj * dj)
            if not (along >= cos_cone or (reverse and -along >= cos_cone)):
                continue
            allowed[h, q] = True
            for dh in range(3):
                bth = lattice_yaw((h + dh - 1 + headings) % headings, headings, yaw0)
                bx, by = dj * step, di * step
                m = K.shortest_word(
                    0.0, 0.0, ath, bx, by, bth, cp_flat[K.C_RADIUS], towing, kinds, lens
                )
                lb[h, q, dh] = K.chain_cost(
                    0.0, 0.0, ath, kinds, lens, m, cp_flat, hazard, dzdx, dzdy, False
                )
                ends[h, q, dh, 0] = segment_code(kinds[0], lens[0])
                ends[h, q, dh, 1] = segment_code(kinds[m - 1], lens[m - 1])
    return allowed, lb, ends


@njit(cache=True)
def connect(
    px: float,
    py: float,
    pth: float,
    outward: bool,
    nodes: FloatArray,
    grid: IntArray,
    x0: float,
    y0: float,
    step: float,
    offs: IntArray,
    towing: bool,
    cp: FloatArray,
    hazard: FloatArray,
    dzdx: FloatArray,
    dzdy: FloatArray,
) -> tuple[IntArray, FloatArray, IntArray]:  # pragma: no cover - compiled
    """The motions from the pose (``outward``: the start, from rest) to the nodes near it, or
    from them to it (the goal, its motion already moving): node numbers, exact objective of
    each motion, and the code (:func:`segment_code`) of its segment at the node (last, outward;
    first, inward), in grid order. Their validity is checked when the search needs them."""
    ny, nx, nh = grid.shape
    ci = round((py - y0) / step)
    cj = round((px - x0) / step)
    cap = (offs.shape[0] + 1) * nh
    out_n = np.empty(cap, np.int64)
    out_c = np.empty(cap)
    out_k = np.empty(cap, np.int64)
    kinds = np.empty(5, np.int64)
    lens = np.empty(5)
    radius = cp[K.C_RADIUS]
    m = 0
    for q in range(-1, offs.shape[0]):
        ii = ci if q < 0 else ci + offs[q, 0]
        jj = cj if q < 0 else cj + offs[q, 1]
        if ii < 0 or ii >= ny or jj < 0 or jj >= nx:
            continue
        for h in range(nh):
            v = grid[ii, jj, h]
            if v < 0:
                continue
            bx, by, bth = nodes[v, 0], nodes[v, 1], nodes[v, 2]
            out_n[m] = v
            if outward:
                w = K.shortest_word(px, py, pth, bx, by, bth, radius, towing, kinds, lens)
                out_c[m] = K.chain_cost(px, py, pth, kinds, lens, w, cp, hazard, dzdx, dzdy, True)
                out_k[m] = segment_code(kinds[w - 1], lens[w - 1])
            else:
                w = K.shortest_word(bx, by, bth, px, py, pth, radius, towing, kinds, lens)
                out_c[m] = K.chain_cost(bx, by, bth, kinds, lens, w, cp, hazard, dzdx, dzdy, False)
                out_k[m] = segment_code(kinds[0], lens[0])
            m += 1
    return out_n[:m].copy(), out_c[:m].copy(), out_k[:m].copy()


@njit(cache=True)
def cost_to_go_m(
    v: int | np.int64,
    nodes: FloatArray,
    hcache: FloatArray,
    gx: float,
    gy: float,
    gth: float,
    radius: float,
    towing: bool,
    kinds: IntArray,
    lens: FloatArray,
) -> float:  # pragma: no cover - compiled
    """Length of the shortest Reeds–Shepp (Dubins) motion node v → goal, m (memoised per
    query): no path is shorter, so at top speed it bounds the cost to go from below."""
    d = hcache[v]
    if math.isnan(d):
        m = K.shortest_word(
            nodes[v, 0], nodes[v, 1], nodes[v, 2], gx, gy, gth, radius, towing, kinds, lens
        )
        d = 0.0
        for q in range(m):
            d += abs(lens[q])
        hcache[v] = d
    return d


@njit(cache=True)
def search(
    nodes: FloatArray,
    cell: IntArray,
    grid: IntArray,
    offs: IntArray,
    allowed: NDArray[np.bool_],
    lb: FloatArray,
    ends: IntArray,
    memo_cost: FloatArray,
    memo_ok: NDArray[np.int8],
    counts: IntArray,
    s_nodes: IntArray,
    s_cost: FloatArray,
    s_code: IntArray,
    g_nodes: IntArray,
    g_cost: FloatArray,
    g_code: IntArray,
    sx: float,
    sy: float,
    sth: float,
    gx: float,
    gy: float,
    gth: float,
    towing: bool,
    cp: FloatArray,
    hazard: FloatArray,
    dzdx: FloatArray,
    dzdy: FloatArray,
    vp: FloatArray,
    clear: FloatArray,
    tdx: FloatArray,
    tdy: FloatArray,
    circ: FloatArray,
    tdist: FloatArray,
    tneed: FloatArray,
    hitch: FloatArray,
    weight: float,
) -> IntArray:  # pragma: no cover - compiled
    """Lazy weighted A* (Cohen et al.'s LWA*, heuristic × ``weight``) over states (node, code of the
    segment the vehicle arrives on): the node chain of the cheapest path start → s_nodes[k]
    → lattice edges → g_nodes[k] → goal; empty if none. A path's cost is its exact objective
    (:func:`~planner.routing.kernels.waypoints_cost`): each motion's own objective already
    moving, plus what each join between two motions costs (:func:`join_cost`: a cusp, a steering
    step), which the state carries.

    An edge enters the queue at its lower bound (``lb`` + its join); when it comes out, its
    exact objective is looked up or computed (``memo_cost``, NaN: not yet) and, if higher, it
    goes back in at that cost; when it comes out at its exact cost, its validity is looked up
    or checked (``memo_ok``: 0 not yet, 1 valid, 2 not). What the memo knows changes only the
    work, never the order in which entries come out, so the path found does not depend on which
    legs were searched before. Heuristic: the length of the shortest Reeds–Shepp (Dubins)
    motion to the goal at top speed (consistent: the shortest motion obeys the triangle
    inequality, and no motion is faster), times ``weight`` (≥ 1: the chain found costs at most
    ``weight`` × the lattice's cheapest).
    """
    n = nodes.shape[0]
    ny, nx, nh = grid.shape
    nq = offs.shape[0]
    ns = 6 * n  # states: node · 6 + code
    inv_v = weight / cp[K.C_VMAX]
    radius = cp[K.C_RADIUS]
    hcache = np.full(n, np.nan)
    kinds = np.empty(5, np.int64)
    lens = np.empty(5)
    closed = np.zeros(ns, np.bool_)
    dist = np.full(ns, np.inf)
    # the lowest g of an entry in the queue whose edge is known exactly and valid: such an
    # entry closes its state when it comes out (unless another did first), so an entry of
    # the same state with a higher g can never be the one that does, and is not pushed
    sure = np.full(ns, np.inf)
    prev = -np.ones(ns, np.int64)
    # entries (f, g, state, parent state, slot): state ns is the goal; slot ≥ 0 a lattice
    # edge, −2 − k the k-th start (state ≥ 0) or goal (state ns) connection
    heap = [(0.0, 0.0, np.int64(0), np.int64(0), np.int64(0))]
    heap.pop()
    for k in range(s_nodes.shape[0]):
        v = s_nodes[k]
        hv = cost_to_go_m(v, nodes, hcache, gx, gy, gth, radius, towing, kinds, lens) * inv_v
        st = np.int64(6 * v + s_code[k])
        heapq.heappush(heap, (s_cost[k] + hv, s_cost[k], st, np.int64(-1), np.int64(-2 - k)))
    # an end with no valid connection joins nothing: say so before searching the whole lattice
    # (the first valid one ends each check; the search checks its connections again, lazily)
    for k in range(g_nodes.shape[0] + 1):
        if k == g_nodes.shape[0]:
            return np.zeros(0, np.int64)
        b = nodes[g_nodes[k]]
        if K.motion_valid(
            b[0], b[1], b[2], gx, gy, gth, vp, clear, tdx, tdy, circ, tdist, tneed, hitch
        ):
            break
    for k in range(s_nodes.shape[0] + 1):
        if k == s_nodes.shape[0]:
            return np.zeros(0, np.int64)
        b = nodes[s_nodes[k]]
        if K.motion_valid(
            sx, sy, sth, b[0], b[1], b[2], vp, clear, tdx, tdy, circ, tdist, tneed, hitch
        ):
            break
    goal_of = -np.ones(n, np.int64)  # the goal connection of each node (nodes are unique)
    for k in range(g_nodes.shape[0]):
        if goal_of[g_nodes[k]] < 0:
            goal_of[g_nodes[k]] = k
    while heap:
        _f, g, st, ust, slot = heapq.heappop(heap)
        if st == ns:  # the goal, from state ust
            b = nodes[ust // 6]
            if not K.motion_valid(
                b[0], b[1], b[2], gx, gy, gth, vp, clear, tdx, tdy, circ, tdist, tneed, hitch
            ):
                continue
            chain = []
            back = ust
            while back >= 0:
                chain.append(back // 6)
                back = prev[back]
            out = np.empty(len(chain), np.int64)
            for k in range(len(chain)):
                out[k] = chain[len(chain) - 1 - k]
            return out
        if closed[st]:
            continue
        v = st // 6
        if slot <= -2:
            b = nodes[v]
            if not K.motion_valid(
                sx, sy, sth, b[0], b[1], b[2], vp, clear, tdx, tdy, circ, tdist, tneed, hitch
            ):
                continue
        else:
            u = ust // 6
            c = memo_cost[slot]
            if math.isnan(c):
                nw = K.shortest_word(
                    nodes[u, 0],
                    nodes[u, 1],
                    nodes[u, 2],
                    nodes[v, 0],
                    nodes[v, 1],
                    nodes[v, 2],
                    radius,
                    towing,
                    kinds,
                    lens,
                )
                c = K.chain_cost(
                    nodes[u, 0],
                    nodes[u, 1],
                    nodes[u, 2],
                    kinds,
                    lens,
                    nw,
                    cp,
                    hazard,
                    dzdx,
                    dzdy,
                    False,
                )
                memo_cost[slot] = c
                counts[2] += 1
            r = slot // 3
            hu, qq, dq = cell[u, 2], r % nq, slot % 3
            gt = dist[ust] + join_cost(ust % 6, ends[hu, qq, dq, 0], cp) + c
            if gt > g:
                # back in at its exact cost, as it would have gone in had that been known
                hv = (
                    cost_to_go_m(v, nodes, hcache, gx, gy, gth, radius, towing, kinds, lens) * inv_v
                )
                heapq.heappush(heap, (gt + hv, gt, st, ust, slot))
                continue
            g = gt
            if memo_ok[slot] == 0:
                ok = K.motion_valid(
                    nodes[u, 0],
                    nodes[u, 1],
                    nodes[u, 2],
                    nodes[v, 0],
                    nodes[v, 1],
                    nodes[v, 2],
                    vp,
                    clear,
                    tdx,
                    tdy,
                    circ,
                    tdist,
                    tneed,
                    hitch,
                )
                memo_ok[slot] = 1 if ok else 2
                counts[1] += 1
            if memo_ok[slot] == 2:
                continue
        closed[st] = True
        counts[0] += 1
        dist[st] = g
        prev[st] = ust
        code = st % 6
        k = goal_of[v]
        if k >= 0:
            t = g + join_cost(code, g_code[k], cp) + g_cost[k]
            heapq.heappush(heap, (t, t, np.int64(ns), st, np.int64(-2 - k)))
        i, j, h = cell[v, 0], cell[v, 1], cell[v, 2]
        for q in range(nq):
            if not allowed[h, q]:
                continue
            ii, jj = i + offs[q, 0], j + offs[q, 1]
            if ii < 0 or ii >= ny or jj < 0 or jj >= nx:
                continue
            for dh in range(3):
                w = grid[ii, jj, (h + dh - 1 + nh) % nh]
                if w < 0:
                    continue
                sw = np.int64(6 * w + ends[h, q, dh, 1])
                if closed[sw]:
                    continue
                sl = (v * nq + q) * 3 + dh
                # what the memo knows changes only the work, not the result: an edge known
                # invalid would be dropped when it came out, one known exactly would come
                # back in at that cost (the same entry) after coming out at its bound
                if memo_ok[sl] == 2:
                    continue
                c = memo_cost[sl]
                known = not math.isnan(c)
                edge = c if known else lb[h, q, dh]
                gw = g + join_cost(code, ends[h, q, dh, 0], cp) + edge
                if gw > sure[sw]:
                    continue
                if known and memo_ok[sl] == 1 and gw < sure[sw]:
                    sure[sw] = gw
                hw = (
                    cost_to_go_m(w, nodes, hcache, gx, gy, gth, radius, towing, kinds, lens) * inv_v
                )
                heapq.heappush(heap, (gw + hw, gw, sw, st, np.int64(sl)))
    return np.zeros(0, np.int64)
