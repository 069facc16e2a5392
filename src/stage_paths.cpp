// The first paths of one cascade stage in one call (see stage_paths.hpp).
#include "stage_paths.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "certified.hpp"

namespace wbc_kernel {

namespace {

using Side = std::vector<std::int8_t>;
constexpr double kEps = std::numeric_limits<double>::epsilon();

// A lower bound of λ_min of the symmetric G (its lower triangle) from its Cholesky factor:
// ½ / ‖L⁻¹‖_F² − 2 err, or −1 when G is not positive definite in floating point
// (rows._lambda_min_bound).
double lambda_min_bound(const MatS& G, double err) {
    const Eigen::Index p = G.rows();
    Eigen::LLT<MatS, Eigen::Lower> llt(G);
    if (llt.info() != Eigen::Success) return -1.0;
    const MatS Li = llt.matrixL().solve(MatS::Identity(p, p));
    if (!Li.allFinite()) return -1.0;
    const double n2 = Li.squaredNorm();
    return n2 > 0.0 ? 0.5 / n2 - 2.0 * err : -1.0;
}

// Whether every singular value of S = [H; gᵀ; C_b] provably exceeds twice kStageRangeTol ×
// max(1, ‖S‖_F), from Cholesky bounds on H and on SᵀS (rows._sees_all).
bool sees_all(const MatS& H, const VecS& g, const MatS& Cb) {
    const Eigen::Index p = H.rows();
    const double fro2 = H.squaredNorm() + g.dot(g) + Cb.squaredNorm();
    const double need = 2.0 * kStageRangeTol * std::max(1.0, std::sqrt(fro2));
    double lam = lambda_min_bound(H, (p + 1) * kEps * H.trace());
    if (lam > need) {  // (else lam − ‖H − Hᵀ‖_F ≤ need: the asymmetry need not be formed)
        if (lam - (H - H.transpose()).norm() > need) return true;
    }
    MatS G = H.transpose() * H;
    G.noalias() += g * g.transpose();
    G.noalias() += Cb.transpose() * Cb;
    const double err = (p + 1) * kEps * G.trace() +
                       static_cast<double>(Cb.rows() + p + 2) * kEps * fro2;
    lam = lambda_min_bound(G, err);
    return lam > need * need;
}

// Which multipliers mark strictly active rows (paths._strict), over the held rows.
Side strict_rows(const MatS& H, const VecS& g, const StagePoint& p) {
    const Eigen::Index m = p.z.size();
    Side strict(m, 0);
    double big = 0.0;
    bool any = false;
    for (Eigen::Index i = 0; i < m; ++i) {
        if (p.side[i] == 0) continue;
        any = true;
        big = std::max(big, std::abs(p.z(i)));
    }
    if (!any) return strict;
    const double scale = std::max(1.0, inf_norm(g));
    if (inf_norm(H * p.y + g) <= kStrictGrad * scale || big == 0.0) return strict;
    for (Eigen::Index i = 0; i < m; ++i) {
        if (p.side[i] != 0 && std::abs(p.z(i)) > kStrictDual * big) strict[i] = 1;
    }
    return strict;
}

// The stage's unconstrained optimum when it meets every row, certified with zero multipliers
// (paths._free_optimum): `free` when given, else the minimum-norm solution of H y = −g.
bool free_optimum(StageWorkspace& ws, const MatS& H, const VecS& g, const MatS& CZ,
                  const VecS& lo, const VecS& hi, const std::optional<VecS>& free,
                  StagePoint& out) {
    const VecS y = free ? *free : least_squares(H, -g, kKktRcond);
    if (!y.allFinite()) return false;
    const Eigen::Index m = CZ.rows();
    if (m) {
        const VecS cy = CZ * y;
        for (Eigen::Index i = 0; i < m; ++i) {
            if (cy(i) < lo(i) || cy(i) > hi(i)) return false;  // a limit binds
        }
    }
    const VecS z = VecS::Zero(m);
    const KKTResiduals cert = ws.certify(H, g, CZ, lo, hi, y, z);
    if (!passed(cert)) return false;
    out = StagePoint{y, z, Side(m, 0), cert, 0};
    return true;
}

}  // namespace

void stage_bounds(const VecS& cx, const VecS& ln, const VecS& un, bool feasible, VecS& lo,
                  VecS& hi) {
    lo = (ln.array() - kBoundSlack) - cx.array();
    hi = (un.array() + kBoundSlack) - cx.array();
    if (feasible) {
        lo = lo.cwiseMin(0.0);
        hi = hi.cwiseMax(0.0);
    }
}

std::optional<MatS> stage_range(const MatS& H, const VecS& g, const MatS& CZ, const VecS& lo,
                                const VecS& hi) {
    const Eigen::Index p = H.rows(), m = CZ.rows();
    Eigen::Index mb = 0;
    for (Eigen::Index i = 0; i < m; ++i) mb += std::isfinite(lo(i)) || std::isfinite(hi(i));
    MatS Cb(mb, p);
    for (Eigen::Index i = 0, j = 0; i < m; ++i) {
        if (std::isfinite(lo(i)) || std::isfinite(hi(i))) Cb.row(j++) = CZ.row(i);
    }
    if (p && sees_all(H, g, Cb)) return std::nullopt;
    MatS S(p + 1 + mb, p);
    S << H, g.transpose(), Cb;
    if (S.size() == 0) return std::nullopt;
    Eigen::BDCSVD<MatS> svd(S, Eigen::ComputeThinV);
    const VecS& sv = svd.singularValues();
    if (sv.size() == 0) return std::nullopt;
    const double tol = kStageRangeTol * std::max(1.0, sv(0));
    Eigen::Index r = 0;
    for (Eigen::Index i = 0; i < sv.size(); ++i) r += sv(i) > tol;
    if (r >= p) return std::nullopt;
    return MatS(svd.matrixV().leftCols(r));
}

void stage_first_paths(StageWorkspace& ws, const StageStart& in, const Deadline& deadline,
                       StageFirst& out) {
    const Eigen::Index m = in.CZ.rows();
    out = StageFirst{};
    stage_bounds(in.cx, in.ln, in.un, in.feasible, out.lo, out.hi);
    out.CZ = in.CZ;
    if (in.feasible && m) {  // rows that cannot change in the stage: zeroed, bounds opened
        for (Eigen::Index i = 0; i < m; ++i) {
            const bool frozen = !in.frozen.empty() && in.frozen[static_cast<size_t>(i)];
            if (frozen || out.CZ.row(i).squaredNorm() <= kConstantRow * kConstantRow) {
                out.CZ.row(i).setZero();
                out.lo(i) = -std::numeric_limits<double>::infinity();
                out.hi(i) = std::numeric_limits<double>::infinity();
            }
        }
    }
    // the level's unconstrained optimum, tried on the whole basis first
    const bool early = in.kkt_first && in.free && in.feasible;
    if (early && free_optimum(ws, in.H, in.g, out.CZ, out.lo, out.hi, in.free, out.point)) {
        out.path = FirstPath::unconstrained;
        out.strict.assign(static_cast<size_t>(m), 0);
        return;
    }
    const MatS* H = &in.H;
    const VecS* g = &in.g;
    if (in.feasible) out.R = stage_range(in.H, in.g, out.CZ, out.lo, out.hi);
    out.y0 = in.y0;
    out.free = in.free;
    if (out.R) {
        const MatS& R = *out.R;
        if (R.cols() == 0) {
            out.path = FirstPath::skipped;
            return;
        }
        out.H = R.transpose() * in.H * R;
        out.g = R.transpose() * in.g;
        out.CZ = out.CZ * R;
        if (out.y0) out.y0 = R.transpose() * *out.y0;
        if (out.free) out.free = R.transpose() * *out.free;
        H = &out.H;
        g = &out.g;
    }
    if (!in.kkt_first) return;
    if (!early) {
        if (deadline.expired()) return;
        if (free_optimum(ws, *H, *g, out.CZ, out.lo, out.hi, out.free, out.point)) {
            out.path = FirstPath::unconstrained;
            out.strict.assign(static_cast<size_t>(m), 0);
            return;
        }
    }
    if (!in.start || deadline.expired()) return;
    const VecS y = out.y0 ? *out.y0 : VecS::Zero(H->rows());
    const Stage s{*H, out.CZ, *g, out.lo, out.hi};
    // the corrections alone: where they fail, the regularized path that follows is cheaper
    // than the fallbacks (hundreds of primal steps on a degenerate stage)
    if (!certified_optimum(ws, s, y, nullptr, kKktFirstCorrections, deadline, &*in.start,
                           out.point, false)) {
        return;
    }
    out.path = FirstPath::kkt_first;
    out.strict = strict_rows(*H, *g, out.point);
}

}  // namespace wbc_kernel
