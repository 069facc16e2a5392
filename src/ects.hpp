// The rows of an ECTS task (two end effectors through their absolute and relative variables),
// compiled: the twin of tasks.ects_rows.evaluate (paper form of the absolute angular velocity)
// followed by Task.attractor / Task._put_rows, which stay the reference.
#pragma once

#include <Eigen/Dense>
#include <cstdint>
#include <vector>

#include "rows.hpp"
#include "standard_rows.hpp"

namespace wbc_kernel {

// One end effector's terms, world axes (LOCAL_WORLD_ALIGNED): its Jacobian J (6 × nv), twist
// v = J q̇ and drift d = J̇ q̇ (6 each, [linear; angular]) and its placement H (4 × 4, world).
struct EctsFrame {
    InMat J;
    InVec v, d;
    InMat H;
};

// The task's references (mode's variables) and PD law: the absolute and relative reference
// poses (4 × 4: translation in world axes; rotation R_ad, and R_rd = R₁ᵀR₂ (β = 1) or R₂
// (β = 0)), their twists and accelerations ([linear; angular], world axes, 6 each), the gains
// (12 each), the kept rows (indices into 0..11, empty for all), the mode (α ∈ [0, 1], β ∈ {0, 1})
// and the last φ = Log(R₁ᵀR₂) of the task's branch memory (3, or empty for none).
struct EctsTerms {
    EctsFrame f1, f2;
    InMat H_abs, H_rel;
    InVec twist_abs, twist_rel, acc_abs, acc_rel, kp, kd;
    Index kept;
    double alpha, beta;
    InVec phi_prev;
};

// What ects_rows did.
enum EctsStatus : int {
    kEctsNotWritten = 0,  // a shape did not fit or an angle is within 18° of π: nothing written
    kEctsPrincipal = 1,   // written; φ on the principal branch (or not used: α ∈ {0, 1})
    kEctsBranch = 2,      // written; φ continued through π (the other branch was closer)
};

// The task's masked rows with s = 1 − α:
//     A = [α J₁ + s J₂; J₂ − β J₁],  ẏ and the drift alike,
//     e = [p_ad − p_a; Log(R_ad R_aᵀ); p_rd − p_r; E Log(R_rd R_rᵀ)],
//     b = ÿ_d + K_d (ẏ_d − ẏ) + K_p e − drift,
// R_a = R₁ Exp(s φ) with φ = Log(R₁ᵀR₂) (continued through π when φ_prev is given and the
// other branch φ (1 − 2π/θ) is closer to it), E = R₁ when β = 1 and I when β = 0. phi is set
// to the φ used when 0 < α < 1 (left alone otherwise). The same operations in the same order
// as the Python reference, except the logarithms and the exponential (equal to round-off).
int ects_rows(const EctsTerms& t, OutMat A, OutVec b, Eigen::Vector3d& phi);

// Exp of a rotation vector (3,), rad: the rotation matrix (Eigen's angle-axis form).
Eigen::Matrix3d exp3(const Eigen::Vector3d& w);

// ---------------------------------------------------------------- an ECTS task bound once
// One end effector as the bound rows read it: views of its world translation (3) and rotation
// (3 × 3) that the robot updates in place, and the velocity columns of its supporting joints.
struct EctsFrameView {
    View t, R;
    std::vector<Eigen::Index> cols;
};

// Length of an ECTS task's parameter block (tasks.ects_block): kp, kd, ẏ_d, ÿ_d (12 each), then
// the absolute and the relative reference poses' 4 × 4 homogeneous matrices (row-major).
constexpr Eigen::Index kEctsParams = 80;

// An ECTS task's rows bound once to the robot's per-tick terms (pinocchio's world joint
// Jacobian J and its time variation dJ, 6 × nv, and both frames' placements, all views) and to
// the task's parameter block, read in place: per tick only q̇, the mode and the branch memory
// go in. Each frame's Jacobian, twist and drift come from frame_terms (as the standard pose
// rows'), then ects_rows writes the rows.
class EctsBound {
public:
    EctsBound(Eigen::Index nv, View J, View dJ, EctsFrameView f1, EctsFrameView f2,
              const double* params, std::vector<std::int64_t> kept)
        : nv_(nv), J_(J), dJ_(dJ), f1_(std::move(f1)), f2_(std::move(f2)), params_(params),
          kept_(std::move(kept)) {}
    Eigen::Index nv() const { return nv_; }
    Eigen::Index dim() const {
        return kept_.empty() ? 12 : static_cast<Eigen::Index>(kept_.size());
    }

    // ects_rows at q̇ = v (nv) with the mode (α, β) and the branch memory phi_prev (3, or
    // empty); the same statuses (kEctsNotWritten when v, A or b does not fit).
    int write(const InVec& v, double alpha, double beta, const InVec& phi_prev,
              Eigen::Vector3d& phi, OutMat A, OutVec b) const;

private:
    // The frame's dense Jacobian (6 × nv, zero off its columns), twist, drift and placement.
    void frame(const EctsFrameView& f, const View& v, Eigen::MatrixXd& J,
               Eigen::Matrix<double, 6, 1>& twist, Eigen::Matrix<double, 6, 1>& drift,
               Eigen::Matrix4d& H) const;

    Eigen::Index nv_;
    View J_, dJ_;
    EctsFrameView f1_, f2_;
    const double* params_;
    std::vector<std::int64_t> kept_;
};

}  // namespace wbc_kernel
