// Self-collision rows of capsule and sphere bodies, compiled: the twin of collision_rows in
// wbc/solvers/limits/self_collision.py (numpy), which stays the reference.
#pragma once

#include <Eigen/Dense>
#include <cstdint>
#include <vector>

#include "rows.hpp"

namespace wbc_kernel {

// The damper's parameters (collision_damper.py): margin d_m and influence δ (m), k_p (1/s²),
// k_d (1/s) and the braking deceleration a_b (m/s²).
struct DamperParams {
    double margin, influence, kp, kd, deceleration;
};

// The per-tick inputs: joint placements (n_joints × 12, one row per joint: its rotation to the
// world, column-major, then its position, m; any strides, so that a view of pinocchio's
// data.oMi is read in place), the world joint Jacobian J and its time variation dJ (6 × nv),
// joint velocities v.
struct CollisionInputs {
    InMat placements, J, dJ;
    InVec v;
};

// Wall time of the last call's two passes (s): the distances, rates and engagement test of every
// pair, then the rows of the engaged pairs.
struct CollisionTimes {
    double distances = 0.0, rows = 0.0;
};

// Outputs of the kept rows, compacted at the top of each buffer: pair indices, J_d (rows × nv)
// and the columns (distance d, rate ḋ, lower bound b − γ_d, drift γ_d) per row.
struct CollisionOutputs {
    Eigen::Ref<Eigen::Matrix<std::int64_t, Eigen::Dynamic, 1>> keep;
    OutMat Jd;
    OutMat values;
};

class CollisionKernel {
public:
    // ends: n_bodies × 6 (segment start, end in the parent joint's frame, m); body_joint: row of
    // each body's joint in the placements; pairs: n_pairs × 2 body indices; radius_sum: r₁ + r₂
    // per pair; masks: n_bodies × nv, non-zero on the velocity indices that move each body.
    CollisionKernel(const Eigen::MatrixXd& ends, const std::vector<int>& body_joint,
                    const std::vector<int>& pair_a, const std::vector<int>& pair_b,
                    const Eigen::VectorXd& radius_sum, const Eigen::MatrixXd& masks,
                    int n_joints);

    // Every pair's distance, rate and bound, and the rows of the pairs that engage. Returns
    // the number of rows written. Shapes and values are checked by the caller.
    Eigen::Index rows(const CollisionInputs& in, const DamperParams& p, CollisionOutputs& out);

    Eigen::Index n_bodies() const { return static_cast<Eigen::Index>(ends_.rows()); }
    Eigen::Index n_pairs() const { return static_cast<Eigen::Index>(pair_a_.size()); }
    Eigen::Index nv() const { return nv_; }
    int n_joints() const { return n_joints_; }
    const CollisionTimes& times() const { return times_; }

private:
    // the bodies' segments in the world and their spatial velocities and drifts (v, ω, a, α)
    void place_bodies(const CollisionInputs& in);
    // every pair's witness points, normal, distance, rate and damper bound; the engaged pairs
    // are listed in engaged_
    void distances(const DamperParams& p);
    // the J_d row and the columns of engaged pair k at output row r
    void write_row(const CollisionInputs& in, Eigen::Index k, Eigen::Index r,
                   CollisionOutputs& out) const;

    Eigen::MatrixXd ends_;
    std::vector<int> body_joint_, pair_a_, pair_b_;
    Eigen::VectorXd radius_sum_, inv_a_, inv_e_, e_, ae_;
    std::vector<std::vector<int>> support_;
    Eigen::Index nv_;
    int n_joints_;
    // per-tick work space
    Eigen::Matrix<double, 3, Eigen::Dynamic> start_, axis_;
    Eigen::Matrix<double, 12, Eigen::Dynamic> motion_;
    // per pair: inner witness points c₁, c₂, unit normal n; distance, rate, damper bound and
    // the witness points' parameters s, t on the segments
    Eigen::Matrix<double, 9, Eigen::Dynamic> witness_;
    Eigen::Matrix<double, 5, Eigen::Dynamic> scalars_;
    std::vector<Eigen::Index> engaged_;
    CollisionTimes times_;
};

}  // namespace wbc_kernel
