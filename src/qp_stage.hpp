// One stage of the QP twin on a given active set: the exact equality-constrained KKT point and
// the KKT certificate residuals (the compiled twin of solve_on_active_set in
// wbc/solvers/qp/active_set.py and certify_reference in wbc/solvers/qp/certificate.py).
//
// The stage is  minimize ½ yᵀ H y + gᵀ y  subject to  lo ≤ C y ≤ hi  (unit-norm rows of C).
#pragma once

#include <Eigen/Dense>
#include <cstdint>

namespace wbc_kernel {

using MatS = Eigen::MatrixXd;
using VecS = Eigen::VectorXd;

//: Relative rank threshold of the equality-constrained solves (KKT_RCOND).
constexpr double kKktRcond = 1e-11;
//: Curvature under which a direction of the active face counts as flat, relative to the largest
//: eigenvalue of the stage's Hessian H (FLAT_RCOND).
constexpr double kFlatRcond = 1e-12;
//: A Cholesky factor of P with rcond estimate × ‖P‖₁ above this fraction of λ_max(H) rules out
//: flat directions (the estimate is within a small factor of the true 1/κ, so every eigenvalue
//: of P is then ≫ kFlatRcond λ_max(H)).
constexpr double kFlatGuard = 1e-8;

//: A face-gap upper bound under this (1e-2 of GAP_TOL) is reported in place of the exact gap:
//: the certificate passes on it (and with a margin) whatever the exact value below it is.
constexpr double kGapBound = 1e-12;

// The largest |entry| of a (0 for an empty vector).
inline double inf_norm(const Eigen::Ref<const VecS>& a) {
    return a.size() ? a.cwiseAbs().maxCoeff() : 0.0;
}

struct KKTResiduals {
    double primal = 0.0;
    double stationarity = 0.0;
    double dual = 0.0;
    double complementarity = 0.0;
    double gap = 0.0;
    int active = 0;
};

// w = P⁻¹ rhs for a symmetric P, factored once: by Cholesky when P is well conditioned
// (rcond above kWellConditioned and kThresholdMargin × cond), else the minimum-norm least
// squares at the relative rank threshold cond (a complete orthogonal decomposition).
class SymmetricSolve {
public:
    void compute(const MatS& P, double cond);
    VecS solve(const VecS& rhs) const;

private:
    Eigen::LLT<MatS> llt_;
    Eigen::CompleteOrthogonalDecomposition<MatS> cod_;
    bool empty_ = true;
    bool cholesky_ = false;
};

// Reusable work space of the stage solves (sized on first use, kept between calls).
class StageWorkspace {
public:
    // Exact KKT point with the rows side[i] = +1 held at hi, −1 at lo (0: free), nearest y:
    // yp (n) and multipliers z (m), zero off the active set. `rcond` is the relative rank
    // threshold of the held rows (a larger one keeps only their well-conditioned span).
    void kkt_point(const Eigen::Ref<const MatS>& H, const Eigen::Ref<const VecS>& g,
                   const Eigen::Ref<const MatS>& C, const Eigen::Ref<const VecS>& lo,
                   const Eigen::Ref<const VecS>& hi, const std::int8_t* side,
                   const Eigen::Ref<const VecS>& y, VecS& yp, VecS& z,
                   double rcond = kKktRcond);

    // The certificate residuals of (y, z) (finite y and z). With `need_gap`, the face gap (the
    // costly part: the held rows' null space and the Hessian on it) is computed only when
    // need_gap(the other residuals) says so, else left at +inf: a caller that only asks
    // whether the point passes skips it where another residual already fails.
    KKTResiduals certify(const Eigen::Ref<const MatS>& H, const Eigen::Ref<const VecS>& g,
                         const Eigen::Ref<const MatS>& C, const Eigen::Ref<const VecS>& lo,
                         const Eigen::Ref<const VecS>& hi, const Eigen::Ref<const VecS>& y,
                         const Eigen::Ref<const VecS>& z,
                         bool (*need_gap)(const KKTResiduals&) = nullptr);

    // The least-squares multipliers za (k) of the held rows CA (k×n) at the gradient grad
    // (min-norm solution of CAᵀ za = grad at kKktRcond), from the factorization of the last
    // KKT point when its held rows are CA, else by least_squares.
    VecS held_multipliers(const Eigen::Ref<const MatS>& CA, const VecS& grad) const;

private:
    // How the held rows' range is solved: one triangular solve (full row rank), one small QR
    // of the leading rows of R (a clear rank gap), or complete orthogonal decompositions.
    enum class Range { full, gap, general };
    // Gathers the held rows into CA_ and their targets minus C y into r1. True when they are
    // the rows the factorization in qr_ (at rcond_) was computed from: it stands.
    bool gather_held(const Eigen::Ref<const MatS>& C, const Eigen::Ref<const VecS>& lo,
                     const Eigen::Ref<const VecS>& hi, const std::int8_t* side,
                     const Eigen::Ref<const VecS>& y, VecS& r1);
    // Factors CA_ (qr_, and small_ on a clear rank gap): rank_, range_, face_ok_.
    void factor_held(double rcond);
    // The minimum-norm least-squares solution dp of CA dp = r1.
    VecS range_step(const VecS& r1) const;
    // The minimum-norm least-squares solution za of CAᵀ za = grad (rank at kKktRcond).
    VecS range_multipliers(const VecS& grad) const;
    // The step along the face N (formed here): N w with w the projected Hessian's solution.
    VecS face_step(const Eigen::Ref<const MatS>& H, const VecS& dp);
    // Factors the projected Hessian P_ formed with H (p_solve_, unless p_flat_).
    void factor_projected(const Eigen::Ref<const MatS>& H);
    // The step along the face from the factored projected Hessian and its right-hand side.
    VecS projected_step(const VecS& rhs) const;
    // An orthonormal basis N of the face (formed from the reflectors of qr_ on first use).
    const MatS& face_basis();
    // Nᵀ grad on the face.
    VecS face_gradient(const VecS& grad);
    // λ_max of the symmetric part of H, kept for the next call with the same H.
    double top_eigenvalue(const Eigen::Ref<const MatS>& H);

    Eigen::ColPivHouseholderQR<MatS> qr_;  // of the held rows' transpose (N is Q₂)
    Eigen::HouseholderQR<MatS> small_;     // of [R11 R12]ᵀ (range_ == gap)
    SymmetricSolve p_solve_;  // of P_, unless p_flat_ (P_ is round-off of H: no step)
    bool p_flat_ = true;
    MatS CA_, CZ_, N_, P_, T_, h_seen_;  // CA_: the KKT point's held rows, CZ_: certify's
    MatS CG_, HP_;  // gather_held's scratch; the H that P_ = Nᵀ H N was formed with
    VecS r_, grad_;
    Eigen::Index face_dim_ = 0;  // columns of N
    Eigen::Index rank_ = 0;      // of the held rows at the call's rcond
    double rcond_ = kKktRcond;
    double h_top_ = 0.0;  // top_eigenvalue(h_seen_)
    Range range_ = Range::general;
    bool face_ok_ = false;     // the rank at kKktRcond is rank_ (the certificate's face)
    bool n_ready_ = false;     // N_ holds the face basis (else it comes from qr_)
    bool held_valid_ = false;    // N_ (or qr_'s Q₂) is the face of CA_ at kKktRcond
    bool h_valid_ = false;       // h_seen_ and h_top_ are set
    bool factored_ = false;      // qr_, small_, rank_, range_, face_ok_ factor CA_ at rcond_
    bool face_kept_ = false;     // N_ and P_ are face_step's of that factorization with HP_
};

// Minimum-norm least-squares solution of A x = b; pivots ≤ cond × the largest are dropped.
VecS least_squares(const Eigen::Ref<const MatS>& A, const Eigen::Ref<const VecS>& b, double cond);

// Orthonormal basis of null(B) from the pivoted QR of Bᵀ (|R_ii| > tol count as rank).
MatS null_space(const Eigen::Ref<const MatS>& B, double tol);

// An upper bound of face_gap_on(H, g, N, y) without eigenvalues, from the projected gradient
// r = Nᵀ (H y + g): every charged curvature is at least kFlatRcond λ_max(H), so the gap is at
// most ½ ‖r‖² / (kFlatRcond L) / max(1, |objective|, ½ ‖g‖² / U) with L ≤ λ_max(H) ≤ U
// (a Rayleigh quotient, the row-sum norm). +inf when H has no positive curvature seen.
double face_gap_bound(const Eigen::Ref<const MatS>& H, const Eigen::Ref<const VecS>& g,
                      const Eigen::Ref<const VecS>& rN, const Eigen::Ref<const VecS>& y);

// The largest eigenvalue of ½ (H + Hᵀ) (0 for an empty H).
double top_eigenvalue_of(const Eigen::Ref<const MatS>& H);

// The same on the face spanned by the orthonormal columns of N; top_h is
// top_eigenvalue_of(H).
double face_gap_on(const Eigen::Ref<const MatS>& H, const Eigen::Ref<const VecS>& g,
                   const Eigen::Ref<const MatS>& N, const Eigen::Ref<const VecS>& y,
                   double top_h);
double face_gap_on(const Eigen::Ref<const MatS>& H, const Eigen::Ref<const VecS>& g,
                   const Eigen::Ref<const MatS>& N, const Eigen::Ref<const VecS>& y);

// Objective decrease still available at y on the face that keeps the rows `held` fixed,
// relative to the stage's cost scale max(1, |objective|, ½ ‖g‖² / λ_max(H)) (face_gap in
// wbc/solvers/qp/certificate.py).
double face_gap(const Eigen::Ref<const MatS>& H, const Eigen::Ref<const VecS>& g,
                const Eigen::Ref<const MatS>& C_held, const Eigen::Ref<const VecS>& y);

}  // namespace wbc_kernel
