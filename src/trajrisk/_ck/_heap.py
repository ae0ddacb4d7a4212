"""How much freed heap the C allocator keeps: set once, when the kernels are imported.

One call of :func:`trajrisk.events.event_probabilities` on a hard plan
allocates and frees some 10 MB of arrays (the pairs' whitened polygons, the
moment tables). glibc's malloc gives the freed top of its heap back to the
system (past 128 kB by default), so the next call faults every page in
again: on the demo with its noise sextupled, about 1,300 page faults and 4
to 7 ms of system time per call of 40 ms, on this project's 2-vCPU machine.
Keeping ``HEAP_PAD`` bytes (glibc's ``M_TOP_PAD``, the documented
``mallopt`` tuning), with the arrays below 32 MiB taken from the heap
(``M_MMAP_THRESHOLD``, the largest value glibc's dynamic threshold
reaches by itself), removes them: 3 faults per call. The cost is at most
``HEAP_PAD`` more resident memory after a peak. numpy sets a process-wide
allocation policy at import the same way (``madvise`` huge pages).

It is left alone where the allocator is not glibc's, where the user has
tuned it (``MALLOC_TOP_PAD_``, or ``glibc.malloc.top_pad`` in
``GLIBC_TUNABLES``), or where ``TRAJRISK_HEAP_PAD`` is ``0``;
``TRAJRISK_HEAP_PAD`` also sets the number of bytes. The values computed
never depend on it.
"""

from __future__ import annotations

import os
import warnings

__all__ = ["HEAP_PAD", "heap_pad", "retain_freed_heap"]

#: Bytes of freed heap kept for reuse by default (64 MiB).
HEAP_PAD = 64 << 20
_M_TOP_PAD = -2  # glibc's malloc.h
_M_MMAP_THRESHOLD = -3
_MMAP_THRESHOLD = 32 << 20


def heap_pad(environ=os.environ) -> int:
    """The pad :func:`retain_freed_heap` sets: ``TRAJRISK_HEAP_PAD`` (bytes)
    when it is a non-negative integer, else ``HEAP_PAD``; 0 where the user
    tuned glibc's own (``MALLOC_TOP_PAD_``, ``GLIBC_TUNABLES``). A value that
    is not a non-negative integer is ignored with a warning."""
    if "MALLOC_TOP_PAD_" in environ or "glibc.malloc.top_pad" in environ.get("GLIBC_TUNABLES", ""):
        return 0
    env = environ.get("TRAJRISK_HEAP_PAD", "").strip()
    if env:
        try:
            n = int(env)
        except ValueError:
            n = -1
        if n >= 0:
            return n
        warnings.warn(f"TRAJRISK_HEAP_PAD: expected a non-negative number of bytes, got {env!r}; ignored",
                      RuntimeWarning, stacklevel=2)
    return HEAP_PAD


def retain_freed_heap(pad: int | None = None) -> bool:
    """Ask glibc's malloc to keep ``pad`` bytes of freed heap (default
    :func:`heap_pad`). Returns whether it was set (False off glibc, or
    with a pad of 0)."""
    pad = heap_pad() if pad is None else int(pad)
    try:
        glibc = os.confstr("CS_GNU_LIBC_VERSION")
    except (AttributeError, ValueError, OSError):  # (not on every platform)
        glibc = None
    if pad <= 0 or not glibc:
        return False
    import ctypes

    try:
        libc = ctypes.CDLL(None)
        # setting either freezes glibc's dynamic mmap threshold: at 32 MiB, the
        # largest it would reach by itself, the arrays below it come from the
        # heap and their pages are kept too (at its default 128 kB they would be
        # mapped and faulted in afresh each time)
        ok = libc.mallopt(ctypes.c_int(_M_MMAP_THRESHOLD), ctypes.c_int(_MMAP_THRESHOLD))
        return bool(ok and libc.mallopt(ctypes.c_int(_M_TOP_PAD), ctypes.c_int(min(pad, 2**31 - 1))))
    except (OSError, AttributeError):
        return False
