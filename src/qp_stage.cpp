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
    Eigen::ColPivHouseholderQR<MatS> qr(CA_.transpose());
    const MatS& QR = qr.matrixQR();
    const bool full = k <= n && std::abs(QR(k - 1, k - 1)) >
                                    std::max(kWellConditioned, kThresholdMargin * rcond) *
                                        std::abs(QR(0, 0));
    VecS dp;
    if (full) {
        // CAᵀ Π = Q R with CA of full row rank: dp = Q₁ R⁻ᵀ Πᵀ r1 (the minimum-norm solution of
        // CA dp = r1), N = Q₂, and below z = Π R⁻¹ Q₁ᵀ (−(H y' + g))
        const MatS Q = qr.householderQ() * MatS::Identity(n, n);
        const VecS t = qr.colsPermutation().transpose() * r1;
        const auto R = QR.topLeftCorner(k, k).triangularView<Eigen::Upper>();
        dp = Q.leftCols(k) * R.transpose().solve(t);
        N_ = Q.rightCols(n - k);
        Q1_ = Q.leftCols(k);
    } else {
        dp = least_squares(CA_, r1, rcond);
        N_ = null_space(CA_, rcond * top);
    }
    VecS delta = dp;
    if (N_.cols()) {
        P_ = N_.transpose() * H * N_;
        // the rank threshold of the projected Hessian is relative to H: on a face the held rows
        // make flat, P is round-off of H and a threshold relative to P itself would take that
        // round-off for curvature (and step 1e16 times the gradient along it)
        const double p_top = P_.size() ? P_.cwiseAbs().maxCoeff() : 0.0;
        const double floor = kKktRcond * (H.size() ? H.cwiseAbs().maxCoeff() : 0.0);
        if (p_top > floor) {
            delta += N_ * solve_projected(P_, N_.transpose() * (r_ - H * dp),
                                          std::max(kKktRcond, floor / p_top));
        }
    }
    yp = y + delta;
    grad_ = -(H * yp + g);
    VecS za;
    if (full) {
        const auto R = QR.topLeftCorner(k, k).triangularView<Eigen::Upper>();
        za = qr.colsPermutation() * R.solve(Q1_.transpose() * grad_);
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
    if (held_valid_ && held_.rows() == CA_.rows() && held_.cols() == CA_.cols() &&
        held_ == CA_) {
        out.gap = face_gap_on(H, g, N_, y);  // the face of the last KKT point: N is known
    } else {
        out.gap = face_gap(H, g, CA_, y);
    }
    return out;
}

}  // namespace wbc_kernel
