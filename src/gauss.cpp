#include "gauss.hpp"

#include <cmath>
#include <stdexcept>

namespace wbc_kernel {

namespace {

void set_diag(Mat& d, int k, double rows, double rank, double smin, double sall, double trunc,
              double res, double null_dim) {
    d(k, 0) = rows;
    d(k, 1) = rank;
    d(k, 2) = smin;
    d(k, 3) = sall;
    d(k, 4) = trunc;
    d(k, 5) = res;
    d(k, 6) = null_dim;
}

// Whether Jb (m × n, m ≥ n) has all n singular values above rcond × σ_max, decided from its Gram
// matrix G = JbᵀJb (λ = σ²): G − c I is positive definite (a Cholesky factorization succeeds)
// with c = 4 rcond² trace(G) plus a margin that covers the round-off of G (absolute error
// ≲ m ε ‖Jb‖²); trace(G) ≥ λ_max, so success means λ_min > 4 rcond² λ_max: false means "not
// sure", and the SVD decides.
bool surely_full_column_rank(const Mat& G, Eigen::Index m, double rcond) {
    const double tr = G.trace();
    if (G.rows() == 0 || !(tr > 0.0) || !std::isfinite(tr)) return false;
    const double margin = 1e3 * static_cast<double>(m) * 2.2e-16 * tr;
    Mat S = G;
    S.diagonal().array() -= 4.0 * rcond * rcond * tr + margin;
    return cholesky_lower(S);
}

}  // namespace

void GaussKernel::solve(const Eigen::Ref<const Mat>& M, const Eigen::Ref<const Vec>& h,
                        const Eigen::Ref<const MatR>& A, const Eigen::Ref<const Vec>& b,
                        const std::vector<int>& rows, const Eigen::Ref<const MatR>& Jc,
                        const Options& opt, Result& out) {
    const Eigen::Index nv = M.rows();
    nu_ = opt.n_unactuated;
    ++ticks_;
    L_ = M.transpose();  // M's upper triangle into the lower one, which the factor reads
    if (!cholesky_lower(L_)) {
        throw std::runtime_error("mass matrix is not positive definite (Cholesky failed)");
    }
    L_.triangularView<Eigen::StrictlyUpper>().setZero();
    h_ = h;
    a_ = h;
    cholesky_solve_in_place(L_, a_);
    a_ = -a_;
    if (!a_.allFinite()) {
        throw std::runtime_error("mass matrix is not positive definite (M⁻¹h not finite)");
    }
    out.diagnostics.setZero(static_cast<Eigen::Index>(rows.size()), kDiagColumns);
    out.stack_deficient = false;
    out.stack_considered = false;
    const bool base_rows = unreachable_base_directions(Jc, opt.rcond);
    out.base_constraint_rows = base_rows ? static_cast<int>(N_.cols()) : 0;
    out.tall_path = !base_rows && !opt.use_svd && tall_first_level(M, A, b, rows, opt, out);
    if (!out.tall_path) recursion(A, b, rows, base_rows, opt, out);
    split_contact_forces(Jc, out);
    out.tau = out.u.tail(nv - nu_) - Jc.rightCols(nv - nu_).transpose() * out.f;
    if (out.tall_path) {
        // u is M q̈ + h itself, so the dynamics residual is the split's.
        out.dynamics_residual = out.split_residual;
    } else {
        Vec res = M.selfadjointView<Eigen::Upper>() * out.qdd + h_ - Jc.transpose() * out.f;
        res.tail(nv - nu_) -= out.tau;
        out.dynamics_residual = res.norm();
    }
}

bool GaussKernel::unreachable_base_directions(const Eigen::Ref<const MatR>& Jc, double rcond) {
    const Eigen::Index nc = Jc.rows();
    if (nc == 0) {
        N_ = Mat::Identity(nu_, nu_);
        return true;
    }
    const auto Jb = Jc.leftCols(nu_);
    have_Gb_ = nc >= nu_;
    if (have_Gb_) {
        Gb_.noalias() = Jb.transpose() * Jb;
        if (surely_full_column_rank(Gb_, nc, rcond)) return false;
    }
    Eigen::JacobiSVD<Mat> svd(Mat(Jb), Eigen::ComputeFullV);
    const Vec& s = svd.singularValues();
    const double thr = rcond * std::max(s(0), kTiny);
    int rank = 0;
    for (Eigen::Index i = 0; i < s.size(); ++i) rank += s(i) > thr ? 1 : 0;
    if (rank == nu_) return false;
    N_ = svd.matrixV().rightCols(nu_ - rank);
    return true;
}

void GaussKernel::base_feasible_basis() {
    // Z₀ = diag(B, I), B an orthonormal basis of the null space of Nᵀ L_bb (nu × nu).
    const Eigen::Index nv = L_.rows();
    Mat C = N_.transpose() * L_.topLeftCorner(nu_, nu_);
    Eigen::JacobiSVD<Mat> svd(C, Eigen::ComputeFullV);
    const Eigen::Index nb = nu_ - C.rows();
    Z_.setZero(nv, nb + nv - nu_);
    Z_.topLeftCorner(nu_, nb) = svd.matrixV().rightCols(nb);
    Z_.bottomRightCorner(nv - nu_, nv - nu_).setIdentity();
    z_free_ = false;
}

bool GaussKernel::tall_first_level(const Eigen::Ref<const Mat>& M,
                                   const Eigen::Ref<const MatR>& A, const Eigen::Ref<const Vec>& b,
                                   const std::vector<int>& rows, const Options& opt,
                                   Result& out) {
    const Eigen::Index nv = A.cols();
    const int m0 = rows.empty() ? 0 : rows[0];
    if (m0 < nv) return false;
    const Eigen::Ref<const MatR> A0 = A.topRows(m0);
    const double tol = opt.rcond * std::max(A0.norm(), kTiny);
    if (!solve_level_tall(A0, b.head(m0), tol, opt.exact_sigma, sol_)) return false;
    out.qdd = sol_.w;
    out.u = M.selfadjointView<Eigen::Upper>() * out.qdd + h_;  // M (q̈ − a), a = −M⁻¹h
    out.gauss_cost = (out.qdd - a_).dot(out.u);
    set_diag(out.diagnostics, 0, m0, static_cast<double>(nv), sol_.sigma_min, sol_.sigma_min_all,
             0, sol_.residual_norm, 0);
    Eigen::Index start = m0;
    for (size_t k = 1; k < rows.size(); ++k) {
        const int m = rows[k];
        const double res = (A.middleRows(start, m) * out.qdd - b.segment(start, m)).norm();
        set_diag(out.diagnostics, static_cast<int>(k), m, 0, 0.0, 0.0, 0, res, 0);
        start += m;
    }
    return true;
}

int GaussKernel::stacked_levels(const std::vector<int>& rows, const Options& opt, Result& out) {
    const Eigen::Index nv = L_.rows();
    if (opt.use_svd || opt.exact_sigma || opt.damping > 0.0 || rows.size() < 2) return 0;
    out.stack_considered = true;
    if (!opt.try_stack) return 0;
    const int K = stacked_prefix(rows.data(), static_cast<int>(rows.size()), static_cast<int>(nv));
    if (K == 0) return 0;
    int mK = 0;
    for (int k = 0; k < K; ++k) mK += rows[k];
    auto B = Ahat_.topRows(mK);
    auto e = r_.head(mK);
    solve_level_qr(B, e, opt.rcond * std::max(B.norm(), kTiny), false, sol_);
    if (sol_.rank != mK) {
        out.stack_deficient = true;
        return 0;
    }
    Vec res = B * sol_.w - e;
    int start = 0;
    for (int k = 0; k < K; ++k) {
        const int m = rows[k];
        start += m;
        set_diag(out.diagnostics, k, m, m, sol_.sigma_min, sol_.sigma_min_all, 0,
                 res.segment(start - m, m).norm(), static_cast<double>(nv - start));
    }
    z_ = sol_.w;
    Z_ = sol_.null_basis;
    z_free_ = false;
    return K;
}

void GaussKernel::recursion(const Eigen::Ref<const MatR>& A, const Eigen::Ref<const Vec>& b,
                            const std::vector<int>& rows, bool base_rows, const Options& opt,
                            Result& out) {
    const Eigen::Index nv = A.cols();
    // All levels at once: Â = A L⁻ᵀ (one triangular solve), r = b − A a.
    Ahat_ = L_.triangularView<Eigen::Lower>().solve(A.transpose()).transpose();
    r_ = b - A * a_;
    z_.setZero(nv);
    z_free_ = true;
    int first = 0;
    if (base_rows) {
        base_feasible_basis();
    } else {
        first = stacked_levels(rows, opt, out);
    }
    Eigen::Index start = 0;
    for (int k = 0; k < first; ++k) start += rows[k];
    for (size_t k = first; k < rows.size(); ++k) {
        const int m = rows[k];
        auto Ahat = Ahat_.middleRows(start, m);
        Vec e = r_.segment(start, m) - Ahat * z_;
        start += m;
        const Eigen::Index p = z_free_ ? nv : Z_.cols();
        const int ki = static_cast<int>(k);
        if (m == 0 || p == 0) {
            set_diag(out.diagnostics, ki, m, 0, 0.0, 0.0, 0, e.norm(), static_cast<double>(p));
            continue;
        }
        Mat B = z_free_ ? Mat(Ahat) : Mat(Ahat * Z_);
        const double tol = opt.rcond * std::max(Ahat.norm(), kTiny);
        if (opt.use_svd) {
            solve_level_svd(B, e, tol, opt.damping, sol_);
        } else {
            solve_level_qr(B, e, tol, opt.exact_sigma, sol_);
        }
        if (sol_.rank) {
            if (z_free_) {
                z_ += sol_.w;
                Z_ = sol_.null_basis;
            } else {
                z_ += Z_ * sol_.w;
                Mat Znew = Z_ * sol_.null_basis;
                Z_.swap(Znew);
            }
            z_free_ = false;
        }
        set_diag(out.diagnostics, ki, m, sol_.rank, sol_.sigma_min, sol_.sigma_min_all,
                 sol_.truncated, (e - B * sol_.w).norm(),
                 static_cast<double>(z_free_ ? nv : Z_.cols()));
    }
    out.qdd = a_ + L_.transpose().triangularView<Eigen::Upper>().solve(z_);
    out.u = L_.triangularView<Eigen::Lower>() * z_;
    out.gauss_cost = z_.squaredNorm();
}

void GaussKernel::split_contact_forces(const Eigen::Ref<const MatR>& Jc, Result& out) {
    const Eigen::Index nc = Jc.rows();
    const Vec ub = out.u.head(nu_);
    if (nc == 0) {
        out.f.resize(0);
        out.split_residual = ub.norm();
        return;
    }
    Mat JbT = Jc.leftCols(nu_).transpose();  // nu × nc
    bool done = false;
    if (nc >= nu_) {
        // Full row rank: f = J_b (J_bᵀ J_b)⁻¹ u_b through the nu × nu normal matrix (formed once
        // per tick, by the base-rank test).
        if (!have_Gb_) Gb_.noalias() = JbT * JbT.transpose();
        const Mat& G = Gb_;
        Eigen::LLT<Mat> llt(G);
        if (llt.info() == Eigen::Success) {
            const Mat Lg = llt.matrixL();
            if (Lg.diagonal().minCoeff() > 1e-8 * std::sqrt(G.trace())) {
                out.f = JbT.transpose() * llt.solve(ub);
                done = true;
            }
        }
    }
    if (!done) {
        Eigen::CompleteOrthogonalDecomposition<Mat> cod(JbT);
        out.f = cod.solve(ub);
    }
    out.split_residual = (JbT * out.f - ub).norm();
}

}  // namespace wbc_kernel
