"""Thread limits for small-batch inference.

Agents run tiny matrix products every step; on 2 busy cores a multi-threaded BLAS makes them 10-100x
slower than one thread. Loops that step games (the evaluation harness, the web study, PPO rollouts)
enter :func:`single_blas_thread` once around the whole loop: entering it costs ~0.2 ms, and an entry
nested inside another costs nothing (the limit is already in force).
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

from threadpoolctl import ThreadpoolController

_CONTROLLER = None
_DEPTH = 0  # how many single_blas_thread blocks are open (the BLAS limit is process-wide)


@contextmanager
def single_blas_thread() -> Iterator[None]:
    """A context manager limiting BLAS (OpenBLAS/MKL) to one thread, via threadpoolctl."""
    global _CONTROLLER, _DEPTH
    if _DEPTH:
        _DEPTH += 1
        try:
            yield
        finally:
            _DEPTH -= 1
        return
    if _CONTROLLER is None:
        _CONTROLLER = ThreadpoolController()
    with _CONTROLLER.limit(limits=1, user_api="blas"):
        _DEPTH += 1
        try:
            yield
        finally:
            _DEPTH -= 1
