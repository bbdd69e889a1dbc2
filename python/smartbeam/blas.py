"""BLAS for small dense problems: one thread, and one kernel, so that the numbers do not depend on the machine.

Two settings, both in this one place:

* ``single_thread()``: every model here is a 10-50-state dense problem; a second BLAS thread costs more than
  it gains, and on a loaded machine multi-threaded OpenBLAS made a 4x4 ``expm`` 21 ms instead of 13 us.
  numpy and scipy load separate OpenBLAS libraries and threadpoolctl limits only those already loaded, so
  scipy's linear algebra is imported first.
* ``pin_kernel()``: OpenBLAS built with DYNAMIC_ARCH (numpy's and scipy's wheels) picks its kernels by the CPU
  it runs on, and an AVX-512 kernel rounds a matrix product differently in the last bit from an AVX2 one.  The
  generated headers print every number to 17 digits, so the same case gave other bytes on another machine.
  Pinning the Haswell (AVX2) kernels, which every x86-64 CPU of the last decade runs, makes the headers the same
  bytes on every such machine.  It must happen before numpy is first imported (OpenBLAS reads
  ``OPENBLAS_CORETYPE`` when it loads): the command line and ``tools/gen_headers.py`` call it first thing; a
  library user who needs byte-equal headers sets ``OPENBLAS_CORETYPE=Haswell`` in the environment.  Elsewhere
  (aarch64, a CPU without AVX2, a user's own ``OPENBLAS_CORETYPE``) nothing is changed.
"""

from __future__ import annotations

import functools
import os
import platform
import sys

KERNEL = "Haswell"


def _has_avx2() -> bool:
    try:
        with open("/proc/cpuinfo", encoding="ascii", errors="replace") as fh:
            for line in fh:
                if line.startswith("flags"):
                    return " avx2 " in f" {line.split(':', 1)[-1].strip()} "
    except OSError:
        pass
    return False


def pin_kernel() -> bool:
    """Set ``OPENBLAS_CORETYPE`` to :data:`KERNEL` for this process and its children, where that is possible.

    Possible means: it can still take effect (numpy not yet imported), the user has not chosen a kernel, and the
    CPU is x86-64 with AVX2.

    Returns
    -------
    bool
        Whether the kernel in effect is :data:`KERNEL`.
    """
    if os.environ.get("OPENBLAS_CORETYPE"):
        return os.environ["OPENBLAS_CORETYPE"].lower() == KERNEL.lower()
    if "numpy" in sys.modules:
        return False
    if platform.machine().lower() not in ("x86_64", "amd64") or not _has_avx2():
        return False
    os.environ["OPENBLAS_CORETYPE"] = KERNEL
    return True


def single_thread():
    """A context manager that limits every BLAS numpy and scipy use to one thread.

    Returns
    -------
    threadpoolctl.threadpool_limits
        ``threadpool_limits(limits=1)``, scipy's OpenBLAS loaded first so that it is limited too.
    """
    import scipy.linalg  # noqa: F401  (load scipy's OpenBLAS so that it is limited too)
    import scipy.sparse.linalg  # noqa: F401
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=1)


def one_thread(fn):
    """Decorator: run ``fn`` under :func:`single_thread`.

    Parameters
    ----------
    fn : callable
        The function to wrap.

    Returns
    -------
    callable
        ``fn`` with the same signature, each call on one BLAS thread.
    """

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with single_thread():
            return fn(*args, **kwargs)

    return wrapper
