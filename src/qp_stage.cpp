// One stage of the QP twin on a given active set (see qp_stage.hpp).
#include "qp_stage.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace wbc_kernel {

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

double top_eigenvalue_of(const Eigen::Ref<const MatS>& H) {
    if (H.size() == 0) return 0.0;
    const MatS Hs = 0.5 * (H + H.transpose());
    Eigen::SelfAdjointEigenSolver<MatS> eig_h(Hs, Eigen::EigenvaluesOnly);
    return eig_h.eigenvalues().maxCoeff();
}

double face_gap_on(const Eigen::Ref<const MatS>& H, const Eigen::Ref<const VecS>& g,
                   const Eigen::Ref<const MatS>& N, const Eigen::Ref<const VecS>& y) {
    if (y.size() == 0 || N.cols() == 0) return 0.0;
    return face_gap_on(H, g, N, y, top_eigenvalue_of(H));
}

double face_gap_on(const Eigen::Ref<const MatS>& H, const Eigen::Ref<const VecS>& g,
                   const Eigen::Ref<const MatS>& N, const Eigen::Ref<const VecS>& y,
                   double top_h) {
    if (y.size() == 0 || N.cols() == 0) return 0.0;
    const VecS grad = H * y + g;
    MatS P = N.transpose() * H * N;
    P = 0.5 * (P + P.transpose()).eval();
    const VecS rN = N.transpose() * grad;
    // flat is relative to the stage's Hessian, not to P: on a face the held rows leave flat, P
    // is round-off of H, and its own largest eigenvalue is no curvature scale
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

//: Margin under a rank threshold of the pivoted diagonal of the held rows that the one-QR
//: path of rank-deficient held rows needs on the dropped side (|R_rr| ≤ threshold / margin).
//: A dropped direction's singular value is at most √(min(n, k) − r) |R_rr| ≤ 6 |R_rr| at the
//: sizes of a stage, and the held rows of a degenerate vertex are dependent to round-off
//: (|R_rr| ~ 1e-16 of the rows' scale, 1e-5 of the default threshold).
constexpr double kDropMargin = 1e3;

// w = P⁻¹ rhs, factored once (SymmetricSolve).
VecS solve_projected(const MatS& P, const VecS& rhs, double cond = kKktRcond) {
    SymmetricSolve s;
    s.compute(P, cond);
    return s.solve(rhs);
}

}  // namespace

void SymmetricSolve::compute(const MatS& P, double cond) {
    empty_ = P.size() == 0;
    cholesky_ = false;
    if (empty_) return;
    llt_.compute(P);
    const double rc = llt_.info() == Eigen::Success ? llt_.rcond() : 0.0;
    cholesky_ = rc > kWellConditioned && rc > kThresholdMargin * cond;
    if (cholesky_) return;
    cod_.setThreshold(cond);
    cod_.compute(P);
}

VecS SymmetricSolve::solve(const VecS& rhs) const {
    if (empty_) return VecS::Zero(rhs.size());
    return cholesky_ ? VecS(llt_.solve(rhs)) : VecS(cod_.solve(rhs));
}

void StageWorkspace::factor_projected(const Eigen::Ref<const MatS>& H) {
    // the rank threshold of the projected Hessian is relative to H: on a face the held rows
    // make flat, P is round-off of H and a threshold relative to P itself would take that
    // round-off for curvature (and step 1e16 times the gradient along it); the factorization
    // is solve_projected's, kept for every step on the same face
    const double p_top = P_.size() ? P_.cwiseAbs().maxCoeff() : 0.0;
    const double floor = kKktRcond * (H.size() ? H.cwiseAbs().maxCoeff() : 0.0);
    p_flat_ = !(p_top > floor);
    if (!p_flat_) p_solve_.compute(P_, std::max(kKktRcond, floor / p_top));
}

VecS StageWorkspace::projected_step(const VecS& rhs) const {
    return p_flat_ ? VecS::Zero(rhs.size()) : p_solve_.solve(rhs);
}

const MatS& StageWorkspace::face_basis() {
    if (!n_ready_) {
        const Eigen::Index n = qr_.rows();
        N_ = (qr_.householderQ() * MatS::Identity(n, n)).rightCols(face_dim_);
        n_ready_ = true;
        face_kept_ = false;  // formed otherwise than face_step's (round-off apart)
    }
    return N_;
}

VecS StageWorkspace::face_gradient(const VecS& grad) {
    if (n_ready_) return N_.transpose() * grad;
    return (qr_.householderQ().adjoint() * grad).tail(face_dim_);
}

bool StageWorkspace::gather_held(const Eigen::Ref<const MatS>& C,
                                 const Eigen::Ref<const VecS>& lo,
                                 const Eigen::Ref<const VecS>& hi, const std::int8_t* side,
                                 const Eigen::Ref<const VecS>& y, VecS& r1) {
    const Eigen::Index m = C.rows();
    Eigen::Index k = 0;
    for (Eigen::Index i = 0; i < m; ++i) k += side[i] != 0;
    CG_.resize(k, C.cols());
    r1.resize(k);
    for (Eigen::Index i = 0, j = 0; i < m; ++i) {
        if (side[i] == 0) continue;
        CG_.row(j) = C.row(i);
        r1(j) = (side[i] > 0 ? hi(i) : lo(i)) - C.row(i).dot(y);
        ++j;
    }
    const bool same = factored_ && CA_.rows() == k && CA_.cols() == C.cols() && CA_ == CG_;
    if (!same) CA_.swap(CG_);
    return same;
}

// The rank decisions. CAᵀ Π = Q R (pivoted QR, |R_ii| non-increasing) with d_i = |R_ii|,
// top the largest |entry| of CA and r = #{d_i > rcond × top} (the rank of null_space, hence
// of the face N = Q₂). The reference decides three ranks (gelsy on CA at rcond for dp, gelsy
// on CAᵀ at KKT_RCOND for the multipliers, the face at rcond × top); one factorization
// serves all three only where no round-off can make them differ:
//  - full:  k ≤ n and d_{k−1} > max(kWellConditioned, kThresholdMargin rcond) d_0 (every
//           test keeps all k rows, and the minimum-norm solutions are the unique ones);
//  - gap:   d_{r−1} > max(kWellConditioned, kThresholdMargin max(rcond, KKT_RCOND)) d_0 and
//           (r = min(n, k) or d_r ≤ min(rcond, KKT_RCOND) top / kDropMargin): a gap of 1e7
//           above and 1e3 below both thresholds, so every test finds rank r; then CA is
//           Π [R11 R12]ᵀ Q₁ᵀ to round-off and both minimum-norm solutions come from one small
//           Householder QR [R11 R12]ᵀ = Q̃ R̃ (k×r, full column rank);
//  - general: otherwise (a direction near a threshold) the complete orthogonal decompositions
//           of CA and CAᵀ, each deciding its own rank as the reference does.
void StageWorkspace::factor_held(double rcond) {
    const Eigen::Index k = CA_.rows(), n = CA_.cols(), d = std::min(n, k);
    const double top = std::max(CA_.cwiseAbs().maxCoeff(), 1e-300);
    qr_.compute(CA_.transpose());
    const MatS& QR = qr_.matrixQR();
    const auto diag = [&](Eigen::Index i) { return std::abs(QR(i, i)); };
    const auto rank_at = [&](double tol) {
        Eigen::Index r = 0;
        for (Eigen::Index i = 0; i < d; ++i) r += diag(i) > tol * top;
        return r;
    };
    rcond_ = rcond;
    if (k <= n && diag(k - 1) > std::max(kWellConditioned, kThresholdMargin * rcond) * diag(0)) {
        range_ = Range::full;
        rank_ = k;
        face_ok_ = true;
        return;
    }
    rank_ = rank_at(rcond);
    face_ok_ = rank_ == rank_at(kKktRcond);
    const double keep =
        std::max(kWellConditioned, kThresholdMargin * std::max(rcond, kKktRcond)) * diag(0);
    const double drop = std::min(rcond, kKktRcond) * top / kDropMargin;
    const Eigen::Index r = rank_;
    range_ = Range::general;
    if (r == 0 || !(diag(r - 1) > keep) || (r < d && !(diag(r) <= drop))) return;
    T_ = QR.topRows(r);
    T_.triangularView<Eigen::StrictlyLower>().setZero();
    small_.compute(T_.transpose());
    range_ = Range::gap;
}

VecS StageWorkspace::range_step(const VecS& r1) const {
    const Eigen::Index n = CA_.cols(), r = rank_;
    if (range_ == Range::general) return least_squares(CA_, r1, rcond_);
    // dp = Q₁ w: Rᵀ w = Πᵀ r1 (full), or w the least-squares solution of [R11 R12]ᵀ w = Πᵀ r1
    const VecS pr = qr_.colsPermutation().transpose() * r1;
    VecS t = VecS::Zero(n);
    if (range_ == Range::full) {
        const auto R = qr_.matrixQR().topLeftCorner(r, r).triangularView<Eigen::Upper>();
        t.head(r) = R.transpose().solve(pr);
    } else {
        const auto Rs = small_.matrixQR().topLeftCorner(r, r).triangularView<Eigen::Upper>();
        t.head(r) = Rs.solve((small_.householderQ().adjoint() * pr).head(r));
    }
    return qr_.householderQ() * t;
}

VecS StageWorkspace::range_multipliers(const VecS& grad) const {
    const Eigen::Index k = CA_.rows(), r = rank_;
    if (range_ == Range::general) return least_squares(CA_.transpose(), grad, kKktRcond);
    // za = Π v: R v = (Qᵀ grad)₁ (full), or v = Q̃ R̃⁻ᵀ (Qᵀ grad)₁, the minimum-norm solution
    // of [R11 R12] v = (Qᵀ grad)₁
    const VecS qg = (qr_.householderQ().adjoint() * grad).head(r);
    VecS v;
    if (range_ == Range::full) {
        v = qr_.matrixQR().topLeftCorner(k, k).triangularView<Eigen::Upper>().solve(qg);
    } else {
        VecS u = VecS::Zero(k);
        const auto Rs = small_.matrixQR().topLeftCorner(r, r).triangularView<Eigen::Upper>();
        u.head(r) = Rs.transpose().solve(qg);
        v = small_.householderQ() * u;
    }
    return qr_.colsPermutation() * v;
}

VecS StageWorkspace::face_step(const Eigen::Ref<const MatS>& H, const VecS& dp) {
    // N = Q₂, the trailing columns of Q past the rank of the held rows, and P = Nᵀ H N
    // N and P depend on the factorization and H only: a second solve on the same rows (the
    // refinement from the first solve's point, a correction that comes back) keeps them
    const bool kept = face_kept_ && HP_.rows() == H.rows() && HP_.cols() == H.cols() && HP_ == H;
    if (!kept) {
        const Eigen::Index n = CA_.cols();
        N_ = MatS::Zero(n, face_dim_);
        N_.bottomRows(face_dim_).setIdentity();
        N_.applyOnTheLeft(qr_.householderQ());
        const MatS HN = H * N_;
        P_.noalias() = N_.transpose() * HN;
        HP_ = H;
        factor_projected(H);
        face_kept_ = true;
    }
    n_ready_ = true;
    return N_ * projected_step(N_.transpose() * (r_ - H * dp));
}

VecS StageWorkspace::held_multipliers(const Eigen::Ref<const MatS>& CA, const VecS& grad) const {
    const bool same =
        factored_ && CA_.rows() == CA.rows() && CA_.cols() == CA.cols() && CA_ == CA;
    if (same) return range_multipliers(grad);
    return least_squares(CA.transpose(), grad, kKktRcond);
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
    VecS r1;
    const bool factored = gather_held(C, lo, hi, side, y, r1) && rcond == rcond_;
    if (CA_.rows() == 0) {
        factored_ = false;
        yp = y + solve_projected(H, r_);
        return;
    }
    if (!factored) {
        face_kept_ = false;
        factor_held(rcond);
        factored_ = true;
    }
    const VecS dp = range_step(r1);
    face_dim_ = n - rank_;
    n_ready_ = false;
    yp = y + dp;
    if (face_dim_) yp += face_step(H, dp);
    grad_ = -(H * yp + g);
    const VecS za = range_multipliers(grad_);
    for (Eigen::Index i = 0, j = 0; i < m; ++i) {
        if (side[i] != 0) z(i) = za(j++);
    }
    // the certificate's face is at KKT_RCOND: it is this one when both ranks agree
    held_valid_ = face_ok_;
}

double StageWorkspace::top_eigenvalue(const Eigen::Ref<const MatS>& H) {
    const bool same =
        h_valid_ && h_seen_.rows() == H.rows() && h_seen_.cols() == H.cols() && h_seen_ == H;
    if (!same) {
        h_seen_ = H;
        h_top_ = top_eigenvalue_of(H);
        h_valid_ = true;
    }
    return h_top_;
}

KKTResiduals StageWorkspace::certify(const Eigen::Ref<const MatS>& H,
                                     const Eigen::Ref<const VecS>& g,
                                     const Eigen::Ref<const MatS>& C,
                                     const Eigen::Ref<const VecS>& lo,
                                     const Eigen::Ref<const VecS>& hi,
                                     const Eigen::Ref<const VecS>& y,
                                     const Eigen::Ref<const VecS>& z,
                                     bool (*need_gap)(const KKTResiduals&)) {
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
    if (need_gap != nullptr && !need_gap(out)) {
        out.gap = std::numeric_limits<double>::infinity();
        return out;  // (the workspace's face basis is left as it was)
    }
    CZ_.resize(held, C.cols());
    for (Eigen::Index i = 0, j = 0; i < m; ++i) {
        if (z(i) != 0.0) CZ_.row(j++) = C.row(i);
    }
    const bool known = held_valid_ && CA_.rows() == CZ_.rows() && CA_.cols() == CZ_.cols() &&
                       CA_ == CZ_;
    if (!known) {
        held_valid_ = false;  // N_ below is this point's face, no longer the KKT point's
        face_kept_ = false;
        const double top = CZ_.size() ? std::max(CZ_.cwiseAbs().maxCoeff(), 1e-300) : 1.0;
        N_ = CZ_.rows() ? null_space(CZ_, kKktRcond * top) : MatS::Identity(C.cols(), C.cols());
        n_ready_ = true;
    }
    // the face of the last KKT point when it is this one (its basis known); the bound first,
    // the eigenvalues only when it does not settle the test with a margin
    const VecS rN = face_gradient(Hy + g);
    const double bound = rN.size() ? face_gap_bound(H, g, rN, y) : 0.0;
    out.gap =
        bound <= kGapBound ? bound : face_gap_on(H, g, face_basis(), y, top_eigenvalue(H));
    return out;
}

}  // namespace wbc_kernel
