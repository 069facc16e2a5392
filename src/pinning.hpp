// The rows the feasible set pins at their bound before a stage of the QP twin's cascade starts
// (implicit equalities): the rows tight at the start point, their signed unit normals in the
// stage's basis, and the search for a nearly vanishing convex combination of them (the compiled
// twin of the search of CascadeStages._pin_implicit in wbc/solvers/qp/stages.py and of
// rows.positively_dependent).
#pragma once

#include <cmath>
#include <optional>
#include <vector>

#include "qp_stage.hpp"

namespace wbc_kernel {

//: Rows within this margin of a bound are tight at a stage's start (rows.TIGHT_MARGIN).
constexpr double kTightMargin = 1e-6;
//: A convex combination u of the signed normals with ‖Σ u_j s_j‖ / u_i under this pins row i
//: (rows.DEPENDENT_TOL = √(2e-9)).
const double kDependentTol = std::sqrt(2e-9);
//: A residual ‖Σ u_j s_j‖ under its round-off counts as this (rows.RESIDUAL_ROUND_OFF).
constexpr double kResidualRoundOff = 1e-14;

struct PinSearch {
    std::vector<std::int8_t> rows;  // per row of CZ: 1 when pinned (empty: none is)
    std::optional<VecS> witness;    // a direction (p) that showed the tight rows apart
};

// The rows of CZ (m × p, unit-norm rows of C times the basis) tight at the start point (values
// cx, bounds ln, un; frozen rows left out) that a nearly vanishing convex combination of their
// signed normals pins. `trial` (p), a previous witness, is tried first.
PinSearch pin_search(const MatS& CZ, const VecS& cx, const VecS& ln, const VecS& un,
                     const std::vector<bool>& frozen, const std::optional<VecS>& trial);

}  // namespace wbc_kernel
