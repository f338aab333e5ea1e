"""Gaussian RBF features in Knox's convention (docs/engine.md §Features).

Each state dimension is normalised from its bounds ``[low, high]`` to ``[lo, hi]``;
``n`` means per dimension are evenly spaced and include both ends; a feature's value is
``exp(-0.5 * d**2 / w)`` with ``d`` the Euclidean distance in normalised space and
``w = (hi - lo) * rel_width / (n - 1)`` (``w`` is not squared).

Means are laid out in mixed radix with the first state dimension outermost (for mountain
car: x-major, v inner), as in the original human models. A state-action vector has one
block of ``n**dim + 1`` entries per action, ``[means..., bias]``.

Sparse evaluation: only kernels within ``radius`` grid cells of the state in every
dimension are evaluated, where ``radius`` is the smallest number of cells beyond which a
kernel's value is below ``cutoff`` in that dimension alone; values below ``cutoff`` are
then dropped. The joint value is computed as the product of per-dimension Gaussians,
which equals ``exp(-0.5 * d**2 / w)`` up to floating-point rounding. Active features
come in mixed-radix order of their indices (ascending).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from tamerbench.base.jit import kernel, unsigned


class RBF(NamedTuple):
    """A Gaussian RBF grid (plain data, usable inside compiled code).

    Attributes:
        low: Lower state bound per dimension (float64 array).
        high: Upper state bound per dimension.
        n: Means per dimension.
        lo: Lower end of the normalised range.
        hi: Upper end of the normalised range.
        width: Knox's ``w``; the kernel is exp(-0.5 * d**2 / w).
        bias: Value of the per-action bias feature.
        radius: Grid cells evaluated either side of the state, per dimension.
        cutoff: Kernel values below this are dropped.
        n_state: Number of state features, ``n ** dim``.
        block: Entries per action block, ``n_state + 1`` (the last is the bias).
        max_active: Upper bound on the number of active state features.
        scratch_vals: Work area (dim x window) for per-dimension values. An RBF object is
            therefore not safe to share between threads; build one per run.
        scratch_idx: Work area of ``max_active`` indices.
        scratch_val: Work area of ``max_active`` values.
        step: ``exp(-spacing**2 / width)``, the ratio of successive Gaussian ratios.
    """

    low: np.ndarray
    high: np.ndarray
    n: int
    lo: float
    hi: float
    width: float
    bias: float
    radius: int
    cutoff: float
    n_state: int
    block: int
    max_active: int
    scratch_vals: np.ndarray
    scratch_idx: np.ndarray
    scratch_val: np.ndarray
    step: float


def make_rbf(
    low: np.ndarray,
    high: np.ndarray,
    n: int,
    rel_width: float,
    bias: float = 0.1,
    lo: float = 0.0,
    hi: float = 1.0,
    cutoff: float = 1e-6,
) -> RBF:
    """Build an RBF grid; ``lo, hi`` is the normalised range ([-1, 1] for mountain car)."""
    low = np.asarray(low, dtype=np.float64)
    high = np.asarray(high, dtype=np.float64)
    if n < 2:
        raise ValueError(f"rbf_per_dim must be at least 2, got {n}")
    if not 0.0 < cutoff < 1.0:
        raise ValueError(f"cutoff must be in (0, 1), got {cutoff}")
    width = (hi - lo) * rel_width / (n - 1)
    spacing = (hi - lo) / (n - 1)
    reach = math.sqrt(-2.0 * width * math.log(cutoff))
    radius = min(n - 1, math.ceil(reach / spacing))
    dim = low.shape[0]
    n_state = n**dim
    window = min(n, 2 * radius + 1)
    max_active = window**dim
    return RBF(low, high, n, float(lo), float(hi), float(width), float(bias), int(radius),
               float(cutoff), int(n_state), int(n_state + 1), int(max_active),
               np.zeros((dim, 2 * radius + 1)), np.zeros(max_active, np.int64),
               np.zeros(max_active), math.exp(-spacing * spacing / width))


@kernel
def _dim_window(rbf: RBF, i: int, x: float) -> tuple[int, int]:
    """Fill ``scratch_vals[i]`` with dimension ``i``'s Gaussians near state value ``x``.

    Returns (first mean index, number of means). Uses the Gaussian's ratio recurrence, so
    only two exponentials are evaluated per dimension.
    """
    spacing = (rbf.hi - rbf.lo) / (rbf.n - 1)
    z = rbf.lo + (rbf.hi - rbf.lo) * (x - rbf.low[i]) / (rbf.high[i] - rbf.low[i])
    centre = min(rbf.n - 1, max(0, int(round((z - rbf.lo) / spacing))))
    a = max(0, centre - rbf.radius)
    b = min(rbf.n, centre + rbf.radius + 1)
    d = z - (rbf.lo + a * spacing)
    g = math.exp(-0.5 * d * d / rbf.width)
    ratio = math.exp((spacing * d - 0.5 * spacing * spacing) / rbf.width)
    out = rbf.scratch_vals[i]
    for k in range(b - a):
        out[k] = g
        g *= ratio
        ratio *= rbf.step
    return a, b - a


@kernel
def rbf_active(rbf: RBF, state: np.ndarray, idx: np.ndarray, val: np.ndarray) -> int:
    """Write the active state features' indices and values into ``idx``/``val``.

    Returns the number ``k`` of kernels whose value is at least ``cutoff``; ``idx[:k]``
    index the state block (``0 <= idx < n_state``, first dimension outermost, ascending),
    and the bias is not included. Buffers need ``max_active`` entries. The tensor product
    is expanded one dimension at a time, keeping the partial products that are at least
    ``cutoff`` (the later factors are at most 1, so no dropped product could recover).
    """
    dim = state.shape[0]
    # 1 as a run-time int: a literal 1 would compile _expand a second time (docs/engine.md)
    count = 1 + 0 * dim
    for i in range(dim):
        a, size = _dim_window(rbf, i, state[i])
        # ping-pong so that the last dimension writes into the caller's buffers
        if (dim - i) % 2 == 1:
            src_idx, src_val, dst_idx, dst_val = rbf.scratch_idx, rbf.scratch_val, idx, val
        else:
            src_idx, src_val, dst_idx, dst_val = idx, val, rbf.scratch_idx, rbf.scratch_val
        if i == 0:
            src_idx[0] = 0
            src_val[0] = 1.0
        count = _expand(rbf.n, rbf.cutoff, rbf.scratch_vals[i], a, size, src_idx, src_val,
                        count, dst_idx, dst_val)
    return count


@kernel
def _expand(n: int, cutoff: float, g: np.ndarray, a: int, size: int, src_idx: np.ndarray,
            src_val: np.ndarray, count: int, dst_idx: np.ndarray, dst_val: np.ndarray) -> int:
    """Multiply each partial product by this dimension's values; keep those >= cutoff.

    Branch-free: every product is written and the write position advances only for the
    kept ones (so ``dst`` needs room for ``count * size`` entries, which ``max_active``
    bounds).
    """
    out = unsigned(0)  # unsigned: no check for negative indices on the stores
    for j in range(count):
        base = src_idx[j] * n + a
        p = src_val[j]
        for k in range(size):
            v = p * g[k]
            dst_idx[out] = base + k
            dst_val[out] = v
            out += unsigned(v >= cutoff)
    return np.int64(out)


@kernel
def sa_value(rbf: RBF, w: np.ndarray, action: int, idx: np.ndarray, val: np.ndarray,
             k: int) -> float:
    """Linear value of (state, action): action block of ``w`` dot the sparse features + bias.

    Summed in feature order, then the bias term: the same bits as :func:`sa_values`.
    """
    offset = unsigned(action * rbf.block)  # unsigned: no check for negative indices
    total = 0.0
    for j in range(k):
        total += w[offset + unsigned(idx[j])] * val[j]
    return total + w[action * rbf.block + rbf.n_state] * rbf.bias


@kernel
def sa_values(rbf: RBF, w: np.ndarray, n_actions: int, idx: np.ndarray, val: np.ndarray,
              k: int, out: np.ndarray) -> None:
    """Write the linear value of every action at the featurised state into ``out``.

    Two or three actions share one pass over the features (each feature's index and
    value are loaded once); each action's value is summed as in :func:`sa_value`.
    """
    b, jb, bias = rbf.block, rbf.n_state, rbf.bias
    if not 2 <= n_actions <= 3:
        for a in range(n_actions):
            out[a] = sa_value(rbf, w, a, idx, val, k)
        return
    three = n_actions == 3  # loop-invariant: the compiler makes one loop per case
    o1, o2 = unsigned(b), unsigned(2 * b)
    t0 = t1 = t2 = 0.0
    for m in range(k):
        j, v = unsigned(idx[m]), val[m]  # unsigned: no check for negative indices
        t0 += w[j] * v
        t1 += w[o1 + j] * v
        if three:
            t2 += w[o2 + j] * v
    out[0] = t0 + w[jb] * bias
    out[1] = t1 + w[b + jb] * bias
    if three:
        out[2] = t2 + w[2 * b + jb] * bias


@njit(cache=True)  # allocates; called from Python
def rbf_rows(rbf: RBF, states: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Active features of every row of ``states``: row ``i`` is ``idx, val[ptr[i]:ptr[i+1]]``."""
    n, m = states.shape[0], rbf.max_active
    ptr = np.zeros(n + 1, np.int64)
    idx = np.zeros(n * m, np.int64)
    val = np.zeros(n * m)
    for i in range(n):
        lo = ptr[i]
        ptr[i + 1] = lo + rbf_active(rbf, states[i], idx[lo:lo + m], val[lo:lo + m])
    return ptr, idx[:ptr[n]].copy(), val[:ptr[n]].copy()


def rbf_dense(rbf: RBF, state: np.ndarray) -> np.ndarray:
    """All ``n_state`` kernel values at ``state`` with the exact joint exponential (no cutoff)."""
    state = np.asarray(state, dtype=np.float64)
    z = rbf.lo + (rbf.hi - rbf.lo) * (state - rbf.low) / (rbf.high - rbf.low)
    means = np.linspace(rbf.lo, rbf.hi, rbf.n)
    grids = np.meshgrid(*([means] * state.shape[0]), indexing="ij")
    d2 = sum((g - zi) ** 2 for g, zi in zip(grids, z, strict=True))
    return np.exp(-0.5 * d2 / rbf.width).ravel()
