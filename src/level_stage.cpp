// The data of one priority level's stage of the QP twin's cascade (see level_stage.hpp).
#include "level_stage.hpp"

#include <algorithm>
#include <cmath>

namespace wbc_kernel {

void level_stage(const Eigen::Ref<const Mat>& B, const Eigen::Ref<const Vec>& e, double tol,
                 LevelStage& out) {
    const Eigen::Index m = B.rows(), p = B.cols();
    out = LevelStage{};
    if (m == 0 || p == 0) {
        out.N = Mat::Identity(p, p);
        return;
    }
    // one pivoted QR of Bᵀ (Bᵀ Π = Q R) decides the rank and gives N = Q₂; a tall B of full
    // column rank is then solved as solve_level_qr solves it (solve_level_tall), the others
    // from this QR (a rank-deficient tall B never tries the tall kernel, whose rank tests
    // would fail)
    Eigen::ColPivHouseholderQR<Mat> qr(B.transpose());
    const Mat& QR = qr.matrixQR();
    const Eigen::Index k = std::min(m, p);
    Eigen::Index r = 0;
    for (Eigen::Index i = 0; i < k; ++i) r += std::abs(QR(i, i)) > tol;
    out.rank = static_cast<int>(r);
    const Eigen::Index d = p - r;
    out.N = Mat::Zero(p, d);  // the trailing columns of Q, Q applied to [0; I]
    out.N.bottomRows(d).setIdentity();
    out.N.applyOnTheLeft(qr.householderQ());
    if (r == 0) return;
    LevelSolution tall;
    if (m > p && r == p && solve_level_tall(B, e, tol, false, tall)) {
        out.free = std::move(tall.w);
    } else {  // w = Q₁ c, c the (unique) least-squares solution of R_topᵀ c = Πᵀ e
        const Vec pe = qr.colsPermutation().transpose() * e;
        Vec t = Vec::Zero(p);
        if (r == m) {
            t.head(r) = QR.topLeftCorner(r, r).triangularView<Eigen::Upper>().transpose().solve(pe);
        } else {
            const Mat R_top = QR.topRows(r).triangularView<Eigen::Upper>();  // r × m
            t.head(r) = R_top.transpose().householderQr().solve(pe);
        }
        out.free = qr.householderQ() * t;
    }
    // the directions the rank threshold truncated are left out, as the closed form leaves them
    Mat Bt = B;
    if (d) Bt.noalias() -= (B * out.N) * out.N.transpose();
    const double lead = B.rowwise().norm().maxCoeff();
    const double scale = 1.0 / (lead * lead);
    out.H.noalias() = Bt.transpose() * Bt;
    out.H *= scale;
    out.g = -(Bt.transpose() * e);
    out.g *= scale;
}

NullSpace null_space_of(const Eigen::Ref<const Mat>& B, double tol) {
    const Eigen::Index m = B.rows(), p = B.cols();
    NullSpace out;
    if (m == 0 || p == 0) {
        out.N = Mat::Identity(p, p);
        return out;
    }
    Eigen::ColPivHouseholderQR<Mat> qr(B.transpose());
    const Eigen::Index k = std::min(m, p);
    for (Eigen::Index i = 0; i < k; ++i) out.rank += std::abs(qr.matrixQR()(i, i)) > tol;
    out.lead = std::abs(qr.matrixQR()(0, 0));
    const Eigen::Index d = p - out.rank;
    out.N = Mat::Zero(p, d);  // the trailing columns of Q, Q applied to [0; I]
    out.N.bottomRows(d).setIdentity();
    out.N.applyOnTheLeft(qr.householderQ());
    return out;
}

bool base_rows(const Eigen::Ref<const MatR>& Mb, const Eigen::Ref<const MatR>& Jc,
               const Eigen::Ref<const Vec>& hb, Vec& x0, Mat& Z) {
    const Eigen::Index nu = Mb.rows(), nv = Mb.cols(), n = nv + Jc.rows();
    Mat Et(n, nu);
    Et.topRows(nv) = Mb.transpose();
    Et.bottomRows(Jc.rows()) = -Jc.leftCols(nu);
    Eigen::HouseholderQR<Mat> qr(Et);
    const auto R = qr.matrixQR().topRows(nu).triangularView<Eigen::Upper>();
    for (Eigen::Index i = 0; i < nu; ++i) {
        if (qr.matrixQR()(i, i) == 0.0) return false;
    }
    const Vec c = R.transpose().solve(-hb);
    Mat Q = Mat::Identity(n, n);
    Q.applyOnTheLeft(qr.householderQ());
    x0 = Q.leftCols(nu) * c;
    Z = Q.rightCols(n - nu);
    return true;
}

}  // namespace wbc_kernel
