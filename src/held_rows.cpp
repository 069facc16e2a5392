// The closed form with held rows (see held_rows.hpp).
#include "held_rows.hpp"

#include <algorithm>

namespace wbc_kernel {

namespace {

// How far (a factor either way) a pivot of the pivoted QR of Z's q̈ part must stay from
// kQddRcond for its rank to be the SVD's (otherwise the SVD decides).
constexpr double kQddRankMargin = 1e3;

// qdd_directions by the SVD: Z V_k S_k⁻¹ (the reference's own formula).
Mat qdd_directions_svd(const Mat& Z, Eigen::Index nv) {
    Eigen::BDCSVD<Mat> svd(Z.topRows(nv), Eigen::ComputeThinV);
    const Vec& s = svd.singularValues();
    Eigen::Index k = 0;
    for (Eigen::Index i = 0; i < s.size(); ++i) k += s(i) > kQddRcond ? 1 : 0;
    Mat V = svd.matrixV().leftCols(k);
    for (Eigen::Index i = 0; i < k; ++i) V.col(i) /= s(i);
    return Z * V;
}

// The directions of the orthonormal basis Z ((nv + nc) × p) that move q̈, scaled so that their
// q̈ parts are orthonormal (_qdd_directions in constrained_form.py): Z W with W spanning the
// row space of the q̈ part Z_q (the span of V_k in Z_q = U S Vᵀ) and Z_q W orthonormal. The
// same directions as Z V_k S_k⁻¹ up to an orthogonal k × k factor, which changes no result.
// From two QRs instead of the SVD: Z_qᵀ Π = Q R (pivoted) gives the row space Q_1 and the rank,
// Z_q Q_1 = Q̃ R̃ the scale W = Q_1 R̃⁻¹. A rank that round-off could decide otherwise (a pivot
// within kQddRankMargin of kQddRcond) goes to the SVD.
Mat qdd_directions(const Mat& Z, Eigen::Index nv) {
    if (Z.cols() == 0) return Z;
    const Eigen::Index p = Z.cols();
    Eigen::ColPivHouseholderQR<Mat> qr(Z.topRows(nv).transpose());
    Eigen::Index k = 0;
    for (Eigen::Index i = 0; i < std::min(p, nv); ++i) {
        const double r = std::abs(qr.matrixQR()(i, i));
        if (r > kQddRcond / kQddRankMargin && r < kQddRcond * kQddRankMargin) {
            return qdd_directions_svd(Z, nv);
        }
        k += r > kQddRcond ? 1 : 0;
    }
    if (k == 0) return Mat(Z.rows(), 0);
    const Mat ZQ = Z * (qr.householderQ() * Mat::Identity(p, k));
    const Eigen::HouseholderQR<Mat> scale(ZQ.topRows(nv));
    Mat D = ZQ;
    scale.matrixQR().topRows(k).triangularView<Eigen::Upper>().solveInPlace<Eigen::OnTheRight>(D);
    return D;
}

// Minimum-norm least squares with a relative pivot threshold (gelsy's rule).
Vec min_norm_solve(const Mat& A, const Vec& b, double cond) {
    if (A.rows() == 0 || A.cols() == 0) return Vec::Zero(A.cols());
    Eigen::CompleteOrthogonalDecomposition<Mat> cod(A.rows(), A.cols());
    cod.setThreshold(cond);
    cod.compute(A);
    return cod.solve(b);
}

}  // namespace

void closed_form_with_rows(const Eigen::Ref<const Mat>& M, const Eigen::Ref<const Vec>& h,
                           const Eigen::Ref<const Mat>& Jc, const Eigen::Ref<const Mat>& A,
                           const Eigen::Ref<const Vec>& b, const int* rows, int levels,
                           const Eigen::Ref<const Mat>& CA, const Eigen::Ref<const Vec>& bA,
                           double rcond, double damping, int nu, HeldRowsSolution& out) {
    const Eigen::Index nv = M.rows(), nc = Jc.rows(), n = nv + nc, k = CA.rows();
    Mat top(nu + k, n);
    top.topLeftCorner(nu, nv) = M.topRows(nu);
    top.topRightCorner(nu, nc) = -Jc.leftCols(nu).transpose();
    top.bottomRows(k) = CA;
    Vec rhs(nu + k);
    rhs.head(nu) = -h.head(nu);
    rhs.tail(k) = bA;
    LevelSolution sol;
    solve_level_qr(top, rhs, kTopRcond * std::max(top.norm(), 1e-300), false, sol);
    Vec x = sol.w;
    out.top_residual = (top * x - rhs).norm();
    Mat Z = qdd_directions(sol.null_basis, nv);
    Eigen::Index row = 0;
    for (int l = 0; l < levels; ++l) {
        const Eigen::Index m = rows[l];
        const auto Al = A.middleRows(row, m);
        const auto bl = b.segment(row, m);
        row += m;
        if (m == 0 || Z.cols() == 0) continue;
        const Mat B = Al * Z.topRows(nv);
        const Vec e = bl - Al * x.head(nv);
        const double tol = rcond * std::max(Al.norm(), 1e-300);
        LevelSolution lev;
        if (damping > 0.0) {
            solve_level_svd(B, e, tol, damping, lev);
        } else {
            solve_level_qr(B, e, tol, false, lev);
        }
        x += Z * lev.w;
        Z = Z * lev.null_basis;
    }
    if (Z.cols()) {
        // the q̈ part of the remaining directions: its rank decides (directions that move f
        // alone do not see the Gauss cost (q̈ − a)ᵀ M (q̈ − a), a = −M⁻¹ h)
        const Vec a = -M.llt().solve(h);
        Eigen::ColPivHouseholderQR<Mat> qr(Z.topRows(nv).transpose());
        const Eigen::Index kq = std::min(Z.cols(), nv);
        Eigen::Index rank = 0;
        for (Eigen::Index i = 0; i < kq; ++i) rank += std::abs(qr.matrixQR()(i, i)) > rcond;
        if (rank) {
            const Mat Q = qr.householderQ() * Mat::Identity(Z.cols(), rank);
            const Mat Y = Z.topRows(nv) * Q;
            const Mat MY = M * Y;
            const Vec c = min_norm_solve(Y.transpose() * MY, -(MY.transpose() * (x.head(nv) - a)),
                                         1e-14);
            x += Z * (Q * c);
        }
    }
    out.qdd = x.head(nv);
    out.f = x.segment(nv, nc);
}

}  // namespace wbc_kernel
