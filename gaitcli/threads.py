"""Bitwise reproducibility across machines: numerical work runs with single-threaded BLAS.

Multi-threaded BLAS may split long reductions (such as ``J^T J`` over thousands
of samples) across threads, so the last bits of a result would depend on the
number of cores; Eq. (5) amplifies those bits.  Fitting and scoring therefore
run inside :func:`single_threaded_blas`, and parallelism comes from worker
processes over independent subject-phase fits instead
(:mod:`gaitcli.parallel`; every task runs inside this context, wherever it runs).
"""

from __future__ import annotations

from threadpoolctl import threadpool_limits


def single_threaded_blas():
    """Context manager limiting BLAS to one thread (threadpoolctl)."""
    return threadpool_limits(limits=1, user_api="blas")
