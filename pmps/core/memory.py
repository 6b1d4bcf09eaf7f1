"""Handing memory freed during a time step back to the system.

glibc keeps what a step frees (the last neighbour list and pressure matrices, BoomerAMG's
hierarchy) on its free lists, fragmented among longer-lived blocks; the next step cannot always
reuse it, and a 3D run's resident memory grew step by step to 1.6 times what a step needs (400k
fluid particles on one rank: 1.8 GB after four steps, and growing; with the pages given back a
step's peak stayed at 1.37-1.45 GB). `malloc_trim(0)` returns every whole free page. It costs
about 0.3 ms at 10k particles and 2-40 ms at 800k, so a rank calls it only when it holds many
particles, where a step takes seconds. Where the C library has no malloc_trim (not glibc) nothing is done.
"""
import ctypes
import ctypes.util

# ranks with fewer local particles (owned + ghosts) skip the trim: their steps are milliseconds
# long and their memory small
TRIM_FROM_PARTICLES = 50_000


def _find_malloc_trim():
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        trim = libc.malloc_trim
    except (OSError, AttributeError):
        return None
    trim.argtypes = [ctypes.c_size_t]
    trim.restype = ctypes.c_int
    return trim


_MALLOC_TRIM = _find_malloc_trim()


def release_freed_memory(n_local):
    """After a step on a rank with n_local particles: give whole free pages back to the system.
    Returns whether it did."""
    if _MALLOC_TRIM is None or n_local < TRIM_FROM_PARTICLES:
        return False
    _MALLOC_TRIM(0)
    return True
