r"""Numba kernels, compiled on first use: the one implementation of every law's arithmetic.

Each law is written once, as plain scalar-loop Python, and decorated with :func:`kernel`. The
decorated object calls the compiled kernel (``numba.njit(cache=True)``); numba is imported only
then, so ``import fixedtime_robot`` stays light. The kernel's source is the Python function
itself (:attr:`Kernel.py_func`): there is no second copy of a law to keep in sync.

A kernel may call other kernels (e.g. the scalar
:func:`~fixedtime_robot.controllers.functions.s_alpha_scalar`):
on compilation, every :class:`Kernel` the function names among its globals is compiled first
and passed in its place. The compiled code is cached beside the module in ``__pycache__`` (or
in numba's user cache directory when that is read-only), so the ~1 s compilation is paid once
per machine.

A rows kernel (one loop over the ``(B, n)`` rows of a batch) may write that loop with
:func:`prange`: it is ``range`` in plain Python and in the serial compilation, and numba's
``prange`` in :attr:`Kernel.parallel`, compiled with ``parallel=True``. The batch uses the
parallel form on two or more threads (:meth:`Kernel.variant`). Numba's default threading layer,
GNU OpenMP here, shares its thread pool with Pinocchio's OpenMP; it must not be started again
in a process forked from one that used it, so a forked child gets the serial form.

Caveat (numba's cache): a cached kernel is invalidated when its own source file changes, not
when a kernel it calls changes in another file. After editing ``functions.py`` or
``controllers/layer.py``, clear the caches (``find fixedtime_robot -name '*.nb[ci]' -delete``)
or the callers keep the old callee.
"""

from __future__ import annotations

import functools
import os
import types
from collections.abc import Callable
from typing import Any

__all__ = ["Kernel", "kernel", "ElementWise", "prange"]

#: ``range`` in plain Python; numba's ``prange`` in a kernel's parallel compilation
prange = range

#: the process that first ran a parallel kernel (its children must not start the pool again)
_parallel_pid: int | None = None


class Kernel:
    """A scalar-loop function, compiled by numba on its first call.

    Args:
        fn: the plain-Python function (numba's nopython subset).

    Attributes:
        py_func: ``fn`` itself, runnable without numba (slowly).
    """

    def __init__(self, fn: Callable[..., Any]) -> None:
        self.py_func = fn
        self._compiled: Callable[..., Any] | None = None
        self._parallel: Callable[..., Any] | None = None
        functools.update_wrapper(self, fn)

    def _build(self, parallel: bool) -> Callable[..., Any]:
        import numba  # noqa: PLC0415  (lazy: numba costs ~0.25 s to import)

        fn = self.py_func
        env = dict(fn.__globals__)
        for name in fn.__code__.co_names:
            dep = env.get(name)
            if isinstance(dep, Kernel):
                env[name] = dep.compiled()
            elif dep is range and name == "prange":
                env[name] = numba.prange
        rebound = types.FunctionType(fn.__code__, env, fn.__name__, fn.__defaults__,
                                     fn.__closure__)
        # the parallel form is cached under its own name, apart from the serial one
        rebound.__qualname__ = fn.__qualname__ + ("_parallel" if parallel else "")
        rebound.__module__ = fn.__module__
        return numba.njit(cache=True, parallel=parallel)(rebound)

    def compiled(self) -> Callable[..., Any]:
        """The numba dispatcher (compiling, or loading it from the cache, on first use)."""
        if self._compiled is None:
            self._compiled = self._build(False)
        return self._compiled

    @property
    def parallel(self) -> Callable[..., Any]:
        """The dispatcher compiled with ``parallel=True`` (its :func:`prange` loops run on
        numba's threads)."""
        global _parallel_pid
        if self._parallel is None:
            self._parallel = self._build(True)
        if _parallel_pid is None:
            _parallel_pid = os.getpid()
        return self._parallel

    def variant(self, threads: int) -> Callable[..., Any]:
        """The serial dispatcher for one thread (or in a child forked after a parallel run, where
        GNU OpenMP cannot start again), else :attr:`parallel`."""
        if threads <= 1 or (_parallel_pid is not None and _parallel_pid != os.getpid()):
            return self._compiled or self.compiled()
        return self.parallel

    def __call__(self, *args: Any) -> Any:
        return (self._compiled or self.compiled())(*args)


def kernel(fn: Callable[..., Any]) -> Kernel:
    """Decorator: ``fn`` becomes a :class:`Kernel` (compiled with numba on its first call)."""
    return Kernel(fn)


class ElementWise:
    """The array form of a scalar :class:`Kernel`: a numpy ufunc compiled by ``numba.vectorize``.

    It broadcasts its arguments as any ufunc does and returns float64. The formula stays the
    scalar kernel's (one copy); the ufunc is built on its first call.

    Args:
        scalar: the scalar kernel, all of whose ``nargs`` arguments are floats.
        nargs: its number of arguments.
    """

    def __init__(self, scalar: Kernel, nargs: int) -> None:
        self.scalar, self.nargs = scalar, nargs
        self._ufunc: Any = None

    def __call__(self, *args: Any) -> Any:
        if self._ufunc is None:
            from numba import vectorize  # noqa: PLC0415

            sig = "float64(" + ", ".join(["float64"] * self.nargs) + ")"
            self._ufunc = vectorize([sig], cache=True)(self.scalar.py_func)
        return self._ufunc(*args)
