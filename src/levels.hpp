// One priority level of the closed form: the minimum-norm least-squares solution of B w = e and
// an orthonormal basis of the null space of B left to the levels below (the compiled twin of
// wbc/solvers/linalg.py).
#pragma once

#include <Eigen/Dense>
#include <limits>

namespace wbc_kernel {

using Mat = Eigen::MatrixXd;
using Vec = Eigen::VectorXd;
using MatR = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

constexpr double kTiny = std::numeric_limits<double>::min();
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

//: Largest condition number of BᵀB for which a tall level is solved by the normal equations.
constexpr double kNormalEquationsMaxCond = 1e8;

struct LevelSolution {
    Vec w;             // minimum-norm least-squares solution (p)
    Mat null_basis;    // orthonormal basis of the null space of B (p × (p − rank))
    int rank = 0;
    double sigma_min = 0.0;
    double sigma_min_all = 0.0;
    int truncated = 0;
    double residual_norm = kNaN;  // ‖B w − e‖ when the kernel has it for free
};

// In-place Cholesky factor G = L Lᵀ of a small symmetric positive definite matrix: reads the lower
// triangle of G and leaves L there (the strict upper triangle is left as it was). False when G is
// not positive definite.
bool cholesky_lower(Mat& G);

// x ← (L Lᵀ)⁻¹ x with L the lower triangle of a factor from cholesky_lower.
void cholesky_solve_in_place(const Mat& L, Vec& x);

// An estimate of ‖G⁻¹‖₁ (a lower bound, usually exact) for G = L Lᵀ of size n, Hager–Higham's
// method as LAPACK's pocon runs it; x and z are work vectors.
double inverse_l1_estimate(const Mat& L, Eigen::Index n, Vec& x, Vec& z);

// Overdetermined level of full column rank (m ≥ p). Returns false when B is column-rank
// deficient under tol (the general kernel then takes it).
bool solve_level_tall(const Eigen::Ref<const Mat>& B, const Eigen::Ref<const Vec>& e, double tol,
                      bool exact_sigma, LevelSolution& out);
// The same on row-major rows (a level's stacked rows, read in place).
bool solve_level_tall(const Eigen::Ref<const MatR>& B, const Eigen::Ref<const Vec>& e,
                      double tol, bool exact_sigma, LevelSolution& out);

// Pivoted-QR kernel on Bᵀ (rank-revealing, default).
void solve_level_qr(const Eigen::Ref<const Mat>& B, const Eigen::Ref<const Vec>& e, double tol,
                    bool exact_sigma, LevelSolution& out);

// SVD kernel (reference; damping σ / (σ² + λ²)).
void solve_level_svd(const Eigen::Ref<const Mat>& B, const Eigen::Ref<const Vec>& e, double tol,
                     double damping, LevelSolution& out);

// How many leading levels to stack as one block: the most, at least two, whose rows together
// number at most p (0 when fewer than two fit).
int stacked_prefix(const int* rows, int levels, int p);

}  // namespace wbc_kernel
