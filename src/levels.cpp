#include "levels.hpp"

#include <cmath>
#include <vector>

namespace wbc_kernel {

namespace {

// G = BᵀB (its lower triangle) and Bᵀe. A row with a single nonzero entry (a joint-space task's
// row) adds to one diagonal entry; the other rows go through one symmetric rank-k update (half
// the products of a general one). B may be row- or column-major (the stacked rows of a level are
// row-major: read in place, no copy).
template <class MatB>
void normal_equations(const MatB& B, const Eigen::Ref<const Vec>& e, Mat& G, Vec& Bte) {
    const Eigen::Index m = B.rows(), p = B.cols();
    G.setZero(p, p);
    Bte.setZero(p);
    std::vector<Eigen::Index> dense;
    dense.reserve(static_cast<size_t>(m));
    for (Eigen::Index i = 0; i < m; ++i) {
        Eigen::Index nonzero = 0, col = 0;
        for (Eigen::Index j = 0; j < p && nonzero < 2; ++j) {
            if (B(i, j) != 0.0) {
                ++nonzero;
                col = j;
            }
        }
        if (nonzero >= 2) {
            dense.push_back(i);
        } else if (nonzero == 1) {
            G(col, col) += B(i, col) * B(i, col);
            Bte(col) += B(i, col) * e(i);
        }
    }
    const auto md = static_cast<Eigen::Index>(dense.size());
    if (md == m) {
        G.selfadjointView<Eigen::Lower>().rankUpdate(B.transpose());
        Bte.noalias() += B.transpose() * e;
        return;
    }
    Mat Bd(md, p);
    Vec ed(md);
    for (Eigen::Index k = 0; k < md; ++k) {
        Bd.row(k) = B.row(dense[static_cast<size_t>(k)]);
        ed(k) = e(dense[static_cast<size_t>(k)]);
    }
    G.selfadjointView<Eigen::Lower>().rankUpdate(Bd.transpose());
    Bte.noalias() += Bd.transpose() * ed;
}

// Normal-equation solve of a tall level; false when BᵀB is not safely positive definite.
// σ_min(B) is reported as √(1/‖G⁻¹‖₁), ‖G⁻¹‖₁ estimated (Hager–Higham), G = BᵀB.
template <class MatB>
bool tall_normal(const MatB& B, const Eigen::Ref<const Vec>& e, double tol, LevelSolution& out) {
    const Eigen::Index p = B.cols();
    Mat G;
    Vec Bte, y, z;
    normal_equations(B, e, G, Bte);
    const double anorm = G.trace();
    if (!(anorm > 0.0) || !cholesky_lower(G)) return false;
    const double inv_norm = inverse_l1_estimate(G, Bte.size(), y, z);  // est ‖G⁻¹‖₁
    if (!(inv_norm > 0.0) || !std::isfinite(inv_norm)) return false;
    const double rc = 1.0 / (anorm * inv_norm);  // with trace(G) as the norm bound
    if (!(rc * kNormalEquationsMaxCond >= 1.0)) return false;
    const double sigma_min = std::sqrt(rc * anorm);
    if (sigma_min <= tol) return false;
    cholesky_solve_in_place(G, Bte);
    out.w = Bte;
    if (!out.w.allFinite()) return false;
    out.null_basis.resize(p, 0);
    out.rank = static_cast<int>(p);
    out.sigma_min = sigma_min;
    out.sigma_min_all = sigma_min;
    out.truncated = 0;
    out.residual_norm = (B * out.w - e).norm();
    return true;
}

double smallest_singular_value(const Eigen::Ref<const Mat>& R) {
    Eigen::JacobiSVD<Mat> svd(R);
    const Vec& s = svd.singularValues();
    return s.size() ? s(s.size() - 1) : 0.0;
}

// Pivoted-QR solve of a tall level: B P = Q R, w = P R⁻¹ (Qᵀe)[:p]; false when column-rank
// deficient under tol.
bool tall_qr(const Eigen::Ref<const Mat>& B, const Eigen::Ref<const Vec>& e, double tol,
             bool exact_sigma, LevelSolution& out) {
    const Eigen::Index m = B.rows(), p = B.cols();
    Eigen::ColPivHouseholderQR<Mat> qr(B);
    const Mat& QR = qr.matrixQR();
    const double dlast = p ? std::abs(QR(p - 1, p - 1)) : 0.0;
    if (p == 0 || dlast <= tol) return false;
    Vec qte = qr.householderQ().adjoint() * e;
    Vec c = QR.topLeftCorner(p, p).triangularView<Eigen::Upper>().solve(qte.head(p));
    out.w = qr.colsPermutation() * c;
    out.null_basis.resize(p, 0);
    out.rank = static_cast<int>(p);
    out.sigma_min = exact_sigma
        ? smallest_singular_value(QR.topLeftCorner(p, p).triangularView<Eigen::Upper>().toDenseMatrix())
        : dlast;
    out.sigma_min_all = out.sigma_min;
    out.truncated = 0;
    out.residual_norm = qte.tail(m - p).norm();
    return true;
}


}  // namespace

bool cholesky_lower(Mat& G) {
    // Unblocked: at the sizes of a tick (n ≲ 100) the blocked factorization costs more.
    return Eigen::internal::llt_inplace<double, Eigen::Lower>::unblocked(G) == -1;
}

void cholesky_solve_in_place(const Mat& L, Vec& x) {
    L.triangularView<Eigen::Lower>().solveInPlace(x);
    L.triangularView<Eigen::Lower>().adjoint().solveInPlace(x);
}

double inverse_l1_estimate(const Mat& L, Eigen::Index n, Vec& x, Vec& z) {
    // Hager's method as LAPACK's lacn2 runs it (G is symmetric, so Gᵀ solves are G solves):
    // x = 1/n, then at most 5 steps to a unit vector e_j, and Higham's alternating-sign vector
    // as a safeguard. Each solve is two triangular solves with L.
    if (n == 0) return 0.0;
    x.setConstant(n, 1.0 / static_cast<double>(n));
    cholesky_solve_in_place(L, x);
    double est = x.lpNorm<1>();
    Eigen::Index j_last = -1;
    for (int iter = 0; iter < 5; ++iter) {
        z = x.unaryExpr([](double v) { return v >= 0.0 ? 1.0 : -1.0; });
        cholesky_solve_in_place(L, z);
        Eigen::Index j = 0;
        const double zmax = z.cwiseAbs().maxCoeff(&j);
        const double ztx = iter == 0 ? z.sum() / static_cast<double>(n) : z(j_last);
        if (zmax <= ztx || j == j_last) break;
        x.setZero(n);
        x(j) = 1.0;
        cholesky_solve_in_place(L, x);
        const double next = x.lpNorm<1>();
        if (next <= est) break;
        est = next;
        j_last = j;
    }
    for (Eigen::Index i = 0; i < n; ++i) {
        const double mag = 1.0 + static_cast<double>(i) / static_cast<double>(std::max<Eigen::Index>(n - 1, 1));
        x(i) = i % 2 ? -mag : mag;
    }
    cholesky_solve_in_place(L, x);
    return std::max(est, 2.0 * x.lpNorm<1>() / (3.0 * static_cast<double>(n)));
}

bool solve_level_tall(const Eigen::Ref<const MatR>& B, const Eigen::Ref<const Vec>& e,
                      double tol, bool exact_sigma, LevelSolution& out) {
    if (!exact_sigma && tall_normal(B, e, tol, out)) return true;
    return tall_qr(Mat(B), e, tol, exact_sigma, out);  // on a column-major copy
}

bool solve_level_tall(const Eigen::Ref<const Mat>& B, const Eigen::Ref<const Vec>& e, double tol,
                      bool exact_sigma, LevelSolution& out) {
    if (!exact_sigma && tall_normal(B, e, tol, out)) return true;
    return tall_qr(B, e, tol, exact_sigma, out);
}

void solve_level_qr(const Eigen::Ref<const Mat>& B, const Eigen::Ref<const Vec>& e, double tol,
                    bool exact_sigma, LevelSolution& out) {
    const Eigen::Index m = B.rows(), p = B.cols();
    if (m > p && solve_level_tall(B, e, tol, exact_sigma, out)) return;
    Eigen::ColPivHouseholderQR<Mat> qr(B.transpose());  // Bᵀ P = Q R
    const Mat& QR = qr.matrixQR();
    const Eigen::Index k = std::min(m, p);
    Vec diag = QR.diagonal().head(k).cwiseAbs();
    int r = 0;
    for (Eigen::Index i = 0; i < k; ++i) r += diag(i) > tol ? 1 : 0;
    Mat Q = qr.householderQ();  // p × p
    out.residual_norm = kNaN;
    out.truncated = static_cast<int>(k - r);
    if (r == 0) {
        out.w = Vec::Zero(p);
        out.null_basis = Q;
        out.rank = 0;
        out.sigma_min = 0.0;
        out.sigma_min_all = k ? diag(k - 1) : 0.0;
        return;
    }
    Vec pe = qr.colsPermutation().transpose() * e;
    Vec c;
    Mat R_top = QR.topRows(r).triangularView<Eigen::Upper>();  // r × m
    if (r == m) {
        c = R_top.leftCols(m).transpose().triangularView<Eigen::Lower>().solve(pe);
    } else {
        c = R_top.transpose().householderQr().solve(pe);  // full column rank r: unique
    }
    out.w = Q.leftCols(r) * c;
    out.null_basis = Q.rightCols(p - r);
    out.rank = r;
    out.sigma_min = exact_sigma ? smallest_singular_value(R_top) : diag(r - 1);
    out.sigma_min_all = r < k ? diag(k - 1) : out.sigma_min;
}

void solve_level_svd(const Eigen::Ref<const Mat>& B, const Eigen::Ref<const Vec>& e, double tol,
                     double damping, LevelSolution& out) {
    const Eigen::Index m = B.rows(), p = B.cols();
    Eigen::JacobiSVD<Mat> svd(B, Eigen::ComputeFullU | Eigen::ComputeFullV);
    const Vec& s = svd.singularValues();
    int r = 0;
    for (Eigen::Index i = 0; i < s.size(); ++i) r += s(i) > tol ? 1 : 0;
    const Mat& U = svd.matrixU();
    const Mat& V = svd.matrixV();
    if (r) {
        Vec g = U.leftCols(r).transpose() * e;
        for (int i = 0; i < r; ++i) {
            const double si = s(i);
            g(i) *= damping > 0.0 ? si / (si * si + damping * damping) : 1.0 / si;
        }
        out.w = V.leftCols(r) * g;
    } else {
        out.w = Vec::Zero(p);
    }
    out.null_basis = V.rightCols(p - r);
    out.rank = r;
    out.sigma_min = r ? s(r - 1) : 0.0;
    out.sigma_min_all = s.size() ? s(s.size() - 1) : 0.0;
    out.truncated = static_cast<int>(std::min(m, p) - r);
    out.residual_norm = kNaN;
}

int stacked_prefix(const int* rows, int levels, int p) {
    int total = 0, k = 0;
    for (int i = 0; i < levels; ++i) {
        if (rows[i] == 0 || total + rows[i] > p) break;
        total += rows[i];
        ++k;
    }
    return k >= 2 ? k : 0;
}

}  // namespace wbc_kernel
