// The certified optimum of one QP stage in one call: the guessed-set corrections (from a point
// or from a start set), their fallbacks, the tightening, and the descent along the flat
// directions of the certified point's face (the compiled twin of certified_optimum in
// wbc/solvers/qp/active_set.py with descend_flat_face of wbc/solvers/qp/flat.py).
#pragma once

#include "active_set.hpp"

namespace wbc_kernel {

//: A certified point whose face gap is above this, in the stage's cost units, is taken down
//: its flat directions (flat.ABS_GAP).
constexpr double kAbsGap = 1e-10;
//: A descent is taken only when it gains more than this beyond the round-off of the gain
//: (flat.GAIN).
constexpr double kGain = 1e-12;
//: Relative round-off of a stage's linear term and Hessian products (flat.NOISE).
constexpr double kNoise = 1e-13;
//: Descents per stage, and rows joining the working set per descent (flat.MAX_DESCENTS,
//: flat.MAX_BLOCKS).
constexpr int kMaxDescents = 4;
constexpr int kMaxBlocks = 16;

// The stage's exact optimum reached from (y, z) (z may be null or ignored: see
// guessed_set_corrections; with `start`, y is the start of that set's KKT point): the
// corrections, or when they fail the degenerate-vertex resolution and the primal active-set
// steps from a feasible point, or the point as given when its certificate passes; then the
// tightening and the flat-face descent. Without `fallbacks`, the corrections alone (a caller
// with a cheaper next path). False when no certified point is reached.
bool certified_optimum(StageWorkspace& ws, const Stage& s, const VecS& y, const VecS* z,
                       int max_corrections, const Deadline& deadline,
                       const std::vector<std::int8_t>* start, StagePoint& out,
                       bool fallbacks = true);

// The certified point reached from `point` down the flat directions of its face, or `point`
// itself when its face gap is under kAbsGap (in cost units) and no held row has a wrong-signed
// multiplier, or when no descent gains (flat.descend_flat_face).
void descend_flat_face(StageWorkspace& ws, const Stage& s, int max_corrections,
                       const Deadline& deadline, StagePoint& point);

}  // namespace wbc_kernel
