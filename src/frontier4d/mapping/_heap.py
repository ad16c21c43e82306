"""A binary min-heap on two parallel arrays (float64 keys, int64 values) for numba kernels.

Lazy deletion: a cell may be pushed several times; the caller skips stale entries when popping.
Functions return the new heap size (numba cannot mutate a scalar in place) and :func:`heap_push`
returns possibly re-allocated arrays when the heap is full.
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, inline="always")
def heap_push(keys, vals, n, key, val):  # pragma: no cover - numba
    if n == keys.shape[0]:
        new_keys = np.empty(2 * n, dtype=np.float64)
        new_vals = np.empty(2 * n, dtype=np.int64)
        new_keys[:n] = keys
        new_vals[:n] = vals
        keys = new_keys
        vals = new_vals
    i = n
    while i > 0:
        p = (i - 1) >> 1
        if keys[p] <= key:
            break
        keys[i] = keys[p]
        vals[i] = vals[p]
        i = p
    keys[i] = key
    vals[i] = val
    return keys, vals, n + 1


@numba.njit(cache=True, inline="always")
def heap_pop(keys, vals, n):  # pragma: no cover - numba
    """Remove the minimum; returns (key, val, new_n). Requires n > 0."""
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
            i = child
        keys[i] = key
        vals[i] = val
    return top_k, top_v, n
