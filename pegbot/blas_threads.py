"""One BLAS thread in pegbot's own processes. Its products are small (an inner dimension
of 3 or 4: the plane fit, the dynamics, the servos' model), where OpenBLAS's threads cost
more than they bring: on this project's 2-core machine a (60, 3) by (3, 4000) product took
0.16 ms of CPU on one thread and 4.9 ms on two."""

from __future__ import annotations

import os

USER_THREAD_ENV = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def limit_blas_threads() -> bool:
    """BLAS on one thread from here on (threadpoolctl), unless the user chose a number in
    one of USER_THREAD_ENV. Returns whether it limited them."""
    if any(os.environ.get(k) for k in USER_THREAD_ENV):
        return False
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=1, user_api="blas")
    return True
