"""FMU logging: one native logger per FMI version for every instance, dispatched to its FmuLog.

An instance is given a number (its ``componentEnvironment`` / ``instanceEnvironment``) under
which its :class:`FmuLog` is registered for as long as it lives; the one C callback of each
FMI version finds the sink by that number. FMI 2.0 messages pass FMPy's native logger proxy,
which formats printf-style messages (ctypes cannot pass varargs on); FMI 3.0 messages are
plain strings.

The proxy keeps one Python logger for the whole process (the last one given to it), so every
FMI 2.0 instance of the process, ours or not, gets the one dispatching logger: a caller that
wants an instance's messages elsewhere passes a ``logger`` to :func:`fmi2_callbacks`, which is
dispatched to by environment number like an FmuLog.
"""
from __future__ import annotations

import itertools
import logging
import weakref
from collections import deque
from ctypes import byref
from typing import Callable

from fmpy import calloc, free
from fmpy.fmi2 import (
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.fmi3 import fmi3LogMessageCallback

__all__ = ["FMI3_LOGGER", "FmuLog", "fmi2_callbacks", "new_environment", "register", "unregister"]

_log = logging.getLogger("harness.master")

_LEVEL_OF_STATUS = (logging.INFO, logging.WARNING, logging.WARNING, logging.ERROR, logging.ERROR, logging.DEBUG)
_log_sinks: dict[int, "FmuLog"] = {}
# Loggers given to fmi2_callbacks, each alive as long as the callback structure that holds it.
_caller_sinks: "weakref.WeakValueDictionary[int, _CallerSink]" = weakref.WeakValueDictionary()
_next_environment = itertools.count(1)


class FmuLog:
    """Forwards one instance's log lines to ``logging`` and keeps the recent ones for errors.

    ``clock`` returns the master's macro step counter, so an error message can quote
    what the FMU said during the failing step (pythonfmu logs a slave's message at OK).
    """

    def __init__(self, component: str, clock: Callable[[], int] | None = None) -> None:
        self.logger = logging.getLogger(f"harness.fmu.{component}")
        self.clock = clock
        self.recent: deque[tuple[int | None, int, str]] = deque(maxlen=20)
        # An FMU may refuse a call in its log while returning OK (our pythonfmu FMUs must:
        # pythonfmu cannot return fmi2Error); the master treats such a line as a failed call.
        self.pending = False

    def emit(self, status: int, category: str | None, message: str) -> None:
        """Log one line the FMU sent with ``status``."""
        level = _LEVEL_OF_STATUS[status] if 0 <= status < len(_LEVEL_OF_STATUS) else logging.ERROR
        if category:
            self.logger.log(level, "[%s] %s", category, message)
        else:
            self.logger.log(level, "%s", message)
        self.recent.append((self.clock() if self.clock else None, status, message))
        if status >= 3:
            self.pending = True

    def take_errors(self) -> list[str]:
        """Lines with a failure status, and every line of the current step; then forget them."""
        now = self.clock() if self.clock else None
        lines = [m for when, status, m in self.recent if status >= 2 or when == now]
        self.recent.clear()
        self.pending = False
        return lines


class _CallerSink:
    """A caller's ``logger(status, category, message)`` in the place of an FmuLog."""

    def __init__(self, logger: Callable[[int, str | None, str], None]) -> None:
        self.emit = logger


def new_environment() -> int:
    """A number no other instance of this process has."""
    return next(_next_environment)


def register(environment: int, sink: FmuLog) -> None:
    """Send the messages of the instance with ``environment`` to ``sink``."""
    _log_sinks[environment] = sink


def unregister(environment: int) -> None:
    """Forget the sink of ``environment`` (its instance is freed)."""
    _log_sinks.pop(environment, None)


def _dispatch(environment, instance_name, status, category, message) -> None:
    # An exception must never cross back into the FMU's C code.
    try:
        text = message.decode("utf-8", "replace") if message else ""
        cat = category.decode("utf-8", "replace") if category else None
        sink = _log_sinks.get(environment or 0)
        if sink is None:
            sink = _caller_sinks.get(environment or 0)
        if sink is None:
            name = instance_name.decode("utf-8", "replace") if instance_name else "unknown"
            sink = FmuLog(name)
        sink.emit(int(status), cat, text)
    except Exception:  # noqa: BLE001
        pass


def _dispatch3(environment, status, category, message) -> None:
    _dispatch(environment, None, status, category, message)


_FMI2_LOGGER = fmi2CallbackLoggerTYPE(_dispatch)
_ALLOCATE = fmi2CallbackAllocateMemoryTYPE(calloc)
_FREE = fmi2CallbackFreeMemoryTYPE(free)

FMI3_LOGGER = fmi3LogMessageCallback(_dispatch3)
"""The ``fmi3LogMessageCallback`` every FMI 3.0 instance gets (never NULL: pythonfmu3 calls it
unconditionally, a NULL one is a segmentation fault at the first message)."""


def fmi2_callbacks(environment: int = 0,
                   logger: Callable[[int, str | None, str], None] | None = None) -> fmi2CallbackFunctions:
    """The ``fmi2CallbackFunctions`` an FMI 2.0 instance is given: logger, calloc/free, environment.

    Parameters
    ----------
    environment : int
        ``componentEnvironment``: the key of the instance's :class:`FmuLog` sink.
    logger : callable, optional
        ``logger(status, category, message)`` (an int and decoded text, ``category`` None when
        empty) receives the instance's messages instead of a registered sink; the instance then
        gets an environment number of its own and ``environment`` is not used. It is kept as long
        as the returned structure; an exception it raises is dropped (never crosses into C).

    Returns
    -------
    fmi2CallbackFunctions
        With FMPy's native logger proxy in front when available, which formats printf-style
        messages before they reach Python. Keep it referenced as long as the instance lives.

    Examples
    --------
    >>> fmu.instantiate(callbacks=fmi2_callbacks())   # doctest: +SKIP
    >>> lines = []
    >>> fmu.instantiate(callbacks=fmi2_callbacks(logger=lambda s, c, m: lines.append(m)))  # doctest: +SKIP
    """
    cb = fmi2CallbackFunctions()
    if logger is not None:
        environment = new_environment()
        cb.caller_sink = _caller_sinks[environment] = _CallerSink(logger)
    cb.logger = _FMI2_LOGGER
    cb.allocateMemory = _ALLOCATE
    cb.freeMemory = _FREE
    cb.componentEnvironment = environment
    try:
        from fmpy.logging import addLoggerProxy

        # The native proxy formats printf-style messages, which ctypes cannot pass on.
        addLoggerProxy(byref(cb))
    except Exception as exc:  # noqa: BLE001
        _log.debug("FMPy logger proxy unavailable (%s); FMU messages are passed unformatted", exc)
    return cb
