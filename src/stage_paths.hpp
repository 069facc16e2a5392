// The first paths of one stage of the QP twin's cascade in one call: the stage's bounds and
// constant rows, its unconstrained optimum when it meets every row, the directions it sees,
// and the previous tick's active set corrected until certified (the compiled twin of the start
// of StagePaths._run in wbc/solvers/qp/paths.py, with stage_bounds, drop_constant_rows and
// stage_range of wbc/solvers/qp/rows.py).
#pragma once

#include <optional>

#include "active_set.hpp"

namespace wbc_kernel {

//: Room given to every unit-norm row in each stage (rows.BOUND_SLACK).
constexpr double kBoundSlack = 2e-9;
//: Rows with ‖C_i Z‖ below this are constant in a stage (rows.CONSTANT_ROW).
constexpr double kConstantRow = 1e-12;
//: Directions that H, g and the bounded rows all see below this, relative to max(1, σ_max of
//: [H; gᵀ; C]), are left out of a stage (rows.STAGE_RANGE_TOL).
constexpr double kStageRangeTol = 1e-10;
//: Strictly active rows: gradient above kStrictGrad × max(1, ‖g‖∞) and multiplier above
//: kStrictDual × the largest (paths.STRICT_GRAD, paths.STRICT_DUAL).
constexpr double kStrictGrad = 1e-8;
constexpr double kStrictDual = 1e-6;
//: Bound on the set changes of the kkt_first path (paths.KKT_FIRST_CORRECTIONS).
constexpr int kKktFirstCorrections = 8;

// What a stage starts from: its Hessian and linear term in y, its rows C Z (unit norm in x)
// and their values C x at the start point, the rows' bounds in x, and what the cascade knows.
struct StageStart {
    MatS H, CZ;
    VecS g, cx, ln, un;
    bool feasible = false;        // a feasible point is known (y = 0 meets every row)
    std::vector<bool> frozen;     // rows an earlier stage froze (empty: none)
    std::optional<VecS> y0;       // the warm start in y
    std::optional<VecS> free;     // the stage's unconstrained optimum in y, when known
    std::optional<std::vector<std::int8_t>> start;  // the previous tick's set (+1, −1, 0)
    bool kkt_first = true;        // try the unconstrained optimum and the previous set
};

// Which of the first paths accepted the stage, or whether the later ones must run.
enum class FirstPath { unconstrained = 0, kkt_first = 1, skipped = 2, open = 3 };

// The stage as the later paths see it, and the point of the first path that certified.
struct StageFirst {
    FirstPath path = FirstPath::open;
    VecS lo, hi;                  // bounds on C Z y (relaxed, kept from y = 0, constant rows open)
    MatS CZ;                      // rows (constant rows zeroed), reduced by R when reduced
    std::optional<MatS> R;        // orthonormal basis of the directions the stage sees
    MatS H;                       // reduced Hessian (when R is set)
    VecS g;                       // reduced linear term (when R is set)
    std::optional<VecS> y0, free; // reduced (when R is set)
    StagePoint point;             // the certified point in the reduced coordinates
    std::vector<std::int8_t> strict;  // strictly active rows of the point (1), else 0
};

// Bounds on C Z y of a stage: every bound relaxed by kBoundSlack, and never tighter than the
// start point y = 0 once it is feasible (rows.stage_bounds).
void stage_bounds(const VecS& cx, const VecS& ln, const VecS& un, bool feasible, VecS& lo,
                  VecS& hi);

// An orthonormal basis of the directions a stage sees, or nothing when it sees all of them
// (rows.stage_range).
std::optional<MatS> stage_range(const MatS& H, const VecS& g, const MatS& CZ, const VecS& lo,
                                const VecS& hi);

// The first paths of the stage (see the file comment); `deadline` is checked before each path
// after the first.
void stage_first_paths(StageWorkspace& ws, const StageStart& in, const Deadline& deadline,
                       StageFirst& out);

}  // namespace wbc_kernel
