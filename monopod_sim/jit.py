"""The one numba configuration used by every kernel of the simulator.

``error_model="numpy"``: divisions follow IEEE (inf/nan, caught by the run's health check)
instead of raising, which removes a branch from every division in the hot loop.
"""
from numba import njit

kernel = njit(cache=True, error_model="numpy")
