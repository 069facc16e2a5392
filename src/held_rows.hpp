// The closed form of a stack with extra equality rows held on top, in (q̈, f): the compiled
// twin of wbc/solvers/constrained_form.py (the agreement check's re-solve and the budget
// fallback's passes).
#pragma once

#include <Eigen/Dense>

#include "levels.hpp"

namespace wbc_kernel {

//: Relative rank threshold of the exact top level (base rows and held rows), TOP_RCOND.
constexpr double kTopRcond = 1e-10;
//: Directions of the null space whose q̈ part is below this move the forces alone, QDD_RCOND.
constexpr double kQddRcond = 1e-9;

struct HeldRowsSolution {
    Vec qdd;                    // nv
    Vec f;                      // nc
    double top_residual = 0.0;  // ‖[E; C_A] x − [e; b_A]‖
};

// M (nv × nv), h (nv), Jc (nc × nv); the level rows stacked (A, b) with rows[k] rows per level
// (already scaled by √weight); the held rows C_A (k × (nv + nc)) and their values b_A; rcond
// and damping of the level solves; nu leading unactuated dofs.
void closed_form_with_rows(const Eigen::Ref<const Mat>& M, const Eigen::Ref<const Vec>& h,
                           const Eigen::Ref<const Mat>& Jc, const Eigen::Ref<const Mat>& A,
                           const Eigen::Ref<const Vec>& b, const int* rows, int levels,
                           const Eigen::Ref<const Mat>& CA, const Eigen::Ref<const Vec>& bA,
                           double rcond, double damping, int nu, HeldRowsSolution& out);

}  // namespace wbc_kernel
