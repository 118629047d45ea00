"""RRT-Connect and path shortcutting in one compiled (numba) function.

Two trees in preallocated arrays (``T`` (2, N, n) nodes [rad], ``P`` (2, N) parents): tree 0
grows from the start, tree 1 from every goal at once (each goal is a root). Each iteration
draws a sample (a goal or the start with probability ``goal_bias``, else uniform in the
joint bounds), extends the active tree one step of at most ``step_rad`` towards it and then
greedily connects the other tree to the new node; the trees swap roles every iteration.
Nearest neighbours are found by brute force over the contiguous node array (trees stay
small on the problems a fallback gets). Every edge is checked with the compiled bisection
motion check of :mod:`planner.collision.sweep` inlined; a node is added only with its edge
FREE. The path found is then shortened by random shortcuts between points on the path
(each new edge checked) and a final greedy pass over its vertices.

Randomness is numba's own generator, seeded at entry: a seed gives one path.
"""

# numba compiles only the legacy np.random functions (seeded per call with np.random.seed).
# ruff: noqa: NPY002

from __future__ import annotations

import numpy as np
from numba import njit

from planner.collision.bounds import FREE
from planner.collision.fast import _config_verdict
from planner.collision.sweep import _motion_verdict

OK, NO_GOAL, EXHAUSTED = 0, 1, 2  # kernel outcomes


@njit(cache=True, inline="always")
def _nearest(T, count, a, x):  # type: ignore[no-untyped-def]
    best, arg = np.inf, 0
    n = x.shape[0]
    for i in range(count[a]):
        d = 0.0
        for j in range(n):
            e = T[a, i, j] - x[j]
            d += e * e
        if d < best:
            best, arg = d, i
    return arg, np.sqrt(best)


@njit(cache=True, inline="always")
def _edge_free(rb, ck, qa, qb, check_start, check_end, tight, sc):  # type: ignore[no-untyped-def]
    """The compiled motion check of qa -> qb (n,) [rad]; ``tight``: without the pad (see :func:`_rrt_connect`).

    ck = (obstacles, d_s, tol, hit_margin, pad [m], lever, max_step); sc = (q, S, queue, stats):
    stats[0] += 1 per edge, stats[1] += the samples evaluated.
    """
    origins, axes, cap_frame, cap_a, cap_b, half_len, cap_radius, plane_checked, plane_z, self_pairs = rb
    ob, d_s, tol, hit_margin, lever, max_step = ck[0], ck[1], ck[2], ck[3], ck[5], ck[6]
    q, S, queue, stats = sc
    p = 0.0 if tight else 1.0
    v, _, used, _ = _motion_verdict(origins, axes, cap_frame, cap_a, cap_b, half_len, cap_radius, plane_checked,
                                    plane_z, self_pairs, ob, d_s, tol, hit_margin, p, lever, qa, qb, max_step,
                                    check_start, check_end, q, S, queue)  # fmt: skip
    stats[0] += 1
    stats[1] += used
    return v == FREE


@njit(cache=True, inline="always")
def _padded_free(rb, ck, x, sc):  # type: ignore[no-untyped-def]
    """x (n,) [rad] is FREE with every clearance ``pad`` [m] to spare: no edge from it needs more.

    Along an edge a clearance shrinks by at most rate / (2 n) <= max_step / 2 within half a
    sample spacing (:func:`planner.collision.sweep._rates`), and pad = max_step / 2.
    """
    ob, d_s, tol, hit_margin, pad = ck[0], ck[1], ck[2], ck[3], ck[4]
    S, stats = sc[1], sc[3]
    v, _ = _config_verdict(  # type: ignore[call-arg]
        *rb, ob, d_s, tol, hit_margin, (pad, np.ones(rb[2].shape[0]), np.ones(rb[9].shape[0]), 0.0), x, S
    )
    stats[1] += 1
    return v == FREE


@njit(cache=True)
def _extend(rb, ck, step_rad, T, P, tight, count, a, x, x_tight, sc, new):  # type: ignore[no-untyped-def]
    """One step of tree a towards x (n,): 0 trapped, 1 advanced, 2 reached x; the node goes to ``new``.

    T (2, N, n) nodes, P (2, N) parents, tight (2, N) bool, count (2,); the new node's index
    is count[a] - 1. An edge from a tight node, or reaching x when x is tight (``x_tight``),
    is checked without the pad, and the new node is tight unless :func:`_padded_free`.
    """
    if count[a] >= T.shape[1]:
        return 0
    near, d = _nearest(T, count, a, x)
    reached = d <= step_rad
    f = 1.0 if reached else step_rad / d
    for j in range(x.shape[0]):
        new[j] = T[a, near, j] + f * (x[j] - T[a, near, j])
    unpadded = tight[a, near] or (reached and x_tight)
    if not _edge_free(rb, ck, T[a, near], new, False, not (reached and x_tight), unpadded, sc):
        return 0
    i = count[a]
    T[a, i] = new
    P[a, i] = near
    tight[a, i] = (reached and x_tight) or not _padded_free(rb, ck, new, sc)
    count[a] += 1
    return 2 if reached else 1


@njit(cache=True)
def _trace(T, P, a, i, out, start):  # type: ignore[no-untyped-def]
    """Write tree a's nodes from i back to its root into out[start:], in that order; returns the count."""
    m = 0
    while i >= 0:
        out[start + m] = T[a, i]
        i = P[a, i]
        m += 1
    return m


@njit(cache=True)
def _shortcut(rb, ck, path, m, tries, sc):  # type: ignore[no-untyped-def]
    """Shorten path (>= m + 2, n) [rad] in place (first m rows used); returns the new length.

    ``tries`` random shortcuts between a point a on segment i and a point b on segment j > i
    (the edge a -> b checked with both ends; path[i] -> a and b -> path[j + 1] are parts of
    edges already checked, and with the pad every point of a checked edge is free with the
    unpadded safety distance), then a greedy pass: from each kept vertex, the farthest vertex
    reachable in a straight free motion. Every edge is checked with the pad.
    """
    n = path.shape[1]
    a = np.empty(n)
    b = np.empty(n)
    for _ in range(tries):
        if m < 3:
            break
        i = np.random.randint(0, m - 1)
        j = np.random.randint(0, m - 1)
        if i > j:
            i, j = j, i
        if i == j:
            continue
        u, w = np.random.random(), np.random.random()
        for k in range(n):
            a[k] = path[i, k] + u * (path[i + 1, k] - path[i, k])
            b[k] = path[j, k] + w * (path[j + 1, k] - path[j, k])
        shift = 2 - (j - i)  # path[:i+1], a, b, path[j+1:]: j - i vertices out, 2 in
        if m + shift > path.shape[0]:
            continue
        if not (_padded_free(rb, ck, a, sc) and _padded_free(rb, ck, b, sc)):
            continue
        if not _edge_free(rb, ck, a, b, False, False, False, sc):
            continue
        if shift < 0:
            for k in range(j + 1, m):
                path[k + shift] = path[k]
        elif shift > 0:
            for k in range(m - 1, j, -1):
                path[k + shift] = path[k]
        path[i + 1] = a
        path[i + 2] = b
        m += shift
    keep = 0
    out = 1
    while keep < m - 1:
        nxt = keep + 1
        for j in range(m - 1, keep + 1, -1):
            if _edge_free(rb, ck, path[keep], path[j], False, False, False, sc):
                nxt = j
                break
        path[out] = path[nxt]
        out += 1
        keep = nxt
    return out


@njit(cache=True)
def _rrt_connect(rb, ck, lower, upper, start, goals, step_rad, goal_bias, max_iters, max_nodes, shortcut_tries,
                 straight, seed, path, stats):  # type: ignore[no-untyped-def]  # fmt: skip
    """(outcome, path length m, iterations, nodes) for start (n,) -> any of goals (G, n) [rad].

    ``path`` (2 max_nodes + 4, n) [rad] receives the shortened path in path[:m]; ``stats``
    (2,) int64 counts the edges and the samples checked. The start and the goals are taken as
    free (their caller checked them exactly). Edges are checked with the safety distance and
    the plane and self clearances raised by ``pad`` (ck, see
    :func:`planner.collision.fast._verdict`), except edges leaving a tight node: the start or
    a goal (or a node reached from one) that only the unpadded check finds free. With
    ``straight`` the straight motion to each goal is tried first.
    """
    np.random.seed(seed)
    n = start.shape[0]
    G = goals.shape[0]
    sc = (np.empty(n), np.empty((rb[2].shape[0], 9)), np.empty((256, 2), dtype=np.int64), stats)
    N = max(max_nodes, G + 1)
    T = np.empty((2, N, n))
    P = np.full((2, N), -1, dtype=np.int64)
    tight = np.zeros((2, N), dtype=np.bool_)
    count = np.zeros(2, dtype=np.int64)
    T[0, 0] = start
    tight[0, 0] = not _padded_free(rb, ck, start, sc)
    count[0] = 1
    for g in range(G):
        T[1, g] = goals[g]
        tight[1, g] = not _padded_free(rb, ck, goals[g], sc)
    count[1] = G
    for g in range(G if straight else 0):
        if _edge_free(rb, ck, start, goals[g], False, False, tight[0, 0] or tight[1, g], sc):
            path[0] = start
            path[1] = goals[g]
            return OK, 2, 0, 0
    x = np.empty(n)
    new = np.empty(n)
    a = 0
    for it in range(max_iters):
        x_tight = False
        if np.random.random() < goal_bias:
            if a == 0:
                g = np.random.randint(0, G)
                x[:] = T[1, g]
                x_tight = tight[1, g]
            else:
                x[:] = start
                x_tight = tight[0, 0]
        else:
            for j in range(n):
                x[j] = lower[j] + np.random.random() * (upper[j] - lower[j])
        if _extend(rb, ck, step_rad, T, P, tight, count, a, x, x_tight, sc, new) != 0:
            b = 1 - a
            target = new.copy()
            target_tight = tight[a, count[a] - 1]
            r = 0
            while True:
                r = _extend(rb, ck, step_rad, T, P, tight, count, b, target, target_tight, sc, new)
                if r != 1:
                    break
            if r == 2:
                ia = count[a] - 1
                ib = count[b] - 1  # the node equal to target, reached from tree b
                s_tree, s_node = (a, ia) if a == 0 else (b, ib)
                g_tree, g_node = (b, P[b, ib]) if a == 0 else (a, P[a, ia])
                m0 = _trace(T, P, s_tree, s_node, path, 0)
                path[:m0] = path[:m0][::-1].copy()
                m = m0 + (_trace(T, P, g_tree, g_node, path, m0) if g_node >= 0 else 0)
                m = _shortcut(rb, ck, path, m, shortcut_tries, sc)
                return OK, m, it + 1, count[0] + count[1]
        a = 1 - a
    return EXHAUSTED, 0, max_iters, count[0] + count[1]
