"""Models of human reward, H-hat(s, a) (paper §2.2; docs/tamer.md §Ĥ models).

TAMER learns H-hat by supervised regression on the labelled samples that credit
assignment produces, and the TAMER-only policy is argmax_a H-hat(s, a). Three kinds,
selected by an integer code so that compiled code can branch on them:

* ``LINEAR``: a linear model of the RBF state-action features of :mod:`tamerbench.engine.features`
  (one block of ``rbf.block`` weights per action, bias last), trained by incremental
  gradient descent on squared error; the original code's learning rate 0.001 and initial weights 0.
  This is the representation of the original mountain-car models (paper §3).
* ``KNN``: one k-nearest-neighbour model per action over the state normalised to [0, 1]
  by given bounds, predicting the mean label of the k = max(1, floor(sqrt(N))) nearest of
  the action's N samples (paper §3: the cart-pole H-hat "was learned by k-Nearest
  Neighbor"; k is the original code's rule, docs/tamer.md). The search is exact but
  accelerated; see :class:`KnnModel`.
* ``FIXED``: a frozen linear weight vector, e.g. the original human models in
  ``../shared/data/knox-mc-hhat/`` (:func:`load_weights`). It is predicted like ``LINEAR``
  and never updated.

Everything used by the episode loop is a compiled function over arrays and NamedTuples,
so the same source also runs as plain Python under ``NUMBA_DISABLE_JIT=1``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import NamedTuple

import numpy as np

from tamerbench.base.jit import kernel, unsigned
from tamerbench.engine.features import RBF, sa_value, sa_values
from tamerbench.spec import HHAT_KINDS

NONE = 0
KIND_CODES = {n: i + 1 for i, n in enumerate(HHAT_KINDS)}
"""Codes of the Ĥ kinds, numbered from 1 in the order of ``tamerbench.spec.HHAT_KINDS``."""
LINEAR = KIND_CODES["linear"]
KNN = KIND_CODES["knn"]
FIXED = KIND_CODES["fixed"]

# ----------------------------------------------------------------------------- linear


def make_linear(rbf: RBF, n_actions: int, init_weight: float = 0.0) -> np.ndarray:
    """Weights of a linear H-hat: ``n_actions`` blocks of ``rbf.block``, all ``init_weight``."""
    return np.full(n_actions * rbf.block, float(init_weight))


@kernel
def linear_predict(rbf: RBF, w: np.ndarray, n_actions: int, idx: np.ndarray, val: np.ndarray,
                   k: int, out: np.ndarray) -> None:
    """Write H-hat(s, a) = w[a-block] . phi(s) (bias included) for every action into ``out``.

    ``idx[:k], val[:k]`` are the sparse state features from ``features.rbf_active``.
    """
    sa_values(rbf, w, n_actions, idx, val, k, out)


@kernel
def linear_update(rbf: RBF, w: np.ndarray, action: int, idx: np.ndarray, val: np.ndarray,
                  k: int, label: float, lr: float) -> float:
    """One gradient step on squared error: ``w += lr * (label - H-hat(s, a)) * phi(s, a)``.

    Only the action's block changes, its bias weight included (the bias feature's value is
    ``rbf.bias``). TAMER's incremental regression on a credited sample (paper §2.2).
    Returns the error ``label - H-hat(s, a)`` before the step.
    """
    error = label - sa_value(rbf, w, action, idx, val, k)
    step = lr * error
    offset = unsigned(action * rbf.block)  # unsigned: no check for negative indices
    for j in range(k):
        w[offset + unsigned(idx[j])] += step * val[j]
    w[action * rbf.block + rbf.n_state] += step * rbf.bias
    return error


# ----------------------------------------------------------------------------- fixed


def load_weights(path: str | Path, expected_len: int, max_bytes: int | None = None) -> np.ndarray:
    """Read a frozen H-hat weight vector: a flat JSON array of ``expected_len`` numbers.

    The format of the original human models (3 actions x (1600 RBF weights + 1 bias) =
    4803 floats for mountain car, in the layout of :mod:`tamerbench.engine.features`).

    Raises:
        ValueError: One line naming ``path`` and what was expected, if the file is missing
            or unreadable, larger than ``max_bytes``, is not JSON, is not a flat list of
            finite numbers, or has the wrong length.
    """
    path = Path(path)
    want = f"expected a JSON array of {expected_len} numbers"
    try:
        if max_bytes is not None and (size := path.stat().st_size) > max_bytes:
            raise ValueError(f"{path}: {size:,} bytes, more than the {max_bytes:,} a weight "
                             f"file of {expected_len} numbers may take; {want}")
        text = path.read_text()
    except OSError as exc:
        raise ValueError(f"{path}: cannot read weight file ({exc.strerror}); {want}") from None
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path}: not valid JSON ({_one_line(exc)}); {want}") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not valid JSON ({_one_line(exc)}); {want}") from None
    except RecursionError:
        raise ValueError(f"{path}: JSON nested too deeply; {want} (a flat array)") from None
    if not isinstance(data, list):
        raise ValueError(f"{path}: found a JSON {type(data).__name__}; {want}")
    if len(data) != expected_len:
        raise ValueError(f"{path}: found {len(data)} entries; {want}")
    bad = next((i for i, x in enumerate(data) if not _is_number(x)), None)
    if bad is not None:
        raise ValueError(f"{path}: entry {bad} is {data[bad]!r}; {want}")
    return np.asarray(data, dtype=np.float64)


def _is_number(x: object) -> bool:
    """Whether a JSON value is a finite int or float (``bool`` excluded)."""
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


def _one_line(exc: Exception) -> str:
    """An exception's message with line breaks removed."""
    return " ".join(str(exc).split())


# ----------------------------------------------------------------------------- k-NN

SCAN_RATIO = 64
"""A warm k-NN search scans all N samples of an action when N <= SCAN_RATIO * (k + 8).

Measured on synthetic 4-D trajectories (docs/engine.md, "The k-NN Ĥ's share"): the scan
costs about N, the tree about k log N, and they cross near N = 600 for k = 1 and
N = 3,000-4,000 for k = sqrt(N)."""


class KnnModel(NamedTuple):
    """Per-action k-NN samples with an exact accelerated search (plain arrays).

    Samples of action ``a`` are ``points[a, :count[a]]`` (state normalised to [0, 1] by
    ``low, high``, not clipped) with ``labels[a, :count[a]]``, in insertion order. Capacity
    per action is fixed at creation (``make_knn(capacity=...)``, an upper bound the caller
    passes, e.g. training steps); adding beyond it raises ``ValueError``.

    Search: the first ``n_tree[a]`` samples are indexed by a balanced KD-tree (median
    splits on the widest dimension, leaves of at most ``leaf_size`` samples); later samples
    form a brute-force tail. The tree is rebuilt inside :func:`knn_add` once the tail
    exceeds ``max(min_tail, 2 * sqrt(count))``, so both the tail and the amortised rebuild
    cost stay O(sqrt(N)) per step. Results equal brute force exactly: distances are
    squared Euclidean, summed in dimension order; ties in distance go to the earlier
    sample; a subtree is skipped only if its lower bound is strictly above the k-th best.

    Scan: when the warm start below gives a bound and the action has at most
    ``scan_ratio * (k + 8)`` samples, the search skips the tree. It computes every sample's distance
    one dimension at a time (a loop over the samples that the compiler vectorises; each
    distance is still summed in dimension order), keeps the samples within the bound in
    insertion order, and finds the k-th smallest of their distances by selection; the
    neighbours are the samples below it and, of those at it, the earliest. That is the
    same set as the tree's, and on the few hundred to few thousand samples of a cart-pole
    run it is found in a third to a quarter of the time (docs/engine.md, "The k-NN Ĥ's
    share").

    Warm start: each action remembers the k neighbours of its last query. Their largest
    distance to the next query bounds that query's k-th nearest distance from above (they
    are k samples), so from the first sample on, the search rejects every sample and
    subtree beyond it. Consecutive states of a run lie close together, so the bound is
    often close and the search offers fewer samples (7-17 % less time per query on a run's
    own states, docs/engine.md); the neighbours found are the same.

    Attributes:
        points: (n_actions, capacity, dim) normalised sample states.
        labels: (n_actions, capacity) sample labels.
        count: (n_actions,) samples per action.
        n_tree: (n_actions,) samples covered by the tree (a prefix of the samples).
        order: (n_actions, capacity) sample indices in tree order.
        split_dim: (n_actions, n_nodes) split dimension of each implicit-heap node.
        split_val: (n_actions, n_nodes) split value (left child <=, right child >=).
        box_lo: (n_actions, n_nodes, dim) lower corner of each node's bounding box.
        box_hi: (n_actions, n_nodes, dim) upper corner.
        low: (dim,) lower state bounds (map to 0).
        high: (dim,) upper state bounds (map to 1).
        leaf_size: Largest leaf.
        min_tail: Smallest tail that triggers a rebuild.
        heap_d: Work area: max-heap of the k best squared distances.
        heap_i: Work area: the heap's sample indices.
        stack: Work area: (depth, 3) node, first and end position of pending subtrees.
        query: Work area: the normalised query state. Not thread safe; one model per run.
        k: Neighbours per query (0: max(1, floor(sqrt(count)))); never more than the samples.
        last: (n_actions, k_max) the last query's neighbours per action (warm start).
        n_last: (n_actions,) how many of ``last`` are set (0: none yet).
        cols: (n_actions, dim, capacity) the sample states again, one row per dimension
            (the scan's layout).
        dist: Work area: (capacity,) the scan's squared distances.
        cand: Work area: (capacity,) the scan's samples within the bound.
        work: Work area: (capacity,) their distances, reordered by the selection.
        scan_ratio: The search scans up to ``scan_ratio * (k + 8)`` samples (0: never).
    """

    points: np.ndarray
    labels: np.ndarray
    count: np.ndarray
    n_tree: np.ndarray
    order: np.ndarray
    split_dim: np.ndarray
    split_val: np.ndarray
    box_lo: np.ndarray
    box_hi: np.ndarray
    low: np.ndarray
    high: np.ndarray
    leaf_size: int
    min_tail: int
    heap_d: np.ndarray
    heap_i: np.ndarray
    stack: np.ndarray
    query: np.ndarray
    k: int
    last: np.ndarray
    n_last: np.ndarray
    cols: np.ndarray
    dist: np.ndarray
    cand: np.ndarray
    work: np.ndarray
    scan_ratio: int


def make_knn(n_actions: int, low: np.ndarray, high: np.ndarray, capacity: int,
             leaf_size: int = 16, min_tail: int = 32, k: int = 0,
             scan_ratio: int = SCAN_RATIO) -> KnnModel:
    """An empty k-NN H-hat for states within ``[low, high]`` and ``capacity`` samples per action.

    ``capacity = 0`` gives a valid empty model (it predicts 0.0), for runs that do not use one.
    ``k`` is the number of neighbours (0: max(1, floor(sqrt(N))) of the N samples).
    A warm search scans the samples instead of using the tree while there are at most
    ``scan_ratio * (k + 8)`` of them (0: always the tree); the neighbours are the same.
    """
    if k < 0:
        raise ValueError(f"k-NN k must be >= 0 (0: floor(sqrt(N))), got {k}")
    low = np.asarray(low, dtype=np.float64)
    high = np.asarray(high, dtype=np.float64)
    if low.shape != high.shape or low.ndim != 1 or not np.all(high > low):
        raise ValueError(f"k-NN bounds need high > low per dimension, got {low} and {high}")
    if capacity < 0 or leaf_size < 1:
        raise ValueError(f"k-NN capacity must be >= 0 and leaf_size >= 1, got {capacity}, "
                         f"{leaf_size}")
    dim = low.shape[0]
    depth = 0
    while -(-capacity // 2**depth) > leaf_size:
        depth += 1
    k_max = max(1, math.isqrt(capacity), k)
    n_nodes = 2 ** (depth + 1)
    return KnnModel(points=np.zeros((n_actions, capacity, dim)),
                    labels=np.zeros((n_actions, capacity)),
                    count=np.zeros(n_actions, np.int64), n_tree=np.zeros(n_actions, np.int64),
                    order=np.zeros((n_actions, capacity), np.int64),
                    split_dim=np.zeros((n_actions, n_nodes), np.int64),
                    split_val=np.zeros((n_actions, n_nodes)),
                    box_lo=np.zeros((n_actions, n_nodes, dim)),
                    box_hi=np.zeros((n_actions, n_nodes, dim)),
                    low=low, high=high, leaf_size=int(leaf_size), min_tail=int(min_tail),
                    heap_d=np.zeros(k_max), heap_i=np.zeros(k_max + 1, np.int64),
                    stack=np.zeros((depth + 3, 3), np.int64), query=np.zeros(dim), k=int(k),
                    last=np.zeros((n_actions, k_max), np.int64),
                    n_last=np.zeros(n_actions, np.int64),
                    cols=np.zeros((n_actions, dim, capacity)), dist=np.zeros(capacity),
                    cand=np.zeros(capacity, np.int64), work=np.zeros(capacity),
                    scan_ratio=int(scan_ratio))


@kernel
def knn_k(n: int) -> int:
    """Neighbours used with ``n`` samples: max(1, floor(sqrt(n))), the original code's rule."""
    k = int(math.sqrt(n))
    while (k + 1) * (k + 1) <= n:
        k += 1
    while k * k > n:
        k -= 1
    return max(1, k)


@kernel
def knn_add(m: KnnModel, action: int, state: np.ndarray, label: float) -> None:
    """Add the sample (state, label) to ``action``'s set; rebuild its tree when due."""
    n = m.count[action]
    if n >= m.points.shape[1]:
        raise ValueError("k-NN H-hat is full: raise the capacity given to make_knn")
    for d in range(state.shape[0]):
        m.points[action, n, d] = (state[d] - m.low[d]) / (m.high[d] - m.low[d])
        m.cols[action, d, n] = m.points[action, n, d]
    m.labels[action, n] = label
    m.count[action] = n + 1
    if n + 1 - m.n_tree[action] > max(m.min_tail, 2 * knn_k(n + 1)):
        _rebuild(m, action)


@kernel
def knn_predict(m: KnnModel, state: np.ndarray, out: np.ndarray) -> None:
    """Write every action's H-hat: the mean label of its k nearest samples (0.0 if none).

    The k labels are summed in insertion order, so the value depends only on the samples.
    """
    _normalise(m, state)
    for a in range(m.count.shape[0]):
        size = _search(m, a)
        if size == 0:
            out[a] = 0.0
            continue
        chosen = m.heap_i
        _sort_ascending(chosen, size)  # in place: the heap is rebuilt by every search
        _remember(m, a, size)
        total = 0.0
        for j in range(size):
            total += m.labels[a, chosen[j]]
        out[a] = total / size


@kernel
def knn_neighbours(m: KnnModel, action: int, state: np.ndarray, out: np.ndarray) -> int:
    """Write the insertion indices of ``action``'s k nearest samples, ascending; return k."""
    _normalise(m, state)
    size = _search(m, action)
    _sort_ascending(m.heap_i, size)
    _remember(m, action, size)
    for j in range(size):
        out[j] = m.heap_i[j]
    return size


@kernel
def _remember(m: KnnModel, a: int, size: int) -> None:
    """Keep the neighbours just found (``m.heap_i[:size]``) for action ``a``'s next search."""
    for j in range(size):
        m.last[a, j] = m.heap_i[j]
    m.n_last[a] = size


@kernel
def _warm_bound(pts: np.ndarray, last: np.ndarray, n_last: int, k: int, q: np.ndarray) -> float:
    """An upper bound on the k-th nearest squared distance to ``q``: inf when unknown.

    ``last[:n_last]`` are the previous query's neighbours; when they are k samples, the
    largest of their distances to ``q`` bounds the k-th nearest. A NaN distance gives inf.
    """
    if n_last != k:
        return np.inf
    bound = 0.0
    for j in range(k):
        d2 = _dist2(pts[last[j]], q)
        if not d2 <= bound:
            bound = d2  # larger, or NaN: a NaN bound fails every test below, so use inf
    return bound if bound == bound else np.inf


@kernel
def _sort_ascending(a: np.ndarray, n: int) -> None:
    """Sort ``a[:n]`` ascending in place (insertion sort: n is k, a few dozen at most).

    Written out rather than ``ndarray.sort`` so that k-NN prediction is a kernel and needs
    neither numba's runtime nor its six sorting functions; distinct indices sort to the
    same order whatever the algorithm.
    """
    for i in range(1, n):
        x = a[i]
        j = i - 1
        while j >= 0 and a[j] > x:
            a[j + 1] = a[j]
            j -= 1
        a[j + 1] = x


@kernel
def _normalise(m: KnnModel, state: np.ndarray) -> None:
    """Store ``state`` mapped from [low, high] to [0, 1] in ``m.query``."""
    for d in range(state.shape[0]):
        m.query[d] = (state[d] - m.low[d]) / (m.high[d] - m.low[d])


@kernel
def _dist2(p: np.ndarray, q: np.ndarray) -> float:
    """Squared Euclidean distance, summed in dimension order."""
    total = 0.0
    for d in range(q.shape[0]):
        diff = p[d] - q[d]
        total += diff * diff
    return total


@kernel
def _search(m: KnnModel, a: int) -> int:
    """Fill the heap with action ``a``'s k nearest samples to ``m.query``; return their number."""
    n = m.count[a]
    if n == 0:
        return 0
    k = knn_k(n) if m.k <= 0 else min(m.k, n)
    b0 = _warm_bound(m.points[a], m.last[a], m.n_last[a], k, m.query)
    if b0 < np.inf and n <= m.scan_ratio * (k + 8):
        return _scan_all(m.cols[a], n, k, m.query, b0, m.dist, m.cand, m.work, m.heap_i)
    size = _scan_tail(m.points[a], m.n_tree[a], n, m.query, m.heap_d, m.heap_i, 0 * k, k, b0)
    if m.n_tree[a] > 0:
        size = _tree_search(m.points[a], m.order[a], m.split_dim[a], m.split_val[a],
                            m.box_lo[a], m.box_hi[a], m.n_tree[a], m.leaf_size, m.query,
                            m.heap_d, m.heap_i, m.stack, size, k, b0)
    return size


@kernel
def _scan_all(cols: np.ndarray, n: int, k: int, q: np.ndarray, b0: float, dist: np.ndarray,
              cand: np.ndarray, work: np.ndarray, out: np.ndarray) -> int:
    """Write the k nearest of the ``n`` samples to ``q`` into ``out[:k]``, ascending; return k.

    ``b0`` must be finite and no smaller than the k-th nearest squared distance (the warm
    bound: at least k samples lie within it). ``cols`` holds the samples one row per
    dimension. Each distance is summed in dimension order, as :func:`_dist2` sums it.
    """
    q0 = q[0]
    for i in range(n):
        diff = cols[0, i] - q0
        dist[i] = diff * diff
    for d in range(1, q.shape[0]):
        qd = q[d]
        for i in range(n):
            diff = cols[d, i] - qd
            dist[i] += diff * diff
    c = 0 * n  # not a literal 0, which would specialise _kth_smallest once more
    for i in range(n):  # branch-free: the index is always written, kept if within b0
        cand[c] = i
        c += dist[i] <= b0
    for j in range(c):
        work[j] = dist[cand[unsigned(j)]]
    t = _kth_smallest(work, c, k)
    less = 0
    for j in range(c):
        less += work[j] < t
    ties = k - less  # of the samples at distance t, the earliest ``ties`` are neighbours
    size = 0
    for j in range(c):
        i = cand[j]
        x = dist[unsigned(i)]
        keep = (x < t) | ((x == t) & (ties > 0))
        ties -= keep & (x == t)
        out[size] = i  # out has k + 1 places: the write past the k-th is never kept
        size += keep
    return size


@kernel
def _kth_smallest(v: np.ndarray, c: int, k: int) -> float:
    """The k-th smallest (from 1) of ``v[:c]``, which it reorders: quickselect, median of three.

    Each pass splits the range branch-free (a swap on every element, the boundary moved by
    the comparison) into below, equal to and above the pivot.
    """
    lo, hi = 0, c
    kk = k - 1
    while hi - lo > 1:
        a, b, e = v[lo], v[(lo + hi) // 2], v[hi - 1]
        p = max(min(a, b), min(max(a, b), e))
        below = lo
        for i in range(lo, hi):
            x = v[i]
            v[i] = v[below]
            v[below] = x
            below += x < p
        if kk < below:
            hi = below
            continue
        upto = below
        for i in range(below, hi):
            x = v[i]
            v[i] = v[upto]
            v[upto] = x
            upto += x == p
        if kk < upto:
            return p
        lo = upto
    return v[kk]


@kernel
def _tree_search(pts: np.ndarray, order: np.ndarray, split_dim: np.ndarray,
                 split_val: np.ndarray, box_lo: np.ndarray, box_hi: np.ndarray, n_tree: int,
                 leaf_size: int, q: np.ndarray, hd: np.ndarray, hi_: np.ndarray,
                 stack: np.ndarray, size: int, k: int, b0: float) -> int:
    """Depth-first KD-tree search, nearer child first, skipping boxes beyond the k-th best.

    ``b0`` bounds the k-th best from above before the heap is full (inf: no bound).

    Takes arrays rather than the model (numba passes NamedTuples by value, and loops over
    their members compile to slower code).
    """
    stack[0, 0], stack[0, 1], stack[0, 2] = 0, 0, n_tree
    top = 1
    while top > 0:
        top -= 1
        node, lo, hi = stack[top, 0], stack[top, 1], stack[top, 2]
        if (size == k or b0 < np.inf) and \
                _box_bound(box_lo[node], box_hi[node], q) > (hd[0] if size == k else b0):
            continue
        if hi - lo <= leaf_size:
            size = _scan_leaf(pts, order, lo, hi, q, hd, hi_, size, k, b0)
            continue
        mid = (lo + hi) // 2
        if q[split_dim[node]] < split_val[node]:
            stack[top, 0], stack[top, 1], stack[top, 2] = 2 * node + 2, mid, hi
            stack[top + 1, 0], stack[top + 1, 1], stack[top + 1, 2] = 2 * node + 1, lo, mid
        else:
            stack[top, 0], stack[top, 1], stack[top, 2] = 2 * node + 1, lo, mid
            stack[top + 1, 0], stack[top + 1, 1], stack[top + 1, 2] = 2 * node + 2, mid, hi
        top += 2
    return size


@kernel
def _scan_tail(pts: np.ndarray, lo: int, hi: int, q: np.ndarray, hd: np.ndarray,
               hi_: np.ndarray, size: int, k: int, b0: float) -> int:
    """Offer the samples ``lo..hi-1`` to the heap; return its size.

    Until the heap is full a sample is offered only within ``b0`` (an upper bound on the
    k-th best, inf for none); then only if it is no farther than the heap's worst.

    The heap arrays are passed, not the model: numba passes NamedTuples by value, and
    loops over struct members compile to slower code.
    """
    for i in range(lo, hi):
        d2 = _dist2(pts[i], q)
        # cheap rejection before the (non-inlined) call
        if (size < k and b0 == np.inf) or d2 <= (hd[0] if size == k else b0):
            size = _offer(hd, hi_, size, k, d2, i)
    return size


@kernel
def _scan_leaf(pts: np.ndarray, order: np.ndarray, lo: int, hi: int, q: np.ndarray,
               hd: np.ndarray, hi_: np.ndarray, size: int, k: int, b0: float) -> int:
    """Offer the samples ``order[lo:hi]`` to the heap, as :func:`_scan_tail`; return its size."""
    for j in range(lo, hi):
        i = order[j]
        d2 = _dist2(pts[i], q)
        if (size < k and b0 == np.inf) or d2 <= (hd[0] if size == k else b0):
            size = _offer(hd, hi_, size, k, d2, i)
    return size


@kernel
def _box_bound(lo: np.ndarray, hi: np.ndarray, q: np.ndarray) -> float:
    """Squared distance from ``q`` to the box [lo, hi]; never above that of a sample in it.

    The box corners are sample coordinates and rounding is monotone, so each term and the
    sum (in the order of :func:`_dist2`) cannot exceed a contained sample's distance.
    """
    total = 0.0
    for d in range(q.shape[0]):
        gap = lo[d] - q[d] if q[d] < lo[d] else (q[d] - hi[d] if q[d] > hi[d] else 0.0)
        total += gap * gap
    return total


@kernel
def _before(d1: float, i1: int, d2: float, i2: int) -> bool:
    """Whether (d1, i1) is nearer than (d2, i2); equal distances favour the earlier sample."""
    return d1 < d2 or (d1 == d2 and i1 < i2)


@kernel
def _offer(hd: np.ndarray, hi: np.ndarray, size: int, k: int, d2: float, i: int) -> int:
    """Offer sample ``i`` at squared distance ``d2`` to the k-best max-heap; return its size."""
    if size < k:
        j = size
        hd[j], hi[j] = d2, i
        while j > 0 and _before(hd[(j - 1) // 2], hi[(j - 1) // 2], hd[j], hi[j]):
            p = (j - 1) // 2
            hd[p], hd[j], hi[p], hi[j] = hd[j], hd[p], hi[j], hi[p]
            j = p
        return size + 1
    if not _before(d2, i, hd[0], hi[0]):
        return size
    hd[0], hi[0] = d2, i
    j = 0
    while 2 * j + 1 < size:
        c = 2 * j + 1
        if c + 1 < size and _before(hd[c], hi[c], hd[c + 1], hi[c + 1]):
            c += 1
        if not _before(hd[j], hi[j], hd[c], hi[c]):
            break
        hd[c], hd[j], hi[c], hi[j] = hd[j], hd[c], hi[j], hi[c]
        j = c
    return size


@kernel
def _rebuild(m: KnnModel, a: int) -> None:
    """Index all of action ``a``'s samples in a fresh KD-tree."""
    n = m.count[a]
    for j in range(n):
        m.order[a, j] = j
    _build(m.points[a], m.order[a], m.split_dim[a], m.split_val[a], m.box_lo[a], m.box_hi[a],
           n, m.leaf_size, m.stack)
    m.n_tree[a] = n


@kernel
def _build(pts: np.ndarray, order: np.ndarray, split_dim: np.ndarray, split_val: np.ndarray,
           box_lo: np.ndarray, box_hi: np.ndarray, n: int, leaf_size: int,
           stack: np.ndarray) -> None:
    """Build the tree over ``order[:n]``: bounding boxes, median split on the widest side.

    Node ``i`` covers ``order[lo:hi]``, its children ``2i+1`` and ``2i+2`` the halves
    ``[lo, mid)`` and ``[mid, hi)`` with ``mid = (lo + hi) // 2``; nodes of at most
    ``leaf_size`` samples are leaves.
    """
    stack[0, 0], stack[0, 1], stack[0, 2] = 0, 0, n
    top = 1
    while top > 0:
        top -= 1
        node, lo, hi = stack[top, 0], stack[top, 1], stack[top, 2]
        _fill_box(pts, order, lo, hi, box_lo[node], box_hi[node])
        if hi - lo <= leaf_size:
            continue
        d = _widest(box_lo[node], box_hi[node])
        mid = (lo + hi) // 2
        _select(pts, order, lo, hi, mid, d)
        split_dim[node], split_val[node] = d, pts[order[mid], d]
        stack[top, 0], stack[top, 1], stack[top, 2] = 2 * node + 1, lo, mid
        stack[top + 1, 0], stack[top + 1, 1], stack[top + 1, 2] = 2 * node + 2, mid, hi
        top += 2


@kernel
def _widest(box_lo: np.ndarray, box_hi: np.ndarray) -> int:
    """The first dimension of largest extent (``argmax(box_hi - box_lo)``)."""
    best = 0
    for d in range(1, box_lo.shape[0]):
        if box_hi[d] - box_lo[d] > box_hi[best] - box_lo[best]:
            best = d
    return best


@kernel
def _fill_box(pts: np.ndarray, order: np.ndarray, lo: int, hi: int, box_lo: np.ndarray,
              box_hi: np.ndarray) -> None:
    """Write the bounding box of the samples ``order[lo:hi]`` into ``box_lo, box_hi``."""
    for d in range(pts.shape[1]):
        vmin = vmax = pts[order[lo], d]
        for j in range(lo + 1, hi):
            v = pts[order[j], d]
            vmin, vmax = min(vmin, v), max(vmax, v)
        box_lo[d], box_hi[d] = vmin, vmax


@kernel
def _select(pts: np.ndarray, order: np.ndarray, lo: int, hi: int, kth: int, d: int) -> None:
    """Reorder ``order[lo:hi]`` so that keys before ``kth`` are <= its key and keys after >=.

    Quickselect with median-of-three pivots and three-way partitioning, so repeated states
    (e.g. identical start states) cost no more than distinct ones.
    """
    left, right = lo, hi - 1
    while left < right:
        a, b, c = pts[order[left], d], pts[order[(left + right) // 2], d], pts[order[right], d]
        pivot = max(min(a, b), min(max(a, b), c))
        lt, i, gt = left, left, right
        while i <= gt:
            v = pts[order[i], d]
            if v < pivot:
                order[lt], order[i] = order[i], order[lt]
                lt += 1
                i += 1
            elif v > pivot:
                order[gt], order[i] = order[i], order[gt]
                gt -= 1
            else:
                i += 1
        if kth < lt:
            right = lt - 1
        elif kth > gt:
            left = gt + 1
        else:
            return


# ----------------------------------------------------------------------------- dispatch


@kernel
def predict(kind: int, rbf: RBF, w: np.ndarray, knn: KnnModel, n_actions: int,
            state: np.ndarray, idx: np.ndarray, val: np.ndarray, k: int,
            out: np.ndarray) -> None:
    """Write H-hat(s, a) of every action into ``out`` for model code ``kind`` (NONE gives 0).

    Linear and fixed models read the sparse features ``idx[:k], val[:k]`` of ``state``;
    k-NN reads ``state``. Pass ``make_knn(..., capacity=0)`` or any weights when unused.
    """
    if kind == KNN:
        knn_predict(knn, state, out)
    elif kind == LINEAR or kind == FIXED:
        linear_predict(rbf, w, n_actions, idx, val, k, out)
    else:
        out[:n_actions] = 0.0


@kernel
def update(kind: int, rbf: RBF, w: np.ndarray, knn: KnnModel, action: int,
           state: np.ndarray, idx: np.ndarray, val: np.ndarray, k: int, label: float,
           lr: float) -> None:
    """Learn one labelled sample (paper §2.2): a gradient step (LINEAR) or a new sample (KNN).

    FIXED and NONE models are left unchanged.
    """
    if kind == LINEAR:
        linear_update(rbf, w, action, idx, val, k, label, lr)
    elif kind == KNN:
        knn_add(knn, action, state, label)
