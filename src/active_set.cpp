// Active-set corrections and tightening of one QP stage (see active_set.hpp).
#include "active_set.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "nnls.hpp"

namespace wbc_kernel {

namespace {

using Side = std::vector<std::int8_t>;
constexpr double kInf = std::numeric_limits<double>::infinity();

bool seen_before(const std::vector<Side>& seen, const Side& side) {
    return std::find(seen.begin(), seen.end(), side) != seen.end();
}

// NumPy's np.maximum: NaN when either is NaN.
double nan_max(double a, double b) {
    return (std::isnan(a) || std::isnan(b)) ? std::numeric_limits<double>::quiet_NaN()
                                            : std::max(a, b);
}

bool passes_but_gap(const KKTResiduals& r) {
    return r.primal <= kPrimalTol && r.stationarity <= kStationarityTol && r.dual <= kDualTol &&
           r.complementarity <= kComplementarityTol;
}

KKTResiduals certify_point(StageWorkspace& ws, const Stage& s, const VecS& y, const VecS& z) {
    if (!(y.allFinite() && z.allFinite())) {
        KKTResiduals r;
        r.primal = r.stationarity = r.dual = r.complementarity = kInf;
        return r;
    }
    // the corrections only ask whether a point passes: no face gap where another test fails
    return ws.certify(s.H, s.g, s.C, s.lo, s.hi, y, z, &passes_but_gap);
}

// Rows near a bound, or within the wider margin with a matching multiplier
// (active_set.guess_active_set).
Side guess(const Stage& s, const VecS& y, const VecS* z) {
    const Eigen::Index m = s.C.rows();
    const VecS cy = s.C * y;
    const bool use_z = z != nullptr && z->size() == m && z->allFinite();
    const double zt = use_z ? 1e-9 * std::max(1.0, inf_norm(*z)) : 0.0;
    Side side(m, 0);
    for (Eigen::Index i = 0; i < m; ++i) {
        const double m_lo = cy(i) - s.lo(i), m_hi = s.hi(i) - cy(i);
        const bool hi_side = m_hi <= m_lo;
        bool upper = m_hi <= kGuessNear && hi_side;
        bool lower = m_lo <= kGuessNear && !hi_side;
        if (use_z) {
            upper = upper || (m_hi <= kGuessWide && hi_side && (*z)(i) > zt);
            lower = lower || (m_lo <= kGuessWide && !hi_side && (*z)(i) < -zt);
        }
        side[i] = upper ? 1 : (lower ? -1 : 0);
    }
    return side;
}

// How far each held row's multiplier has the wrong sign (0 on free rows).
VecS wrong_sign(const VecS& z, const Side& side) {
    VecS wrong = VecS::Zero(z.size());
    for (Eigen::Index i = 0; i < z.size(); ++i) {
        if (side[i] > 0) wrong(i) = -z(i);
        if (side[i] < 0) wrong(i) = z(i);
    }
    return wrong;
}

// One correction of a set whose point fails: the most violated row joins it, else the row
// whose multiplier has the worst sign leaves it. False when neither applies.
bool correct(const Stage& s, const VecS& yp, const VecS& zp, Side& side) {
    const Eigen::Index m = s.C.rows();
    if (m == 0) return false;
    const VecS cy = s.C * yp;
    const VecS v_hi = cy - s.hi, v_lo = s.lo - cy;
    VecS worst(m);
    for (Eigen::Index i = 0; i < m; ++i) worst(i) = nan_max(v_hi(i), v_lo(i));
    const Eigen::Index i = first_max_tied(worst);
    if (worst(i) > kPrimalTol) {
        side[i] = v_hi(i) >= v_lo(i) ? 1 : -1;
        return true;
    }
    const VecS wrong = wrong_sign(zp, side);
    const Eigen::Index j = first_max_tied(wrong);
    if (wrong(j) <= 0.0) return false;  // stationarity or complementarity fails on a consistent set
    side[j] = 0;
    return true;
}

}  // namespace

// The first index whose value ties with the largest within kTie × max(1, |largest|), NumPy's
// semantics for the rest: a NaN is the largest (the first NaN), an infinite largest ties only
// with itself (active_set._first_max).
Eigen::Index first_max_tied(const VecS& a) {
    for (Eigen::Index i = 0; i < a.size(); ++i) {
        if (std::isnan(a(i))) return i;
    }
    const double top = a.maxCoeff();
    const double bar = std::isfinite(top) ? top - kTie * std::max(1.0, std::abs(top)) : top;
    for (Eigen::Index i = 0; i < a.size(); ++i) {
        if (a(i) >= bar) return i;
    }
    return 0;
}

bool passed(const KKTResiduals& r) { return passes_but_gap(r) && r.gap <= kGapTol; }

Deadline::Deadline(double remaining) : none_(!(remaining < 1e9)) {
    if (!none_) {
        end_ = std::chrono::steady_clock::now() +
               std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                   std::chrono::duration<double>(remaining));
    }
}

bool Deadline::expired() const { return !none_ && std::chrono::steady_clock::now() > end_; }

VecS signed_multipliers(const Stage& s, const Side& side, const VecS& y) {
    const Eigen::Index m = s.C.rows(), n = s.C.cols();
    VecS z = VecS::Zero(m);
    const auto k = static_cast<Eigen::Index>(std::count_if(side.begin(), side.end(),
                                                          [](std::int8_t v) { return v != 0; }));
    if (k == 0 || n == 0) return z;
    MatS A(n, k);
    for (Eigen::Index i = 0, j = 0; i < m; ++i) {
        if (side[i] != 0) A.col(j++) = double(side[i]) * s.C.row(i).transpose();
    }
    VecS x;
    if (!nnls(std::move(A), -(s.H * y + s.g), static_cast<int>(50 * k), x)) return z;
    for (Eigen::Index i = 0, j = 0; i < m; ++i) {
        if (side[i] != 0) z(i) = double(side[i]) * x(j++);
    }
    return z;
}

bool guessed_set_corrections(StageWorkspace& ws, const Stage& s, const VecS& y, const VecS* z,
                             int max_corrections, const Deadline& deadline, StagePoint& out,
                             const std::vector<std::int8_t>* start, VecS* feasible) {
    if (start != nullptr) {
        // the start set's KKT point from y, then the corrections from that point and its
        // multipliers (the set guessed there: the start set itself unless a row it leaves free
        // sits on its bound there); their first solve from that point refines it (a point
        // solved from a far start carries round-off of the far step, 1e-9 of a level's cost)
        VecS y1, z1;
        ws.kkt_point(s.H, s.g, s.C, s.lo, s.hi, start->data(), y, y1, z1);
        if (!y1.allFinite()) return false;
        return guessed_set_corrections(ws, s, y1, &z1, max_corrections, deadline, out, nullptr,
                                       feasible);
    }
    Side side = guess(s, y, z);
    VecS yp, zp;
    std::vector<Side> seen;
    double least = kInf;  // the objective at *feasible
    if (feasible != nullptr) feasible->resize(0);
    for (int k = 0; k <= max_corrections; ++k) {
        if (k && deadline.expired()) return false;
        if (seen_before(seen, side)) return false;  // cycling: the set came back
        seen.push_back(side);
        ws.kkt_point(s.H, s.g, s.C, s.lo, s.hi, side.data(), y, yp, zp);
        KKTResiduals cert = certify_point(ws, s, yp, zp);
        const bool finite = yp.allFinite();
        // sign-constrained multipliers change z only: they cannot mend a point that breaks a
        // row (the primal residual is y's), so the NNLS runs only on a primal-feasible point
        if (!passed(cert) && finite && cert.primal <= kPrimalTol) {
            VecS zn = signed_multipliers(s, side, yp);
            const KKTResiduals cn = certify_point(ws, s, yp, zn);
            if (passed(cn)) {
                cert = cn;
                zp = std::move(zn);
            }
        }
        if (passed(cert)) {
            out = StagePoint{yp, zp, side, cert, k};
            return true;
        }
        if (feasible != nullptr && finite && cert.primal <= kPrimalTol) {
            const double f = objective(s, yp);
            if (f < least) {
                least = f;
                *feasible = yp;
            }
        }
        if (!finite || !correct(s, yp, zp, side)) return false;
    }
    return false;
}

}  // namespace wbc_kernel
