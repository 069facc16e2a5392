// The closed form of Gauss's principle with strict priorities, compiled (the twin of
// wbc/solvers/gauss.py, which stays the reference). Inputs: the mass matrix M (upper triangle
// read), the nonlinear effects h, every level's weighted rows stacked in (A, b), the rows per
// level, the stacked contact Jacobian J_c (unweighted) and the number nu of leading
// unactuated dofs (6 for one floating base). Outputs: q̈, u, τ, f and per-level
// diagnostics. Buffers are members, reused from tick to tick.
#pragma once

#include <vector>

#include "levels.hpp"

namespace wbc_kernel {

struct Options {
    double rcond = 1e-9;
    double damping = 0.0;
    bool use_svd = false;
    bool exact_sigma = false;
    bool try_stack = true;
    int n_unactuated = 6;  // leading dofs without an actuator (free-flyer bases)
};

// Per-level diagnostics, one row per level:
// rows, rank, sigma_min, sigma_min_all, truncated, residual_norm, null_space_dim.
constexpr int kDiagColumns = 7;

struct Result {
    Vec qdd, u, tau, f;
    Mat diagnostics;  // levels × kDiagColumns
    double gauss_cost = 0.0;
    double split_residual = 0.0;
    double dynamics_residual = 0.0;
    int base_constraint_rows = 0;
    bool tall_path = false;
    bool stack_considered = false;  // the recursion reached the stacked-levels stage
    bool stack_deficient = false;   // leading levels tried as one block were row-rank deficient
};

class GaussKernel {
public:
    // Raises std::runtime_error when M is not positive definite (mapped to FloatingPointError).
    void solve(const Eigen::Ref<const Mat>& M, const Eigen::Ref<const Vec>& h,
               const Eigen::Ref<const MatR>& A, const Eigen::Ref<const Vec>& b,
               const std::vector<int>& rows, const Eigen::Ref<const MatR>& Jc,
               const Options& opt, Result& out);

    long ticks() const { return ticks_; }

private:
    bool tall_first_level(const Eigen::Ref<const Mat>& M, const Eigen::Ref<const MatR>& A,
                          const Eigen::Ref<const Vec>& b, const std::vector<int>& rows,
                          const Options& opt, Result& out);
    void recursion(const Eigen::Ref<const MatR>& A, const Eigen::Ref<const Vec>& b,
                   const std::vector<int>& rows, bool base_rows, const Options& opt,
                   Result& out);
    int stacked_levels(const std::vector<int>& rows, const Options& opt, Result& out);
    bool unreachable_base_directions(const Eigen::Ref<const MatR>& Jc, double rcond);
    void base_feasible_basis();
    void split_contact_forces(const Eigen::Ref<const MatR>& Jc, Result& out);

    Mat L_;        // lower Cholesky factor of M (strict upper triangle zero)
    Mat Gb_;       // Jbᵀ Jb of the contacts' base columns (nu × nu), when nc ≥ nu
    bool have_Gb_ = false;
    Vec a_;        // unconstrained acceleration −M⁻¹h
    Vec h_;
    Mat Ahat_;     // A L⁻ᵀ (m × nv)
    Vec r_;        // b − A a
    Vec z_;        // Lᵀ (q̈ − a)
    Mat Z_;        // orthonormal null-space basis (nv × p); identity when z_free_
    bool z_free_ = true;
    Mat N_;        // base directions no contact can push (nu × (nu − rank))
    Eigen::Index nu_ = 6;  // leading unactuated dofs of this tick
    LevelSolution sol_;
    long ticks_ = 0;
};

}  // namespace wbc_kernel
