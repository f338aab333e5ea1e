"""Decorators for compiled code: :func:`kernel` for per-step code, :func:`runtime` for the rest.

Numba counts references to every array it handles: a compiled function increments the
count of each array argument (and of each array taken out of a tuple) on entry and
decrements it on exit, and LLVM removes few of these atomic operations across calls. In
the episode loop they were more than half of a SARSA step (about 130 per mountain-car
step). Per-step code never allocates or frees an array: every buffer is made in Python
before the run and outlives it. A :func:`kernel` is therefore compiled without numba's
runtime (``_nrt=False``, numba's own option for allocation-free code): inside compiled
code the caller's references keep the arrays alive.

Called from Python, a function compiled that way would never release what it was given
(a random generator's reference, for one), so a kernel's Python calls go to a twin compiled
with the runtime on; compiled callers get the kernel itself. A kernel is therefore
compiled without the wrappers numba otherwise builds for calls from Python and from C
(``no_cpython_wrapper``, ``no_cfunc_wrapper``): nothing would call them, and each is
code to generate and optimise (for the loop's tuples of arrays, large unboxing code).

Rules for a kernel:

* it must not allocate an array (numba refuses to compile it if it does);
* it may call kernels, and :func:`runtime` functions that return no array.

A function called from a kernel inherits ``_nrt=False`` unless it sets the option, and
numba keeps one compiled version per signature. Code that needs the runtime (sorting,
some of numpy's random generators) is therefore compiled with :func:`runtime`, which sets
it on explicitly; such a function must not return an array to a kernel.

Under ``NUMBA_DISABLE_JIT=1`` both decorators return the plain Python function. Importing
this module points numba's cache at the package's folder (:mod:`tamerbench.base.numba_cache`):
every module with compiled code imports it before defining any.
"""

from __future__ import annotations

import types
from collections.abc import Callable
from typing import Any

from tamerbench.base import numba_cache as _numba_cache

_numba_cache.configure()  # before any compiled function is defined

import numpy as np  # noqa: E402
from numba import njit  # noqa: E402
from numba.core import config  # noqa: E402
from numba.core.registry import CPUDispatcher  # noqa: E402

#: Options of a kernel that its Python twin does not take: no runtime, and no wrappers for
#: calls from Python or C (only compiled code calls a kernel; Python calls go to the twin).
_KERNEL_ONLY = {"_nrt": False, "no_cpython_wrapper": True, "no_cfunc_wrapper": True}


class KernelDispatcher(CPUDispatcher):
    """A dispatcher compiled without numba's runtime whose Python calls use a twin with it."""

    _from_python: Any = None

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        """Run the twin compiled with the runtime, which releases what Python passed in."""
        twin = self._from_python
        if twin is None:
            options = {k: v for k, v in self.targetoptions.items() if k not in _KERNEL_ONLY}
            twin = self._from_python = njit(cache=True, _nrt=True, **options)(
                _renamed(self.py_func, "__from_python"))
        return twin(*args, **kwargs)


def _renamed(fn: types.FunctionType, suffix: str) -> types.FunctionType:
    """A copy of ``fn`` whose qualified name ends in ``suffix`` (its own cache files)."""
    copy = types.FunctionType(fn.__code__, fn.__globals__, fn.__name__, fn.__defaults__,
                              fn.__closure__)
    copy.__qualname__ = fn.__qualname__ + suffix
    copy.__module__, copy.__doc__ = fn.__module__, fn.__doc__
    copy.__kwdefaults__ = fn.__kwdefaults__
    return copy


def kernel(fn: Callable[..., Any] | None = None, **options: Any) -> Any:
    """Compile a per-step function without numba's runtime (cached); bare or with options."""

    def wrap(func: Callable[..., Any]) -> Any:
        if config.DISABLE_JIT:
            return func
        disp = KernelDispatcher(py_func=func, locals={},
                                targetoptions={**options, **_KERNEL_ONLY})
        disp.enable_caching()
        return disp

    return wrap if fn is None else wrap(fn)


def cached_from_python(disp: Any) -> bool:
    """Whether numba's disk cache holds kernel ``disp``'s Python twin for this source.

    Reads the twin's cache index, which numba keeps only while the source file is
    unchanged (a call would then load, not compile). False under ``NUMBA_DISABLE_JIT`` and
    on any failure.
    """
    if config.DISABLE_JIT:
        return False
    try:
        from numba.core.caching import FunctionCache

        twin = FunctionCache(_renamed(disp.py_func, "__from_python"))
        return bool(twin._cache_file._load_index())
    except Exception:
        return False


def _same(i: Any) -> Any:
    return i


#: ``unsigned(i)``: an array index as an unsigned integer. Numba emits no fix-up for
#: negative indices (Python's wraparound: a compare and an add per access) when an index
#: is unsigned, which made the feature loops about a third faster. Under
#: ``NUMBA_DISABLE_JIT=1`` it returns ``i`` itself (numpy's scalar conversion would only
#: cost time); the indices, and so the results, are the same either way.
unsigned: Callable[[Any], Any] = _same if config.DISABLE_JIT else np.uint64


def runtime(fn: Callable[..., Any]) -> Any:
    """``njit(cache=True)`` with numba's runtime on, even when called from a kernel."""
    return njit(cache=True, _nrt=True)(fn)
