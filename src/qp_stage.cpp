// One stage of the QP twin on a given active set (see qp_stage.hpp).
#include "qp_stage.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace wbc_kernel {

namespace {

double inf_norm(const Eigen::Ref<const VecS>& a) {
    return a.size() ? a.cwiseAbs().maxCoeff() : 0.0;
}

}  // namespace

VecS least_squares(const Eigen::Ref<const MatS>& A, const Eigen::Ref<const VecS>& b, double cond) {
    const Eigen::Index m = A.rows(), n = A.cols();
    if (m == 0 || n == 0) return VecS::Zero(n);
    Eigen::CompleteOrthogonalDecomposition<MatS> cod(m, n);
    cod.setThreshold(cond);
    cod.compute(A);
    return cod.solve(b);
}

MatS null_space(const Eigen::Ref<const MatS>& B, double tol) {
    const Eigen::Index p = B.cols();
    if (B.rows() == 0 || p == 0) return MatS::Identity(p, p);
    Eigen::ColPivHouseholderQR<MatS> qr(B.transpose());
    const Eigen::Index k = std::min(p, B.rows());
    Eigen::Index rank = 0;
    for (Eigen::Index i = 0; i < k; ++i) {
        if (std::abs(qr.matrixQR()(i, i)) > tol) ++rank;
    }
    MatS Q = qr.householderQ() * MatS::Identity(p, p);
    return Q.rightCols(p - rank);
}

double face_gap_bound(const Eigen::Ref<const MatS>& H, const Eigen::Ref<const VecS>& g,
                      const Eigen::Ref<const VecS>& rN, const Eigen::Ref<const VecS>& y) {
    const Eigen::Index n = H.rows();
    if (n == 0) return 0.0;
    Eigen::Index j = 0;
    const double h_jj = H.diagonal().maxCoeff(&j);
    // λ_max ≥ every Rayleigh quotient: H_jj, and that of H e_j (usually much closer)
    const VecS v = 0.5 * (H.col(j) + H.row(j).transpose());
    const double vv = v.squaredNorm();
    const double rho = vv > 0.0 ? v.dot(H * v) / vv : 0.0;
    const double lower = std::max(h_jj, rho);
    if (!(lower > 0.0)) return std::numeric_limits<double>::infinity();
    const double upper =
        (0.5 * (H.cwiseAbs() + H.transpose().cwiseAbs())).rowwise().sum().maxCoeff();
    const double cost =
        std::max({1.0, std::abs(0.5 * y.dot(H * y) + g.dot(y)), 0.5 * g.squaredNorm() / upper});
    return 0.5 * rN.squaredNorm() / (kFlatRcond * lower) / cost;
}

double face_gap_on(const Eigen::Ref<const MatS>& H, const Eigen::Ref<const VecS>& g,
                   const Eigen::Ref<const MatS>& N, const Eigen::Ref<const VecS>& y) {
    if (y.size() == 0 || N.cols() == 0) return 0.0;
    const VecS grad = H * y + g;
    MatS P = N.transpose() * H * N;
    P = 0.5 * (P + P.transpose()).eval();
    const VecS rN = N.transpose() * grad;
    // flat is relative to the stage's Hessian, not to P: on a face the held rows leave flat, P
    // is round-off of H, and its own largest eigenvalue is no curvature scale
    const MatS Hs = 0.5 * (H + H.transpose());
    Eigen::SelfAdjointEigenSolver<MatS> eig_h(Hs, Eigen::EigenvaluesOnly);
    const double top_h = eig_h.eigenvalues().maxCoeff();
    const double top = std::max(top_h, 1e-300);
    // the stage's cost scale: ½ ‖g‖² / λ_max(H) bounds its cost at y = 0 from below
    const double start = top_h > 0.0 ? 0.5 * g.squaredNorm() / top_h : 0.0;
    const double cost = std::max({1.0, std::abs(0.5 * y.dot(H * y) + g.dot(y)), start});
    Eigen::LLT<MatS> llt(P);
    const double p_norm = P.cwiseAbs().colwise().sum().maxCoeff();  // ‖P‖₁
    if (llt.info() == Eigen::Success && llt.rcond() * p_norm > kFlatGuard * top) {
        // no flat direction (λ_min(P) ≥ rcond ‖P‖₁ is far above FLAT_RCOND λ_max(H)):
        // Σ (v_iᵀ r)² / λ_i = rᵀ P⁻¹ r
        return 0.5 * rN.dot(llt.solve(rN)) / cost;
    }
    Eigen::SelfAdjointEigenSolver<MatS> eig(P);
    const VecS& lam = eig.eigenvalues();
    const VecS r = eig.eigenvectors().transpose() * rN;
    double sum = 0.0;
    for (Eigen::Index i = 0; i < lam.size(); ++i) {
        const double curv = lam(i) <= kFlatRcond * top ? kFlatRcond * top : lam(i);
        sum += r(i) * r(i) / curv;
    }
    return 0.5 * sum / cost;
}

double face_gap(const Eigen::Ref<const MatS>& H, const Eigen::Ref<const VecS>& g,
                const Eigen::Ref<const MatS>& C_held, const Eigen::Ref<const VecS>& y) {
    const Eigen::Index n = y.size();
    if (n == 0) return 0.0;
    if (C_held.rows() == 0) return face_gap_on(H, g, MatS::Identity(n, n), y);
    const double top = std::max(C_held.cwiseAbs().maxCoeff(), 1e-300);
    return face_gap_on(H, g, null_space(C_held, kKktRcond * top), y);
}

namespace {

//: The one-factorization paths run only on blocks this far from rank deficiency (|R_kk| over
//: |R_00|, rcond estimate of a Cholesky factor): there the minimum-norm solutions are the
//: unique ones and every method gives them to round-off; nearer to deficiency the rank
//: decisions of the reference's solves (pivoted QR at KKT_RCOND) are followed step by step.
constexpr double kWellConditioned = 1e-8;

//: Margin between the Cholesky path's condition estimate and a least-squares rank threshold:
//: with rcond(P) this far above the threshold, the pivoted QR of the reference keeps every
//: direction and both give the unique solution.
constexpr double kThresholdMargin = 1e4;

// w = P⁻¹ rhs by Cholesky when P is well conditioned, else the minimum-norm least squares at
// the relative rank threshold `cond`.
VecS solve_projected(const MatS& P, const VecS& rhs, double cond = kKktRcond) {
    Eigen::LLT<MatS> llt(P);
    const double rc = llt.info() == Eigen::Success ? llt.rcond() : 0.0;
    if (rc > kWellConditioned && rc > kThresholdMargin * cond) return llt.solve(rhs);
    return least_squares(P, rhs, cond);
}

}  // namespace

VecS StageWorkspace::projected_step(const Eigen::Ref<const MatS>& H, const VecS& rhs) const {
    // the rank threshold of the projected Hessian is relative to H: on a face the held rows
    // make flat, P is round-off of H and a threshold relative to P itself would take that
    // round-off for curvature (and step 1e16 times the gradient along it)
    const double p_top = P_.size() ? P_.cwiseAbs().maxCoeff() : 0.0;
    const double floor = kKktRcond * (H.size() ? H.cwiseAbs().maxCoeff() : 0.0);
    if (!(p_top > floor)) return VecS::Zero(rhs.size());
    return solve_projected(P_, rhs, std::max(kKktRcond, floor / p_top));
}

const MatS& StageWorkspace::face_basis() {
    if (!n_ready_) {
        const Eigen::Index n = qr_.rows();
        N_ = (qr_.householderQ() * MatS::Identity(n, n)).rightCols(face_dim_);
        n_ready_ = true;
    }
    return N_;
}

VecS StageWorkspace::face_gradient(const VecS& grad) {
    if (n_ready_) return N_.transpose() * grad;
    return (qr_.householderQ().adjoint() * grad).tail(face_dim_);
}

void StageWorkspace::kkt_point(const Eigen::Ref<const MatS>& H, const Eigen::Ref<const VecS>& g,
                               const Eigen::Ref<const MatS>& C, const Eigen::Ref<const VecS>& lo,
                               const Eigen::Ref<const VecS>& hi, const std::int8_t* side,
                               const Eigen::Ref<const VecS>& y, VecS& yp, VecS& z,
                               double rcond) {
    const Eigen::Index n = y.size(), m = C.rows();
    z.setZero(m);
    held_valid_ = false;
    if (n == 0) {
        yp = y;
        return;
    }
    r_ = -(H * y + g);
    Eigen::Index k = 0;
    for (Eigen::Index i = 0; i < m; ++i) k += side[i] != 0;
    if (k == 0) {
        yp = y + solve_projected(H, r_);
        return;
    }
    CA_.resize(k, n);
    VecS r1(k);
    for (Eigen::Index i = 0, j = 0; i < m; ++i) {
        if (side[i] == 0) continue;
        CA_.row(j) = C.row(i);
        r1(j) = (side[i] > 0 ? hi(i) : lo(i)) - C.row(i).dot(y);
        ++j;
    }
    const double top = std::max(CA_.cwiseAbs().maxCoeff(), 1e-300);
    qr_.compute(CA_.transpose());
    const MatS& QR = qr_.matrixQR();
    full_ = k <= n && std::abs(QR(k - 1, k - 1)) >
                          std::max(kWellConditioned, kThresholdMargin * rcond) * std::abs(QR(0, 0));
    // N = Q₂, the trailing columns of CAᵀ Π = Q R past the rank of the held rows (all k of
    // them when full_, else those with |R_ii| > rcond × their largest entry, as null_space),
    // and P = Nᵀ H N the trailing block of Qᵀ H Q: the reflectors applied on both sides, Q
    // never formed
    const auto hq = qr_.householderQ();
    VecS dp;
    Eigen::Index rank = k;
    if (full_) {
        // CA of full row rank: dp = Q₁ R⁻ᵀ Πᵀ r1 (the minimum-norm solution of CA dp = r1),
        // and below z = Π R⁻¹ Q₁ᵀ (−(H y' + g))
        const auto R = QR.topLeftCorner(k, k).triangularView<Eigen::Upper>();
        VecS t = VecS::Zero(n);
        t.head(k) = R.transpose().solve(qr_.colsPermutation().transpose() * r1);
        dp = hq * t;
    } else {
        dp = least_squares(CA_, r1, rcond);
        rank = 0;
        for (Eigen::Index i = 0; i < std::min(n, k); ++i) rank += std::abs(QR(i, i)) > rcond * top;
    }
    face_dim_ = n - rank;
    n_ready_ = false;
    VecS delta = dp;
    if (face_dim_) {
        W_ = H;
        W_.applyOnTheLeft(hq.adjoint());
        W_.applyOnTheRight(hq);
        P_ = W_.bottomRightCorner(face_dim_, face_dim_);
        VecS u = VecS::Zero(n);
        u.tail(face_dim_) = projected_step(H, (hq.adjoint() * (r_ - H * dp)).tail(face_dim_));
        delta += hq * u;
    }
    yp = y + delta;
    grad_ = -(H * yp + g);
    VecS za;
    if (full_) {
        const auto R = QR.topLeftCorner(k, k).triangularView<Eigen::Upper>();
        const VecS qg = qr_.householderQ().adjoint() * grad_;
        za = qr_.colsPermutation() * R.solve(qg.head(k));
    } else {
        za = least_squares(CA_.transpose(), grad_, kKktRcond);
    }
    for (Eigen::Index i = 0, j = 0; i < m; ++i) {
        if (side[i] != 0) z(i) = za(j++);
    }
    held_ = CA_;
    held_valid_ = true;
}

KKTResiduals StageWorkspace::certify(const Eigen::Ref<const MatS>& H,
                                     const Eigen::Ref<const VecS>& g,
                                     const Eigen::Ref<const MatS>& C,
                                     const Eigen::Ref<const VecS>& lo,
                                     const Eigen::Ref<const VecS>& hi,
                                     const Eigen::Ref<const VecS>& y,
                                     const Eigen::Ref<const VecS>& z) {
    const Eigen::Index m = C.rows();
    KKTResiduals out;
    const VecS cy = C * y;
    const VecS Hy = H * y;
    const VecS Cz = C.transpose() * z;
    double primal = 0.0, comp = 0.0, bad = 0.0;
    Eigen::Index held = 0;
    for (Eigen::Index i = 0; i < m; ++i) {
        const double m_lo = cy(i) - lo(i), m_hi = hi(i) - cy(i);
        primal = std::max(primal, std::max(-m_lo, -m_hi));
        const double zi = z(i);
        if (zi != 0.0) ++held;
        const double s = zi > 0.0 ? m_hi : (zi < 0.0 ? m_lo : 0.0);
        if (std::isfinite(s)) comp = std::max(comp, std::abs(zi * std::max(s, 0.0)));
        // a push from a side whose bound is infinite is the only wrong sign
        if (zi > 0.0 && !std::isfinite(hi(i))) bad = std::max(bad, std::abs(zi));
        if (zi < 0.0 && !std::isfinite(lo(i))) bad = std::max(bad, std::abs(zi));
    }
    out.primal = std::max(0.0, primal);
    const double scale = std::max({inf_norm(g), inf_norm(Hy), inf_norm(Cz), 1e-12});
    out.stationarity = inf_norm(Hy + g + Cz) / scale;
    const double zs = std::max({inf_norm(z), inf_norm(g), 1e-12});
    out.complementarity = comp / zs;
    out.dual = bad / zs;
    out.active = static_cast<int>(held);
    CA_.resize(held, C.cols());
    for (Eigen::Index i = 0, j = 0; i < m; ++i) {
        if (z(i) != 0.0) CA_.row(j++) = C.row(i);
    }
    const bool known = held_valid_ && held_.rows() == CA_.rows() &&
                       held_.cols() == CA_.cols() && held_ == CA_;
    if (!known) {
        held_valid_ = false;  // N_ below is this point's face, no longer the KKT point's
        const double top = CA_.size() ? std::max(CA_.cwiseAbs().maxCoeff(), 1e-300) : 1.0;
        N_ = CA_.rows() ? null_space(CA_, kKktRcond * top) : MatS::Identity(C.cols(), C.cols());
        n_ready_ = true;
    }
    // the face of the last KKT point when it is this one (its basis known); the bound first,
    // the eigenvalues only when it does not settle the test with a margin
    const VecS rN = face_gradient(Hy + g);
    const double bound = rN.size() ? face_gap_bound(H, g, rN, y) : 0.0;
    out.gap = bound <= kGapBound ? bound : face_gap_on(H, g, face_basis(), y);
    return out;
}

}  // namespace wbc_kernel
