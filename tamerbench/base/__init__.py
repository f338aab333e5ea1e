"""The base everything stands on: nothing here imports another part of the package.

Owns the compile decorators (:mod:`~tamerbench.base.jit`: ``kernel``, ``runtime``), the
numba cache folder keyed by the source (:mod:`~tamerbench.base.numba_cache`), the user
error type (:mod:`~tamerbench.base.errors`), numeric ranges (:mod:`~tamerbench.base.ranges`),
the one atomic-write helper (:mod:`~tamerbench.base.atomic`) and the gymnasium ids
(:mod:`~tamerbench.base.gym_ids`). May import: the standard library, numpy, numba,
gymnasium; nothing of tamerbench outside ``base``.
"""
