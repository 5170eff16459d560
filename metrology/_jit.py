"""numba decorators shared by the compiled kernels (imports numba; plain Python without it)."""

from __future__ import annotations

try:
    import numba

    #: compiled, cached on disk, IEEE semantics (NaN and division by zero as NumPy), GIL released
    jit = numba.njit(cache=True, error_model="numpy", fastmath=False, nogil=True)
    #: the same, inlined into its callers
    jit_inline = numba.njit(cache=True, error_model="numpy", fastmath=False, nogil=True, inline="always")
except ImportError:  # pragma: no cover - exercised only without numba
    numba = None

    def jit(function):
        """Return ``function`` unchanged (numba missing: the caller uses the NumPy path)."""
        return function

    jit_inline = jit
