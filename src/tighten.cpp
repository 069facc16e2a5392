// Tightening of a certified stage point to the stage's exact optimum (see active_set.hpp).
#include <algorithm>
#include <cmath>
#include <limits>

#include "active_set.hpp"

namespace wbc_kernel {

namespace {

using Side = std::vector<std::int8_t>;

// How far each held row's multiplier has the wrong sign, 0 on rows whose bounds are within
// `ranged_tol` of each other (either sign holds them) (refine._wrong_sign).
VecS wrong_sign(const Stage& s, const VecS& z, const Side& side, double ranged_tol) {
    VecS wrong = VecS::Zero(z.size());
    for (Eigen::Index i = 0; i < z.size(); ++i) {
        if (!(s.hi(i) - s.lo(i) > ranged_tol)) continue;
        if (side[i] > 0) wrong(i) = -z(i);
        if (side[i] < 0) wrong(i) = z(i);
    }
    return wrong;
}

// One change of the set towards the exact optimum; false when none is due (refine._change).
bool change(const Stage& s, const VecS& y, const VecS& z, Side& side) {
    const Eigen::Index m = s.C.rows();
    if (m == 0) return false;
    const VecS cy = s.C * y;
    const double tol_p = kTight * std::max(1.0, inf_norm(cy));
    VecS worst(m);
    for (Eigen::Index i = 0; i < m; ++i) {
        worst(i) = side[i] == 0 ? std::max(cy(i) - s.hi(i), s.lo(i) - cy(i))
                                : -std::numeric_limits<double>::infinity();
    }
    Eigen::Index i = 0;
    if (worst.maxCoeff(&i) > tol_p) {
        side[i] = (cy(i) - s.hi(i)) >= (s.lo(i) - cy(i)) ? 1 : -1;
        return true;
    }
    const VecS wrong = wrong_sign(s, z, side, tol_p);
    const double tol_d = kTight * std::max(inf_norm(z), inf_norm(s.g));
    Eigen::Index j = 0;
    if (wrong.maxCoeff(&j) > tol_d) {
        side[j] = 0;
        return true;
    }
    return false;
}

// The least-squares multipliers of the held rows at y (m), zero off them (from the last KKT
// point's factorization when it held these rows).
VecS least_squares_multipliers(const StageWorkspace& ws, const Stage& s, const VecS& y,
                               const Side& side) {
    const Eigen::Index m = s.C.rows();
    VecS z = VecS::Zero(m);
    const auto k = std::count_if(side.begin(), side.end(), [](std::int8_t v) { return v != 0; });
    if (k == 0) return z;
    MatS CA(k, s.C.cols());
    for (Eigen::Index i = 0, j = 0; i < m; ++i) {
        if (side[i] != 0) CA.row(j++) = s.C.row(i);
    }
    const VecS za = ws.held_multipliers(CA, -(s.H * y + s.g));
    for (Eigen::Index i = 0, j = 0; i < m; ++i) {
        if (side[i] != 0) z(i) = za(j++);
    }
    return z;
}

// The least-squares multipliers, or the NNLS ones when those have the wrong sign and NNLS
// fits as well (refine._multipliers).
VecS multipliers(const Stage& s, const VecS& y, VecS z, const Side& side) {
    if (s.C.rows() == 0) return z;
    const double tol_d = kTight * std::max(inf_norm(z), inf_norm(s.g));
    if (wrong_sign(s, z, side, 0.0).maxCoeff() <= tol_d) return z;
    VecS zn = signed_multipliers(s, side, y);
    const VecS Hy = s.H * y;
    const double stat = inf_norm(Hy + s.g + s.C.transpose() * zn);
    const double scale = std::max({inf_norm(s.g), inf_norm(Hy), 1e-12});
    return stat <= kTight * scale ? zn : z;
}

}  // namespace

bool tighten(StageWorkspace& ws, const Stage& s, StagePoint& point, const Deadline& deadline) {
    Side side = point.side;
    VecS y = point.y, yn, zn;
    // the given multipliers may be sign-constrained ones (NNLS) that hide a held row pulling
    // the point to its bound: the least-squares ones at the same point show it
    VecS z = multipliers(s, y, least_squares_multipliers(ws, s, y, side), side);
    std::vector<Side> seen{side};
    bool settled = false;
    int changes = 0;
    for (; changes < kMaxChanges; ++changes) {
        if (!change(s, y, z, side)) {
            settled = true;
            break;
        }
        if (std::find(seen.begin(), seen.end(), side) != seen.end() || deadline.expired()) {
            return false;  // cycling (or out of time): keep the certified point
        }
        seen.push_back(side);
        ws.kkt_point(s.H, s.g, s.C, s.lo, s.hi, side.data(), y, yn, zn);
        y = yn;
        if (!y.allFinite()) return false;
        z = multipliers(s, y, zn, side);
    }
    if (!settled || changes == 0) return false;
    const double f0 = objective(s, point.y), f1 = objective(s, y);
    if (f1 > f0 + kRoundOff * std::max(1.0, std::abs(f0))) return false;
    if (!(y.allFinite() && z.allFinite())) return false;
    const KKTResiduals cert = ws.certify(s.H, s.g, s.C, s.lo, s.hi, y, z);
    if (!passed(cert)) return false;
    point = StagePoint{y, z, side, cert, point.corrections};
    return true;
}

}  // namespace wbc_kernel
