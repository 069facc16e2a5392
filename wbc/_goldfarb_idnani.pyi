"""Type stubs of the compiled extension ``wbc._goldfarb_idnani`` (sources in ``src/``)."""

import numpy as np
from numpy.typing import NDArray

def solve(
    H: NDArray[np.float64],
    g: NDArray[np.float64],
    C: NDArray[np.float64],
    lower: NDArray[np.float64],
    upper: NDArray[np.float64],
    regularization: float,
    max_iter: int,
) -> tuple[int, NDArray[np.float64], NDArray[np.float64], int]:
    """One solve of ½ yᵀ(H + ε I)y + gᵀy, lower ≤ C y ≤ upper, ε = regularization × max|H_ij|,
    capped at ``max_iter`` active-set changes.

    Returns:
        (status, y, z, iterations): status 0 optimal, 1 infeasible, 2 unbounded, 3 iteration
        limit, 4 redundant equalities; z one multiplier per row, positive at an upper bound.
    """
