// The active-set corrections of one QP stage and their tightening, compiled: the twins of
// correct_active_set's guessed-set corrections (wbc/solvers/qp/active_set.py), of
// signed_multipliers (wbc/solvers/qp/equality.py) and of tighten (wbc/solvers/qp/refine.py),
// with the same decisions, thresholds and tie rules, on the exact KKT point and certificate of
// StageWorkspace.
#pragma once

#include <chrono>
#include <cstdint>
#include <vector>

#include "qp_stage.hpp"

namespace wbc_kernel {

//: Guess margins (GUESS_NEAR, GUESS_WIDE) and the tie tolerance of the corrections (TIE).
constexpr double kGuessNear = 1e-7;
constexpr double kGuessWide = 1e-4;
constexpr double kTie = 1e-12;
//: Certificate tolerances (PRIMAL_TOL, STATIONARITY_TOL, DUAL_TOL, COMPLEMENTARITY_TOL,
//: GAP_TOL of wbc/solvers/qp/certificate.py).
constexpr double kPrimalTol = 1e-8;
constexpr double kStationarityTol = 1e-8;
constexpr double kDualTol = 1e-9;
constexpr double kComplementarityTol = 1e-8;
constexpr double kGapTol = 1e-10;
//: Tightening thresholds and bound (TIGHT, ROUND_OFF, MAX_CHANGES of refine.py).
constexpr double kTight = 1e-11;
constexpr double kRoundOff = 1e-12;
constexpr int kMaxChanges = 40;

// Whether every residual is within its tolerance.
bool passed(const KKTResiduals& r);

// A monotonic deadline given as the time left (s) when it is made; +inf: none.
class Deadline {
public:
    explicit Deadline(double remaining);
    bool expired() const;

private:
    std::chrono::steady_clock::time_point end_;
    bool none_;
};

// One stage (column-major copies, made once per call).
struct Stage {
    MatS H, C;
    VecS g, lo, hi;
};

// A certified point: y (n), z (m), side (+1 upper, −1 lower, 0 free), its residuals and the
// corrections that reached it.
struct StagePoint {
    VecS y, z;
    std::vector<std::int8_t> side;
    KKTResiduals cert;
    int corrections = 0;
};

// The stage's objective ½ yᵀ H y + gᵀ y.
inline double objective(const Stage& s, const VecS& y) {
    return 0.5 * y.dot(s.H * y) + s.g.dot(y);
}

// Corrections of the guessed active set from (y, z) (z may be null) until the certificate
// passes: true with `out` set, false when it does not within max_corrections (cycle, a
// consistent set that fails, a non-finite solve, the deadline). With `start` (one entry per
// row: +1 upper, -1 lower, 0 free), y is the start of that set's KKT point, and the
// corrections run from that point and its multipliers (one call instead of two). With
// `feasible`, a failure leaves there the feasible point of least objective the corrections
// solved (primal residual within kPrimalTol), empty when none was: where the start is not
// feasible, the fallbacks start from it.
bool guessed_set_corrections(StageWorkspace& ws, const Stage& s, const VecS& y, const VecS* z,
                             int max_corrections, const Deadline& deadline, StagePoint& out,
                             const std::vector<std::int8_t>* start = nullptr,
                             VecS* feasible = nullptr);

// The stage's exact optimum from a certified point (refine.tighten); `point` is left as it is
// (and false returned) when no change is due or the tightened point is not accepted.
bool tighten(StageWorkspace& ws, const Stage& s, StagePoint& point, const Deadline& deadline);

// The first index whose value ties with the largest within kTie × max(1, |largest|), NumPy's
// semantics for the rest (a NaN is the largest, an infinite largest ties only with itself).
Eigen::Index first_max_tied(const VecS& a);

// NNLS multipliers of the held rows with the sign of their side (m), zero off them.
VecS signed_multipliers(const Stage& s, const std::vector<std::int8_t>& side, const VecS& y);

}  // namespace wbc_kernel
