// Primal active-set steps of a QP stage from a feasible point, compiled: the twin of
// primal_active_set (wbc/solvers/qp/active_set.py), with the same working set, ratio test,
// tie rules, degenerate-vertex descent and release of the held rows on a zigzag.
#pragma once

#include "active_set.hpp"

namespace wbc_kernel {

// Primal active-set iterations from the feasible point y until the certificate passes: true
// with `out` set, false when no certificate comes within max_steps (or before the deadline).
bool primal_active_set(StageWorkspace& ws, const Stage& s, const VecS& y, int max_steps,
                       const Deadline& deadline, StagePoint& out);

}  // namespace wbc_kernel
