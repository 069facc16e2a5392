// Non-negative least squares by the Lawson–Hanson active-set method (the compiled twin of
// scipy.optimize.nnls, which the reference multipliers of wbc/solvers/qp/equality.py use).
#pragma once

#include <Eigen/Dense>

namespace wbc_kernel {

// x ≥ 0 minimizing ‖A x − b‖₂ (A m×n, b m). Follows the decisions of scipy's implementation
// step for step: the column of largest dual entry w = Aᵀ(b − A x) enters when its Householder
// pivot is above 100 ulp of its projected part and its trial value is positive (a rejected
// candidate keeps its reflector in place of its sub-diagonal entries, as scipy's does), the
// interpolation step removes the first passive entry that reaches zero, Givens rotations
// re-triangularize. Returns false (x zero) after `maxiter` inner iterations.
bool nnls(Eigen::MatrixXd A, Eigen::VectorXd b, int maxiter, Eigen::VectorXd& x);

}  // namespace wbc_kernel
