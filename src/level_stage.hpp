// The data of one priority level's stage of the QP twin's cascade: the level's rank, the null
// space it leaves to the stages below, its unconstrained optimum, and the stage's Hessian and
// linear term on the directions the rank threshold keeps (the compiled twin of the start of
// CascadeStages._task_stage in wbc/solvers/qp/stages.py).
#pragma once

#include "levels.hpp"

namespace wbc_kernel {

struct LevelStage {
    int rank = 0;
    Mat N;     // orthonormal basis of the null space of B (p × (p − rank))
    Vec free;  // the level's unconstrained optimum, the minimum-norm solution of B w = e
    Mat H;     // Btᵀ Bt / lead², Bt = B without its part along N (the truncated directions)
    Vec g;     // −Btᵀ e / lead²
};

// The level's rows B (m × p, in the stage's basis) and residual e (m) with the rank threshold
// tol (absolute, on the pivots of Bᵀ): the rank, N and the optimum of solve_level_qr from one
// pivoted QR of Bᵀ (the tall kernel only for a tall B of full column rank), and the stage's H
// and g scaled by 1 / lead² (lead the largest row norm of B, |R₀₀| of the pivoted
// QR). At rank 0, N is an orthonormal basis of the whole space and free, H, g are empty.
void level_stage(const Eigen::Ref<const Mat>& B, const Eigen::Ref<const Vec>& e, double tol,
                 LevelStage& out);

// Rank of B (m × p) at the absolute pivot threshold tol, an orthonormal basis of its null space
// and its leading pivot |R₀₀| (0 for an empty B), from the pivoted QR of Bᵀ (linalg.null_space).
struct NullSpace {
    int rank = 0;
    Mat N;
    double lead = 0.0;
};
NullSpace null_space_of(const Eigen::Ref<const Mat>& B, double tol);

// The base rows of the dynamics E x = −h_b, E = [M_b, −(J_cᵀ)_b] (nu × n, n = nv + nc): the
// minimum-norm solution x0 and an orthonormal basis Z of their null space from the Householder
// QR Eᵀ = Q R (x0 = Q₁ R⁻ᵀ (−h_b), Z = Q₂; rows.base_rows). False when R has a zero pivot (E
// row-rank deficient).
bool base_rows(const Eigen::Ref<const MatR>& Mb, const Eigen::Ref<const MatR>& Jc,
               const Eigen::Ref<const Vec>& hb, Vec& x0, Mat& Z);

}  // namespace wbc_kernel
