// Primal active-set steps of one QP stage (see primal.hpp).
#include "primal.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>
#include <vector>

namespace wbc_kernel {

namespace {

using Side = std::vector<std::int8_t>;
using Mask = std::vector<bool>;
constexpr double kInf = std::numeric_limits<double>::infinity();

// Rank of the held rows at KKT_RCOND of their largest singular value (active_set._rank).
Eigen::Index held_rank(const Stage& s, const Side& side) {
    Eigen::Index k = 0;
    for (auto v : side) k += v != 0;
    if (k == 0) return 0;
    MatS CA(k, s.C.cols());
    for (Eigen::Index i = 0, j = 0; i < s.C.rows(); ++i) {
        if (side[i] != 0) CA.row(j++) = s.C.row(i);
    }
    const VecS sv = Eigen::JacobiSVD<MatS>(CA).singularValues();
    if (sv.size() == 0) return 0;
    Eigen::Index r = 0;
    for (Eigen::Index i = 0; i < sv.size(); ++i) r += sv(i) > kKktRcond * sv(0);
    return r;
}

// What the working set's optimum calls for (active_set._at_working_optimum).
struct AtOptimum {
    enum Kind { kStuck, kCertified, kLeave, kRelease, kStep } kind = kStuck;
    Eigen::Index row = -1;  // kLeave
    Mask release;           // kRelease
    VecS step;              // kStep
    double reach = kInf;    // kStep
};

AtOptimum at_working_optimum(StageWorkspace& ws, const Stage& s, const VecS& y, const VecS& zp,
                             const Side& side, int k, bool stalled, StagePoint& out) {
    AtOptimum at;
    const Eigen::Index m = s.C.rows();
    const VecS zn = signed_multipliers(s, side, y);
    const KKTResiduals cert = ws.certify(s.H, s.g, s.C, s.lo, s.hi, y, zn);
    if (passed(cert)) {
        out = StagePoint{y, zn, side, cert, k};
        at.kind = AtOptimum::kCertified;
        return at;
    }
    Eigen::Index held = 0;
    for (auto v : side) held += v != 0;
    const VecS Hy = s.H * y;
    if (held > held_rank(s, side)) {
        const VecS r = -(Hy + s.g + s.C.transpose() * zn);
        const double rr = r.dot(r);
        const double bar = kStationarityTol * std::max({inf_norm(s.g), inf_norm(Hy), 1e-12});
        if (rr > bar * bar) {
            if (stalled) {
                const VecS cr = s.C * r;
                at.release.assign(m, false);
                bool any = false;
                for (Eigen::Index i = 0; i < m; ++i) {
                    const double in = side[i] > 0 ? cr(i) : -cr(i);
                    if (side[i] != 0 && zn(i) == 0.0 && in < -1e-9 * std::sqrt(rr)) {
                        at.release[i] = any = true;
                    }
                }
                if (any) {
                    at.kind = AtOptimum::kRelease;
                    return at;
                }
            }
            const double curv = r.dot(s.H * r);
            at.kind = AtOptimum::kStep;
            at.step = r;
            at.reach = curv > 1e-14 * rr ? rr / curv : kInf;
            return at;
        }
    }
    VecS wrong = VecS::Zero(m);
    for (Eigen::Index i = 0; i < m; ++i) wrong(i) = side[i] > 0 ? -zp(i) : (side[i] < 0 ? zp(i) : 0.0);
    const Eigen::Index j = m ? first_max_tied(wrong) : 0;
    if (m && wrong(j) > kDualTol * std::max(1.0, inf_norm(zp))) {
        at.kind = AtOptimum::kLeave;
        at.row = j;
        return at;
    }
    // stationarity fails on a consistent set: a zero-curvature descent direction
    VecS step = -(Hy + s.g + s.C.transpose() * zp);
    if (inf_norm(s.H * step) > 1e-9 * std::max(1.0, inf_norm(step))) return at;  // stuck
    at.kind = AtOptimum::kStep;
    at.step = std::move(step);
    return at;
}

// Move y along step up to reach or until a free row blocks; a row that just left the set
// (`dropped`: the side it was held at) does not block at that bound, only at its other one. The
// blocking row joins the set (active_set._ratio_step). False when the step is unbounded.
bool ratio_step(const Stage& s, VecS& y, const VecS& step, double reach, Side& side,
                const Side& dropped, bool& blocked) {
    const Eigen::Index m = s.C.rows();
    const VecS cs = s.C * step, cy = s.C * y;
    VecS t_hi = VecS::Constant(m, kInf), t_lo = VecS::Constant(m, kInf), t(m);
    for (Eigen::Index i = 0; i < m; ++i) {
        const bool free = side[i] == 0;
        const std::int8_t left = dropped.size() ? dropped[i] : std::int8_t(0);
        if (free && left != 1 && cs(i) > 1e-14) t_hi(i) = (s.hi(i) - cy(i)) / cs(i);
        if (free && left != -1 && cs(i) < -1e-14) t_lo(i) = (s.lo(i) - cy(i)) / cs(i);
        t(i) = std::max(std::min(t_hi(i), t_lo(i)), 0.0);
    }
    const Eigen::Index i = m ? first_max_tied(-t) : 0;
    const double alpha = m ? std::min(reach, t(i)) : reach;
    if (!std::isfinite(alpha)) return false;
    y += alpha * step;
    blocked = m && t(i) <= reach;
    if (blocked) side[i] = t_hi(i) <= t_lo(i) ? 1 : -1;
    return true;
}

//: Relative change of the objective under which it did not decrease between two visits of a
//: working set (active_set.CYCLE_ROUND_OFF).
constexpr double kCycleRoundOff = 1e-15;

//: Returns to a working set without descent that make a cycle (active_set.CYCLE_RETURNS).
constexpr int kCycleReturns = 3;

// A working set left at its optimum (with the stalled flag), the objective there and how many
// times it came back since without descent (active_set._came_back).
struct SeenSet {
    Side side;
    bool stalled;
    double f;
    int returns;
};
using Seen = std::vector<SeenSet>;

// Whether the set is left at its optimum for the kCycleReturns-th time without the objective f
// having decreased (beyond kCycleRoundOff): a cycle of a degenerate vertex. Records f otherwise.
bool came_back(Seen& seen, const Side& side, bool stalled, double f) {
    for (auto& entry : seen) {
        if (entry.stalled != stalled || entry.side != side) continue;
        if (f >= entry.f - kCycleRoundOff * std::max(1.0, std::abs(entry.f))) {
            return ++entry.returns >= kCycleReturns;
        }
        entry.f = f;
        entry.returns = 0;
        return false;
    }
    seen.push_back({side, stalled, f, 0});
    return false;
}

}  // namespace

bool primal_active_set(StageWorkspace& ws, const Stage& s, const VecS& y0, int max_steps,
                       const Deadline& deadline, StagePoint& out) {
    const Eigen::Index m = s.C.rows();
    VecS y = y0;
    Side side(m, 0);
    {
        const VecS cy = s.C * y;
        for (Eigen::Index i = 0; i < m; ++i) {
            if (s.hi(i) - cy(i) <= kGuessNear) side[i] = 1;
            else if (cy(i) - s.lo(i) <= kGuessNear) side[i] = -1;
        }
    }
    bool full = false;
    Side dropped;  // rows that just left the set (the side held): no block there next step
    int stalled = 0;
    Seen seen;
    VecS yp, zp;
    for (int k = 0; k < max_steps; ++k) {
        if (deadline.expired()) return false;
        ws.kkt_point(s.H, s.g, s.C, s.lo, s.hi, side.data(), y, yp, zp);
        if (!yp.allFinite()) return false;
        VecS step = yp - y;
        double reach = 1.0;
        if (full || inf_norm(step) <= 1e-12 * std::max(1.0, inf_norm(y))) {
            AtOptimum at = at_working_optimum(ws, s, y, zp, side, k, stalled >= 3, out);
            if (at.kind == AtOptimum::kCertified) return true;
            if (at.kind == AtOptimum::kStuck) return false;
            if (came_back(seen, side, stalled >= 3, objective(s, y))) return false;  // a cycle
            if (at.kind == AtOptimum::kLeave || at.kind == AtOptimum::kRelease) {
                dropped.assign(m, 0);
                for (Eigen::Index i = 0; i < m; ++i) {
                    const bool leave = at.kind == AtOptimum::kLeave ? i == at.row : bool(at.release[i]);
                    if (leave) dropped[i] = side[i], side[i] = 0;
                }
                full = false;
                stalled = 0;
                continue;
            }
            step = std::move(at.step);
            reach = at.reach;
        }
        const double f0 = objective(s, y);
        bool blocked = false;
        if (!ratio_step(s, y, step, reach, side, dropped, blocked)) return false;
        dropped.clear();
        const double f1 = objective(s, y);
        stalled = f0 - f1 <= 1e-12 * std::max(1.0, std::abs(f0)) ? stalled + 1 : 0;
        full = !blocked && reach == 1.0;
        if (reach != 1.0) {  // a descent step off the working set's optimum: free the rows it left
            const VecS cy = s.C * y;
            for (Eigen::Index i = 0; i < m; ++i) {
                if (side[i] > 0 && !(s.hi(i) - cy(i) <= kGuessNear)) side[i] = 0;
                if (side[i] < 0 && !(cy(i) - s.lo(i) <= kGuessNear)) side[i] = 0;
            }
        }
    }
    return false;
}

}  // namespace wbc_kernel
