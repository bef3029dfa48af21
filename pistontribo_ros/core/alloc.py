"""The process's allocator for the solver's large arrays (glibc malloc on Linux).

glibc serves an allocation of at least its mmap threshold (128 KiB at start, raised to the size
of each such block freed, up to 32 MiB) by a fresh mapping and unmaps it when it is freed, and
it returns free memory at the top of the heap to the kernel beyond its trim threshold.  A fresh
mapping costs a page fault per 4 KiB page on first touch: ~630 faults, 1.6-2 ms, for one
1800x180 float64 field on this machine (2-3 us a fault).  Which of a solve's 25-30 field-sized
arrays come fresh depends on the process's allocation history: the same warm rigid 1800x180
solve took 121 ms with 17,000 page faults in one process and 84 ms with none in another
(/tmp/s27/ticks.py, session 27).  With fixed thresholds above the solver's arrays, freed
arrays stay in the heap and the next solve reuses them.
"""

from __future__ import annotations

import ctypes
import sys

_M_TRIM_THRESHOLD = -1  # glibc's mallopt parameters (malloc.h)
_M_MMAP_THRESHOLD = -3
MMAP_THRESHOLD_BYTES = 32 << 20  # glibc's largest mmap threshold (HEAP_MAX_SIZE / 2 on 64-bit)
TRIM_THRESHOLD_BYTES = 256 << 20


def keep_freed_arrays(mmap_threshold_bytes: int = MMAP_THRESHOLD_BYTES,
                      trim_threshold_bytes: int = TRIM_THRESHOLD_BYTES) -> bool:
    """Fix glibc's mmap and trim thresholds for this process (process-wide: call it from a
    process's entry point, as the lubrication node does).  Arrays below the mmap threshold then
    come from the heap, and up to ``trim_threshold_bytes`` of freed heap stay mapped for the
    next ones.  Returns False, changing nothing, where there is no glibc mallopt (other C
    libraries, other systems) or it refuses a value."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    mallopt.restype = ctypes.c_int
    if mallopt(_M_MMAP_THRESHOLD, int(mmap_threshold_bytes)) != 1:
        return False
    return mallopt(_M_TRIM_THRESHOLD, int(trim_threshold_bytes)) == 1
