"""numba, if it is there: the two decorators the compiled kernels and their shared
scalar helpers are written with, and whether they compile at all.

numba is optional (the scipy path needs no compiler) and ``FISHER_GUIDANCE_NO_JIT``
switches it off. Without it both decorators return the function unchanged: the same
numbers, computed by plain Python.

Compiled code is cached on disk (``cache=True``: compiled once per machine, loaded at
each start). numba tells a cached function is stale only by its own file, while the
kernels call each other across the files of :mod:`companion.maths.kernels` and the
shared helpers here: :func:`_stamp_with_all_sources` has every cached function of
``companion/maths`` stamped with all of its sources, so an edit to any of them
rebuilds them all.
"""

from __future__ import annotations

import functools
import hashlib
import os
from collections.abc import Callable
from typing import Any, TypeVar, cast

F = TypeVar("F", bound=Callable[..., Any])

_njit: Any = None
_jitable: Any = None
_MATHS = os.path.dirname(os.path.abspath(__file__))


@functools.cache
def _sources_digest() -> bytes:
    """One hash of every Python source under ``companion/maths`` (once per process)."""
    h = hashlib.sha256()
    for root, dirs, files in os.walk(_MATHS):
        dirs.sort()
        for name in sorted(f for f in files if f.endswith(".py")):
            h.update(name.encode())
            with open(os.path.join(root, name), "rb") as f:
                h.update(f.read())
    return h.digest()


def _stamp_with_all_sources(caching: Any) -> None:
    """Put, before numba's own cache locators, the same locators restricted to
    ``companion/maths`` whose source stamp is :func:`_sources_digest`."""

    def restricted(base: Any) -> Any:
        class Locator(base):
            @classmethod
            def from_function(cls, py_func: Any, py_file: str) -> Any:
                if not os.path.abspath(py_file).startswith(_MATHS + os.sep):
                    return None
                return super().from_function(py_func, py_file)

            def get_source_stamp(self) -> bytes:
                return _sources_digest()

        return Locator

    names = ("UserProvidedCacheLocator", "InTreeCacheLocator", "UserWideCacheLocator")
    impl = getattr(caching, "CacheImpl", None)
    if impl is None or not all(hasattr(caching, n) for n in names):
        return  # another numba: its own per-file stamps
    impl._locator_classes[:0] = [restricted(getattr(caching, n)) for n in names]


try:  # the compiled path is optional: the scipy path needs no compiler
    if os.environ.get("FISHER_GUIDANCE_NO_JIT"):
        raise ImportError("FISHER_GUIDANCE_NO_JIT is set")
    import numba
    from numba.core import caching as _caching
    from numba.extending import register_jitable

    _njit, _jitable = numba.njit, register_jitable
    _stamp_with_all_sources(_caching)
except ImportError:  # pragma: no cover - exercised by tests in a subprocess
    pass
#: The compiled kernels serve (numba imports and FISHER_GUIDANCE_NO_JIT is unset).
AVAILABLE = _njit is not None


def jit(fn: F) -> F:
    """numba's ``njit`` (cached; IEEE division, as numpy) when numba is there, else ``fn``."""
    if _njit is None:
        return fn
    return cast(F, _njit(cache=True, nogil=True, error_model="numpy")(fn))


def shared(fn: F) -> F:
    """A scalar function both the kernels (compiled into them) and the Python passes
    (as plain Python: a compiled call from Python costs more than its arithmetic) use:
    written once, so the two cannot drift apart."""
    if _jitable is None:
        return fn
    return cast(F, _jitable(fn))
