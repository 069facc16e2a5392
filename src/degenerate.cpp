// Degenerate vertices of one QP stage (see degenerate.hpp).
#include "degenerate.hpp"

#include <cmath>
#include <limits>
#include <vector>

namespace wbc_kernel {

namespace {

using Side = std::vector<std::int8_t>;
using Rows = std::vector<Eigen::Index>;

MatS rows_of(const MatS& C, const Rows& idx) {
    MatS out(static_cast<Eigen::Index>(idx.size()), C.cols());
    for (size_t k = 0; k < idx.size(); ++k) out.row(static_cast<Eigen::Index>(k)) = C.row(idx[k]);
    return out;
}

// Singular values above kDegenerateWellConditioned of the largest (degenerate._rank).
Eigen::Index well_rank(const MatS& Cs) {
    if (Cs.rows() == 0) return 0;
    const VecS sv = Eigen::JacobiSVD<MatS>(Cs).singularValues();
    if (sv.size() == 0) return 0;
    Eigen::Index r = 0;
    for (Eigen::Index i = 0; i < sv.size(); ++i) r += sv(i) > kDegenerateWellConditioned * sv(0);
    return r;
}

bool with_margin(const KKTResiduals& r) {
    const double k = kDegenerateMargin;
    return r.primal <= k * kPrimalTol && r.stationarity <= k * kStationarityTol &&
           r.dual <= k * kDualTol && r.complementarity <= k * kComplementarityTol &&
           r.gap <= k * kGapTol;
}

// The next combination of `size` out of `total` in lexicographic order (false after the last).
bool next_combination(std::vector<Eigen::Index>& pick, Eigen::Index total) {
    const auto size = static_cast<Eigen::Index>(pick.size());
    for (Eigen::Index i = size - 1; i >= 0; --i) {
        if (pick[i] < total - size + i) {
            ++pick[i];
            for (Eigen::Index j = i + 1; j < size; ++j) pick[j] = pick[j - 1] + 1;
            return true;
        }
    }
    return false;
}

// The certified point with the rows `held` held at the sides `near_side` gives them, or false
// (degenerate._try); infeasible points are rejected before the certificate.
bool try_set(StageWorkspace& ws, const Stage& s, const VecS& y, const Rows& held,
             const Side& near_side, double rcond, int k, StagePoint& out) {
    Side side(s.C.rows(), 0);
    for (Eigen::Index i : held) side[i] = near_side[i];
    VecS yp, zp;
    ws.kkt_point(s.H, s.g, s.C, s.lo, s.hi, side.data(), y, yp, zp, rcond);
    if (!yp.allFinite()) return false;
    const VecS cy = s.C * yp;
    for (Eigen::Index i = 0; i < cy.size(); ++i) {
        if (cy(i) < s.lo(i) - kPrimalTol || cy(i) > s.hi(i) + kPrimalTol) return false;
    }
    KKTResiduals cert = ws.certify(s.H, s.g, s.C, s.lo, s.hi, yp, zp);
    if (!passed(cert)) {
        zp = signed_multipliers(s, side, yp);
        cert = ws.certify(s.H, s.g, s.C, s.lo, s.hi, yp, zp);
    }
    if (!passed(cert)) return false;
    out = StagePoint{yp, zp, side, cert, k};
    return true;
}

}  // namespace

bool resolve_degenerate_vertex(StageWorkspace& ws, const Stage& s, const VecS& y,
                               const Deadline& deadline, StagePoint& out) {
    const Eigen::Index n = y.size(), m = s.C.rows();
    const VecS cy = s.C * y;
    Rows near;
    Side near_side(m, 0);
    for (Eigen::Index i = 0; i < m; ++i) {
        const double m_lo = cy(i) - s.lo(i), m_hi = s.hi(i) - cy(i);
        if (std::min(m_lo, m_hi) <= kDegenerateNear) {
            near.push_back(i);
            near_side[i] = m_hi <= m_lo ? 1 : -1;
        }
    }
    const auto count = static_cast<Eigen::Index>(near.size());
    if (n == 0 || count == 0 || count > kDegenerateMaxRows) return false;
    const Eigen::Index rank = well_rank(rows_of(s.C, near));
    if (rank == count) return false;  // independent rows: not a degenerate vertex
    // the held sets in order (every near row, then the well-conditioned subsets, fewer rows
    // first, then the smallest indices), formed as they are tried
    bool have_first = false, found = false;
    StagePoint first, point;
    int k = 0;
    // false: stop (a point with a margin, the deadline or the subset bound)
    auto attempt = [&](const Rows& held) {
        if (k >= kDegenerateMaxSubsets || (k && deadline.expired())) return false;
        const double rcond = k == 0 ? kDegenerateWellConditioned : kKktRcond;
        ++k;
        if (!try_set(ws, s, y, held, near_side, rcond, k, point)) return true;
        if (with_margin(point.cert)) {
            found = true;
            return false;
        }
        if (!have_first) {
            first = point;
            have_first = true;
        }
        return true;
    };
    bool go = attempt(near);
    for (Eigen::Index size = 1; go && size <= std::min(rank, n); ++size) {
        std::vector<Eigen::Index> pick(size);
        for (Eigen::Index i = 0; i < size; ++i) pick[i] = i;
        do {
            Rows idx;
            for (Eigen::Index p : pick) idx.push_back(near[p]);
            if (well_rank(rows_of(s.C, idx)) == size) go = attempt(idx);
        } while (go && next_combination(pick, count));
    }
    if (found) {
        out = std::move(point);
        return true;
    }
    if (have_first) out = std::move(first);
    return have_first;
}

}  // namespace wbc_kernel
