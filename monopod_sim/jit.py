"""The numba configurations used by every kernel of the simulator.

``error_model="numpy"``: divisions follow IEEE (inf/nan, caught by the run's health check)
instead of raising, which removes a branch from every division in the hot loop.

``inline_kernel`` is the same kernel inlined into its numba callers at the numba-IR level
(``inline="always"``). For the small functions of the right-hand side, the event functions
and the dense output this removes a native call per use (with its array-struct arguments,
tuple return and error check), which LLVM's own inliner declines for the larger of them.
Inlining copies the operations unchanged, so results are bit-identical; called from Python
an inline kernel behaves like any other.
"""
from numba import njit

kernel = njit(cache=True, error_model="numpy")
inline_kernel = njit(cache=True, error_model="numpy", inline="always")
