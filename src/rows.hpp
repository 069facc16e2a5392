// Per-task rows of the standard tasks and the per-tick state check, compiled (the twins of
// Task.attractor / Task._put_rows and Robot.check_state in Python, which stay the reference).
#pragma once

#include <Eigen/Dense>
#include <cstdint>

namespace wbc_kernel {

using MatR = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using Strided = Eigen::Stride<Eigen::Dynamic, Eigen::Dynamic>;
using InVec = Eigen::Ref<const Eigen::VectorXd, 0, Eigen::InnerStride<>>;
using InMat = Eigen::Ref<const Eigen::MatrixXd, 0, Strided>;
using OutVec = Eigen::Ref<Eigen::VectorXd, 0, Eigen::InnerStride<>>;
using OutMat = Eigen::Ref<MatR, 0, Strided>;
using Index = Eigen::Ref<const Eigen::Matrix<std::int64_t, Eigen::Dynamic, 1>>;

// The terms of one task in its full dimension n (J: n × nv; the others n; v_d, a_d may be empty
// for zero) and the rows it keeps (kept: indices into 0..n−1 in increasing order, empty for all).
struct PDTerms {
    InMat J;
    InVec drift, velocity, error, kp, kd, v_d, a_d;
    Index kept;
};

// A = J[kept], b = (a_d + K_d (v_d − v) + K_p e − J̇q̇)[kept]. Returns false (nothing written)
// when a shape does not fit; the caller then reports which.
bool pd_rows(const PDTerms& t, OutMat A, OutVec b);

// The rows of a pose task in its first n ∈ {3, 6} rows: e = [p_ref − p; Log(R_ref Rᵀ)] (world
// axes), then the PD rows of pd_rows from the first n rows of J, drift and velocity. Returns false
// (nothing written) when a shape does not fit or when the rotation error is within 18° of π, where
// the caller's reference logarithm takes over.
struct PoseTerms {
    InMat J;
    InVec drift, velocity;
    InMat R, R_ref;
    InVec p, p_ref, kp, kd, v_d, a_d;
    Index kept;
    int n;
};
bool pose_rows(const PoseTerms& t, OutMat A, OutVec b);

// The rows of pose_rows with R, p read from the frame's placement H and R_ref, p_ref from the
// reference H_ref (4 × 4 homogeneous, world): one array each instead of two. Returns false as
// pose_rows does, and when H or H_ref is not 4 × 4.
struct PoseFrameTerms {
    InMat J;
    InVec drift, velocity;
    InMat H, H_ref;
    InVec kp, kd, v_d, a_d;
    Index kept;
    int n;
};
bool pose_rows_frame(const PoseFrameTerms& t, OutMat A, OutVec b);

// Log of a rotation (3,), rad, when its angle is below 162° (cos θ ≥ −0.95); false otherwise.
bool log3(const Eigen::Matrix3d& R, Eigen::Vector3d& out);

// The norm of the base quaternion q[3:7] when every entry of q and v is finite, |v_i| ≤ max_speed
// and |q_i| ≤ max_coordinate outside q[3:7]; NaN otherwise (the caller then finds which).
double state_quaternion_norm(const InVec& q, const InVec& v, double max_speed,
                             double max_coordinate);

// Whether H (4 × 4) holds a rotation and a finite translation: the columns of its rotation block
// orthonormal and its determinant 1, each within tol (the test of wbc.reference.as_se3); false
// for a NaN anywhere in them.
bool is_rigid_transform(const InMat& H, double tol);

// The largest excess max_i max(x_i − hi_i, lo_i − x_i) of x over the bounds (≤ 0 when every x_i
// is within them; −∞ for empty x), NaN when an entry of x is not finite or a size differs.
double bound_excess(const InVec& x, const InVec& lo, const InVec& hi);

}  // namespace wbc_kernel
