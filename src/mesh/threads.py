"""Thread limits for small-batch inference.

Agents run tiny matrix products every step; on 2 busy cores a multi-threaded BLAS makes them 10-100x
slower than one thread. Loops that step games (the evaluation harness, the web study) enter
:func:`single_blas_thread` once around the whole loop (entering it costs ~0.2 ms).
"""

from __future__ import annotations

from threadpoolctl import ThreadpoolController

_CONTROLLER = None


def single_blas_thread():
    """A context manager limiting BLAS (OpenBLAS/MKL) to one thread, via threadpoolctl."""
    global _CONTROLLER
    if _CONTROLLER is None:
        _CONTROLLER = ThreadpoolController()
    return _CONTROLLER.limit(limits=1, user_api="blas")
