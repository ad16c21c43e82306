"""An indexed binary min-heap with decrease-key for numba kernels (Dijkstra, A*).

Three parallel arrays of length ``n_cells``: ``keys`` (float64), ``vals`` (cell index) and ``pos`` (heap
slot of each cell). Every cell is in the heap at most once, so the arrays never grow (re-allocating inside
the loop costs numba ~2x). ``pos[v]`` is only read for cells that are in the heap, so it needs no
initialisation. The functions return the new heap size (numba cannot mutate a scalar in place).
"""

from __future__ import annotations

import numba


@numba.njit(cache=True)
def iheap_pop(keys, vals, pos, n):  # pragma: no cover - numba
    """Remove the minimum; returns ``(key, val, new_n)``. Requires ``n > 0``."""
    top_k = keys[0]
    top_v = vals[0]
    n -= 1
    if n > 0:
        key = keys[n]
        val = vals[n]
        i = 0
        while True:
            child = 2 * i + 1
            if child >= n:
                break
            right = child + 1
            if right < n and keys[right] < keys[child]:
                child = right
            if keys[child] >= key:
                break
            keys[i] = keys[child]
            vals[i] = vals[child]
            pos[vals[i]] = i
            i = child
        keys[i] = key
        vals[i] = val
        pos[val] = i
    return top_k, top_v, n


@numba.njit(cache=True)
def iheap_push_or_decrease(keys, vals, pos, n, in_heap, key, val):  # pragma: no cover - numba
    """Insert ``val`` with ``key`` (``in_heap`` False) or lower its key (``in_heap`` True, the new key
    must not be larger); returns the new heap size."""
    if in_heap:
        i = pos[val]
    else:
        i = n
        n += 1
    while i > 0:
        p = (i - 1) >> 1
        if keys[p] <= key:
            break
        keys[i] = keys[p]
        vals[i] = vals[p]
        pos[vals[i]] = i
        i = p
    keys[i] = key
    vals[i] = val
    pos[val] = i
    return n
