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
    LevelSolution sol;
    solve_level_qr(B, e, tol, false, sol);
    out.rank = sol.rank;
    out.N = std::move(sol.null_basis);
    if (out.rank == 0) return;
    out.free = std::move(sol.w);
    // the directions the rank threshold truncated are left out, as the closed form leaves them
    Mat Bt = B;
    if (out.N.cols()) Bt.noalias() -= (B * out.N) * out.N.transpose();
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

}  // namespace wbc_kernel
