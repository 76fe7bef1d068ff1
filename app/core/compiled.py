"""Compiled loops for the few hot paths where numpy's whole-array passes cost more than the arithmetic.

numpy evaluates an expression one whole-array pass at a time; a per-pixel or per-rectangle formula of fifty terms
then costs fifty passes over memory, and a per-size loop of small array operations costs a Python call each. Those
loops are compiled with numba instead (measured for each where it is used). :data:`jit` is the one decorator:
nopython, cached on disk (the first call of a fresh install compiles, about a second per kernel; later processes
load the cache), and ``nogil`` so a kernel never holds up another request's thread.
"""

from __future__ import annotations

import numba

jit = numba.njit(cache=True, nogil=True)
