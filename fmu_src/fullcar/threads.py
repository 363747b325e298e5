"""One BLAS thread for the controller designs, so that a design is the same in every process.

OpenBLAS splits some of its operations among its threads in ways that change the rounding
(measured with its Haswell and Zen kernels: ``OPENBLAS_NUM_THREADS`` 1 and 2 give LQG gains
that differ in the last bits, and the static output feedback, an optimization, amplifies that
to 2e-7 relative). A host's thread count is not ours to choose: Dask workers run with one
thread, a plain Python host with one per core, libcosim calls an FMU from its own threads.
So every design runs with the BLAS and OpenMP thread pools limited to one thread, which makes
it one fixed sequence of floating-point operations on a given machine and library, whatever
the host's settings.

Two kinds of pool, found with ``threadpoolctl``:

- OpenBLAS built on pthreads (numpy's and scipy's wheels) has one pool per library for the
  whole process. threadpoolctl (>= 3.6) lets only one "controlling" thread change it and
  silently ignores the others, so a limit asked for from an FMU called in a worker thread
  would not hold. These pools are set here directly through the library's own
  ``openblas_set_num_threads``; nested and concurrent designs share that limit (the first to
  enter sets it, the last to leave restores what the host had).
- Every other library (OpenMP, MKL, BLIS, OpenBLAS on OpenMP) is limited with
  ``threadpool_limits`` in the thread that designs; OpenMP limits are per thread anyway.
"""
from __future__ import annotations

import ctypes
import functools
import os
import threading
from contextlib import contextmanager
from typing import Any, Callable, Iterator, TypeVar

F = TypeVar("F", bound=Callable[..., Any])

# symbol affixes of OpenBLAS builds: plain, and scipy-openblas's (64-bit integer) builds
_AFFIXES = tuple((p, s) for p in ("", "scipy_") for s in ("", "64_", "_64"))


class ThreadLimitError(RuntimeError):
    """The thread pools could not be limited (threadpoolctl is missing)."""


def _threadpoolctl():
    try:
        import threadpoolctl
    except ImportError:
        raise ThreadLimitError(
            "the controller design needs threadpoolctl (>= 3.5) to run with one BLAS thread, so that "
            "its gains do not depend on the host's thread count: pip install 'threadpoolctl>=3.5,<4'"
        ) from None
    return threadpoolctl


class _OpenBlasPool:
    """The process-wide thread pool of one OpenBLAS (pthreads) library, by its C API."""

    def __init__(self, path: str):
        # loaded already (by numpy or scipy): only look it up
        lib = ctypes.CDLL(path, mode=getattr(os, "RTLD_NOLOAD", 0) | getattr(os, "RTLD_LAZY", 0))
        for prefix, suffix in _AFFIXES:
            if hasattr(lib, f"{prefix}openblas_set_num_threads{suffix}"):
                self._set = getattr(lib, f"{prefix}openblas_set_num_threads{suffix}")
                self._get = getattr(lib, f"{prefix}openblas_get_num_threads{suffix}")
                break
        else:
            raise ThreadLimitError(f"{path}: no openblas_set_num_threads symbol")
        self._set.argtypes, self._set.restype = [ctypes.c_int], None
        self._get.argtypes, self._get.restype = [], ctypes.c_int
        self.path = path

    def get(self) -> int:
        return int(self._get())

    def set(self, n: int) -> None:
        self._set(int(n))


_pools: dict[str, _OpenBlasPool] = {}
_lock = threading.Lock()
_process_depth = 0
_saved: list[tuple[_OpenBlasPool, int]] = []  # pools set to one thread, with the host's count
_limited: set[_OpenBlasPool] = set()  # pools held at one thread by the designs running now
_local = threading.local()  # per thread: depth and the threadpoolctl limiter of the other pools


def _libraries() -> tuple[list[_OpenBlasPool], list[str]]:
    """The process-wide OpenBLAS pools, and the paths of every other library to limit per thread
    (called with ``_lock`` held)."""
    pools, others = [], []
    for info in _threadpoolctl().threadpool_info():
        path = info.get("filepath")
        if info.get("internal_api") == "openblas" and info.get("threading_layer") == "pthreads" and path:
            if path not in _pools:
                _pools[path] = _OpenBlasPool(path)
            pools.append(_pools[path])
        elif path:
            others.append(path)
    return pools, others


def _enter() -> None:
    global _process_depth
    depth = getattr(_local, "depth", 0)
    if depth:  # nested in this thread: the limits hold already (and scanning costs a millisecond)
        _local.depth = depth + 1
        return
    with _lock:
        pools, others = _libraries()
        for pool in pools:
            if pool not in _limited:  # also a library loaded since another design began
                _limited.add(pool)
                n = pool.get()
                if n != 1:
                    _saved.append((pool, n))
                    pool.set(1)
        _process_depth += 1
    try:
        _local.limiter = (_threadpoolctl().ThreadpoolController().select(filepath=others).limit(limits=1)
                          if others else None)
    except BaseException:
        _release_pools()
        raise
    _local.depth = 1


def _release_pools() -> None:
    global _process_depth
    with _lock:
        _process_depth -= 1
        if _process_depth == 0:
            while _saved:
                pool, n = _saved.pop()
                pool.set(n)
            _limited.clear()


def _leave() -> None:
    _local.depth -= 1
    if _local.depth:
        return
    limiter, _local.limiter = _local.limiter, None
    try:
        if limiter is not None:
            limiter.restore_original_limits()
    finally:
        _release_pools()


@contextmanager
def one_blas_thread() -> Iterator[None]:
    """Run the body with the BLAS and OpenMP thread pools limited to one thread.

    Reentrant, and shared with designs running in other threads (see the module docstring).

    Raises
    ------
    ThreadLimitError
        If threadpoolctl is not installed.

    Examples
    --------
    >>> import numpy as np
    >>> with one_blas_thread():
    ...     x = np.linalg.solve(np.eye(3), np.ones(3))
    """
    _enter()
    try:
        yield
    finally:
        _leave()


def single_threaded(fn: F) -> F:
    """Decorator: ``fn`` runs inside :func:`one_blas_thread`."""
    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        with one_blas_thread():
            return fn(*args, **kwargs)
    return wrapper  # type: ignore[return-value]
