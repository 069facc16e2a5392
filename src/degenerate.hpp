// Degenerate vertices of a QP stage, compiled: the twin of resolve_degenerate_vertex
// (wbc/solvers/qp/degenerate.py), with the same candidate rows, well-conditioned spans, order of
// the held subsets (fewer rows first, then the smallest row indices) and acceptance (the first
// point certified with a margin, else the first certified one).
#pragma once

#include "active_set.hpp"

namespace wbc_kernel {

//: Rows within this distance of a bound are candidates for the held set (NEAR).
constexpr double kDegenerateNear = 1e-6;
//: Smallest singular value of a held subset, relative to its largest (WELL_CONDITIONED).
constexpr double kDegenerateWellConditioned = 1e-6;
//: More candidate rows than this and the enumeration is not tried (MAX_ROWS).
constexpr int kDegenerateMaxRows = 10;
//: At most this many subsets are solved (MAX_SUBSETS).
constexpr int kDegenerateMaxSubsets = 128;
//: A certificate "with a margin": every residual under this fraction of its tolerance (MARGIN).
constexpr double kDegenerateMargin = 0.1;

// The certified point of the rows near their bound at y, held on a well-conditioned span:
// true with `out` set, false when there are no candidate rows, too many, independent ones, or
// no held set certifies before the deadline.
bool resolve_degenerate_vertex(StageWorkspace& ws, const Stage& s, const VecS& y,
                               const Deadline& deadline, StagePoint& out);

}  // namespace wbc_kernel
