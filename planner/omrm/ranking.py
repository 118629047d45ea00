"""The RMSE ranking of Algorithm 1: joint angles moved near the current configuration, the
RMSE of every candidate, and the candidates handed out in the strict order (RMSE, index).

The literal algorithm sorts all C candidates; OMRM only needs the first few in the usual case and an unknown number in the hard one, so
:class:`LazyRanking` distributes the keys once into monotone buckets (O(C)) and sorts a
bucket only when the walk down the ranking reaches it. The order is exactly that of a
stable argsort of the keys (ties broken by index; infinite keys are never handed out),
which tests/test_omrm.py checks. :func:`select_next` (a bounded heap, or an introselect for
large k) hands out the next k in the same order.

Angles: every joint is moved to the 2 pi-equivalent angle nearest the current one that lies
within the joint limits (a candidate with no such angle gets an infinite key); joints beyond
the candidates' columns (theta6) are kept from the current configuration.

Units: [rad].
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

TWO_PI = 2.0 * math.pi


@njit(cache=True, inline="always")
def _nearest(v, ref, lo, hi):  # type: ignore[no-untyped-def]
    """The 2 pi-equivalent of v nearest ref that lies in [lo, hi] (NaN when none does).

    Written without data-dependent branches (a third of the candidates wrap).
    """
    d = v - ref
    d -= TWO_PI * (int(d * (1.0 / TWO_PI) + 64.5) - 64)  # round to the nearest turn (|d| < 60 turns)
    out = ref + d
    out -= TWO_PI * (out > hi)
    out += TWO_PI * (out < lo)
    return out + (math.nan if (out > hi) | (out < lo) else 0.0)


@njit(cache=True, inline="always")
def _window_inside(q_cur, lower, upper, m):  # type: ignore[no-untyped-def]
    inside = np.empty(m, dtype=np.bool_)
    for j in range(m):
        inside[j] = lower[j] <= q_cur[j] - math.pi and q_cur[j] + math.pi <= upper[j]
    return inside


@njit(cache=True, inline="always")
def _delta(v, ref, inside, lo, hi):  # type: ignore[no-untyped-def]
    """Change ref -> the 2 pi-equivalent of v used by the RMSE (NaN when none is in [lo, hi]).

    ``inside``: the window [ref - pi, ref + pi] lies in [lo, hi], so the nearest turn (by
    rint, which stays in floating point and vectorises) is always allowed; at an exact half
    turn it may pick the other turn than :func:`_nearest`, but d * d is equal.
    """
    if inside:
        d = v - ref
        return d - TWO_PI * np.rint(d * (1.0 / TWO_PI))
    return _nearest(v, ref, lo, hi) - ref


@njit(cache=True, inline="always")
def _finish(s, n):  # type: ignore[no-untyped-def]
    r = math.sqrt(s / n)
    return math.inf if r != r else r


@njit(cache=True)
def _rmse_kernel(cand, q_cur, lower, upper):  # type: ignore[no-untyped-def]
    """RMSE (C,) [rad] over all n joints of each candidate moved near q_cur (inf: outside the limits).

    Joints beyond the candidates' columns are kept from q_cur (zero change). A joint whose
    whole window [q_cur - pi, q_cur + pi] lies inside its limits needs no limit handling
    (the usual case with the +-2 pi limits of UR arms).

    The order of the sum is fixed (the squared changes of columns 1..m-1 in turn, then that
    of column 0 added) so that :func:`_rmse_compact_kernel` gives the same keys bit for bit.
    """
    C, m = cand.shape
    n = q_cur.shape[0]
    inside = _window_inside(q_cur, lower, upper, m)
    rmse = np.empty(C)
    for c in range(C):
        s = 0.0
        for j in range(1, m):
            d = _delta(cand[c, j], q_cur[j], inside[j], lower[j], upper[j])
            s += d * d
        d = _delta(cand[c, 0], q_cur[0], inside[0], lower[0], upper[0])
        rmse[c] = _finish(s + d * d, n)
    return rmse


@njit(cache=True)
def _adjust_rows(cand, rows, q_cur, lower, upper):  # type: ignore[no-untyped-def]
    """Full configurations (len(rows), n) of the candidates ``rows``, moved near q_cur."""
    m = cand.shape[1]
    n = q_cur.shape[0]
    Q = np.empty((rows.shape[0], n))
    for r in range(rows.shape[0]):
        for j in range(m):
            Q[r, j] = _nearest(cand[rows[r], j], q_cur[j], lower[j], upper[j])
        for j in range(m, n):
            Q[r, j] = q_cur[j]
    return Q


@njit(cache=True, inline="always")
def _before(ka, ia, kb, ib):  # type: ignore[no-untyped-def]
    return ka < kb or (ka == kb and ia < ib)


@njit(cache=True, inline="always")
def _sift_down(hk, hi, size, k, i):  # type: ignore[no-untyped-def]
    """Put (k, i) at the root of the max-heap ``hk[:size], hi[:size]`` and sift it down."""
    pos = 0
    while True:
        child = 2 * pos + 1
        if child >= size:
            break
        if child + 1 < size and _before(hk[child], hi[child], hk[child + 1], hi[child + 1]):
            child += 1
        if _before(k, i, hk[child], hi[child]):
            hk[pos], hi[pos] = hk[child], hi[child]
            pos = child
        else:
            break
    hk[pos], hi[pos] = k, i


@njit(cache=True, inline="always")
def _heap_offer(hk, hi, size, B, k, i):  # type: ignore[no-untyped-def]
    """Offer (k, i) to a bounded max-heap of the B smallest (key, index); returns the new size."""
    if size < B:
        pos = size
        size += 1
        while pos > 0:
            parent = (pos - 1) // 2
            if _before(hk[parent], hi[parent], k, i):
                hk[pos], hi[pos] = hk[parent], hi[parent]
                pos = parent
            else:
                break
        hk[pos], hi[pos] = k, i
    elif _before(k, i, hk[0], hi[0]):
        _sift_down(hk, hi, size, k, i)
    return size


@njit(cache=True, inline="always")
def _heap_drain(hk, hi, size):  # type: ignore[no-untyped-def]
    """The heap's indices in ascending (key, index) order (heap sort; the heap is consumed)."""
    out = np.empty(size, dtype=np.int64)
    for end in range(size - 1, -1, -1):  # pop the maximum into the back
        out[end] = hi[0]
        _sift_down(hk, hi, end, hk[end], hi[end])
    return out


@njit(cache=True, inline="always")
def _top(key, B):  # type: ignore[no-untyped-def]
    """The first B indices of the order (key, index) over the finite keys, sorted.

    A bounded max-heap; once it is full, a key enters only when it is strictly below the
    heap's largest (a later index with an equal key comes after it), so the scan compares
    each key with one number kept in a register.
    """
    C = key.shape[0]
    hk = np.empty(B)
    hi = np.empty(B, dtype=np.int64)
    size = 0
    c = 0
    while c < C and size < B:
        if key[c] != math.inf:
            size = _heap_offer(hk, hi, size, B, key[c], c)
        c += 1
    worst = hk[0] if size == B else math.inf
    while c < C:
        if key[c] < worst:
            _sift_down(hk, hi, size, key[c], c)
            worst = hk[0]
        c += 1
    return _heap_drain(hk, hi, size)


@njit(cache=True, inline="always")
def _theta1(phi, psi_k):  # type: ignore[no-untyped-def]
    """theta1 = phi - psi wrapped to [-pi, pi), as :attr:`planner.database.Candidates.q` has it."""
    t = phi - psi_k  # in (-2 pi, 2 pi)
    t += TWO_PI if t < -math.pi else 0.0
    t -= TWO_PI if t >= math.pi else 0.0
    return t


@njit(cache=True, inline="always")
def _decode(idx, words, psi, grid, phi, i, out):  # type: ignore[no-untyped-def]
    """Joints 1..5 of compact candidate i into out[:5]: theta1 from the azimuth, the rest grid values."""
    k = idx[i]
    w = words[k]
    out[0] = _theta1(phi, psi[k])
    out[1] = grid[w & 255]
    out[2] = grid[(w >> 8) & 255]
    out[3] = grid[(w >> 16) & 255]
    out[4] = grid[w >> 24]


@njit(cache=True)
def _rmse_compact_kernel(idx, words, psi, grid, phi, q_cur, lower, upper):  # type: ignore[no-untyped-def]
    """:func:`_rmse_kernel` of the compact candidates, bit for bit, without their (C, 5) angles.

    Joints 2..5 take grid values only, so their squared changes are four tables of
    len(grid) entries, made by the same arithmetic (:func:`_delta`). A first pass gathers
    each candidate's four table entries (summed in :func:`_rmse_kernel`'s order) and its
    azimuth; a second, over contiguous arrays, adds theta1's term and takes the root.
    """
    C = idx.shape[0]
    m = 5
    n = q_cur.shape[0]
    inside = _window_inside(q_cur, lower, upper, m)
    G = grid.shape[0]
    table = np.full((m - 1, 256), math.nan)
    for j in range(1, m):
        for g in range(G):
            d = _delta(grid[g], q_cur[j], inside[j], lower[j], upper[j])
            table[j - 1, g] = d * d
    t1, t2, t3, t4 = table[0], table[1], table[2], table[3]
    rest = np.empty(C)
    az = np.empty(C)
    for c in range(C):
        k = idx[c]
        w = words[k]
        s = 0.0
        s += t1[w & 255]
        s += t2[(w >> 8) & 255]
        s += t3[(w >> 16) & 255]
        s += t4[w >> 24]
        rest[c] = s
        az[c] = psi[k]
    rmse = np.empty(C)
    q0 = q_cur[0]
    if inside[0]:
        for c in range(C):
            d = _theta1(phi, az[c]) - q0
            d -= TWO_PI * np.rint(d * (1.0 / TWO_PI))
            rmse[c] = _finish(rest[c] + d * d, n)
    else:
        for c in range(C):
            d = _nearest(_theta1(phi, az[c]), q0, lower[0], upper[0]) - q0
            rmse[c] = _finish(rest[c] + d * d, n)
    return rmse


@njit(cache=True)
def _rmse_compact_top(idx, words, psi, grid, phi, q_cur, lower, upper, B):  # type: ignore[no-untyped-def]
    """(RMSE (C,) as :func:`_rmse_compact_kernel`, the first B indices of the ranking)."""
    rmse = _rmse_compact_kernel(idx, words, psi, grid, phi, q_cur, lower, upper)
    return rmse, _top(rmse, B)


@njit(cache=True)
def _next_batch(key, prev_key, prev_idx, B):  # type: ignore[no-untyped-def]
    """The next (up to) B indices after (prev_key, prev_idx) in the order (key, index), sorted.

    A bounded max-heap over one pass: O(C log B). Infinite keys are never returned.
    """
    hk = np.empty(B)
    hi = np.empty(B, dtype=np.int64)
    size = 0
    for i in range(key.shape[0]):
        k = key[i]
        if k == math.inf or not _before(prev_key, prev_idx, k, i):
            continue
        size = _heap_offer(hk, hi, size, B, k, i)
    return _heap_drain(hk, hi, size)


@njit(cache=True)
def _select_large(key, prev_key, prev_idx, k):  # type: ignore[no-untyped-def]
    """Like :func:`_next_batch` for large k: one O(C) introselect, then a stable sort of k."""
    C = key.shape[0]
    buf = np.empty(C)
    ids = np.empty(C, dtype=np.int64)
    n = 0
    for i in range(C):
        v = key[i]
        if v == math.inf or not _before(prev_key, prev_idx, v, i):
            continue
        buf[n] = v
        ids[n] = i
        n += 1
    if n > k:
        cut = np.partition(buf[:n], k - 1)[k - 1]  # the k-th smallest key
        out = np.empty(k, dtype=np.int64)
        m = 0
        for j in range(n):  # everything below the cut, in index order
            if buf[j] < cut:
                out[m] = ids[j]
                m += 1
        for j in range(n):  # then ties at the cut, lowest indices first
            if m >= k:
                break
            if buf[j] == cut:
                out[m] = ids[j]
                m += 1
    else:
        out = ids[:n].copy()
    # equal keys appear in ascending index order in out, so a stable sort by key is (key, index)
    return out[np.argsort(key[out], kind="mergesort")]


def select_next(key: np.ndarray, prev_key: float, prev_idx: int, k: int) -> np.ndarray:
    """The next (up to) k indices after (prev_key, prev_idx) in the strict order (key, index).

    Small k: the compiled bounded heap (:func:`_next_batch`); large k: :func:`_select_large`.
    """
    if k <= 64:
        return _next_batch(key, prev_key, prev_idx, k)
    return _select_large(key, float(prev_key), int(prev_idx), int(k))


# --- lazy full ranking -----------------------------------------------------------------------


@njit(cache=True)
def _bucket_kernel(key):  # type: ignore[no-untyped-def]
    """(perm (F,), bstart (B + 1,)): the F finite keys' indices grouped by bucket, in index order.

    Bucket b = floor((key - min) * B / (max - min)), clipped to B - 1. The map is monotone
    non-decreasing in the key (IEEE subtraction and multiplication by a positive number are),
    so every key of bucket b is <= every key of bucket b + 1; inside a bucket the indices are
    ascending, so a stable sort of a bucket by key gives the order (key, index).
    """
    C = key.shape[0]
    lo, hi = math.inf, -math.inf
    F = 0
    for i in range(C):
        k = key[i]
        if k < math.inf:
            F += 1
            lo = min(lo, k)
            hi = max(hi, k)
    B = max(1, min(F // 8, 4096))
    scale = B / (hi - lo) if hi > lo else 0.0
    which = np.empty(C, dtype=np.int64)
    bstart = np.zeros(B + 1, dtype=np.int64)
    for i in range(C):
        k = key[i]
        if k < math.inf:
            b = min(int((k - lo) * scale), B - 1)
            which[i] = b
            bstart[b + 1] += 1
        else:
            which[i] = -1
    for b in range(B):
        bstart[b + 1] += bstart[b]
    fill = bstart[:B].copy()
    perm = np.empty(F, dtype=np.int64)
    for i in range(C):
        b = which[i]
        if b >= 0:
            perm[fill[b]] = i
            fill[b] += 1
    return perm, bstart


@njit(cache=True)
def _sort_bucket(key, perm, lo, hi):  # type: ignore[no-untyped-def]
    """Stable in-place sort of perm[lo:hi] by key (insertion sort; merge sort when long)."""
    if hi - lo > 48:
        seg = perm[lo:hi].copy()
        order = np.argsort(key[seg], kind="mergesort")
        for j in range(hi - lo):
            perm[lo + j] = seg[order[j]]
        return
    for j in range(lo + 1, hi):
        v = perm[j]
        kv = key[v]
        m = j - 1
        while m >= lo and key[perm[m]] > kv:
            perm[m + 1] = perm[m]
            m -= 1
        perm[m + 1] = v


@njit(cache=True, inline="always")
def _ranked_upto(key, perm, bstart, sorted_buckets, pos):  # type: ignore[no-untyped-def]
    """Sort buckets until position ``pos`` of perm lies in a sorted one; returns the new count.

    ``sorted_buckets`` buckets (a prefix) are already sorted.
    """
    b = sorted_buckets
    while b < bstart.shape[0] - 1 and bstart[b] <= pos:
        _sort_bucket(key, perm, bstart[b], bstart[b + 1])
        b += 1
    return b


@njit(cache=True)
def _take_kernel(key, perm, bstart, sorted_buckets, pos, n):  # type: ignore[no-untyped-def]
    end = min(pos + n, perm.shape[0])
    if end > pos:
        sorted_buckets = _ranked_upto(key, perm, bstart, sorted_buckets, end - 1)
    return perm[pos:end].copy(), sorted_buckets


class LazyRanking:
    """The finite keys' indices in the order (key, index), sorted a bucket at a time.

    ``perm``, ``bstart`` and ``sorted_buckets`` are what compiled walks down the ranking use
    (with :func:`_ranked_upto`); :meth:`take` is the Python interface.
    """

    def __init__(self, key: np.ndarray) -> None:
        self.key = np.ascontiguousarray(key, dtype=np.float64)
        self.perm, self.bstart = _bucket_kernel(self.key)
        self.sorted_buckets = 0
        self.pos = 0

    def __len__(self) -> int:
        """The number of finite keys (candidates that can be handed out)."""
        return int(self.perm.shape[0])

    def take(self, n: int) -> np.ndarray:
        """The next (up to) ``n`` indices of the ranking."""
        out, self.sorted_buckets = _take_kernel(
            self.key, self.perm, self.bstart, self.sorted_buckets, self.pos, int(n)
        )
        self.pos += int(out.shape[0])
        return out
