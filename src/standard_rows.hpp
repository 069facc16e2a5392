// The rows of the standard tasks (frame and contact poses, the centre of mass, the posture)
// written in one pass from the robot's per-tick terms: the compiled twin of each task's
// write_rows in Python, which stays the reference.
//
// A task is registered once with its rows among the level's rows, its kept rows and a parameter
// block (gains, reference) that the task rewrites in place when its reference or gains change.
// Per tick the kernel reads pinocchio's world joint Jacobian J and its time variation dJ (6 × nv,
// any strides), the frame placements (views of the frames' rotation and translation), the CoM
// terms, q and v, and writes A (m × nv, row-major) and b (m).
#pragma once

#include <Eigen/Dense>
#include <cstdint>
#include <vector>

namespace wbc_kernel {

// A strided read-only view of doubles (rows × cols, element strides).
struct View {
    const double* data = nullptr;
    Eigen::Index rows = 0, cols = 0, row_stride = 0, col_stride = 0;
    double operator()(Eigen::Index i, Eigen::Index j = 0) const {
        return data[i * row_stride + j * col_stride];
    }
};

// What one tick reads (every view checked by the caller against the registered sizes).
struct TickTerms {
    View J, dJ;          // world joint Jacobian and its time variation (6 × nv)
    View Jcom;           // CoM Jacobian (3 × nv)
    View com, vcom, acom;  // CoM position, velocity, drift (3)
    View q, v;           // configuration (nq), velocity (nv)
};

// A frame's LOCAL_WORLD_ALIGNED terms on the velocity columns of its supporting joints: its
// Jacobian J (6 × cols, [linear; angular], world axes), twist J q̇ and drift J̇ q̇ (6 each).
struct FrameTerms {
    Eigen::Matrix<double, 6, Eigen::Dynamic> J;
    Eigen::Matrix<double, 6, 1> twist, drift;
};

// The terms of a frame at world position p from the world joint Jacobian J, its time variation
// dJ (6 × nv) and q̇ (nv), on the columns cols: the world joint columns [v_O; ω] moved to the
// frame origin, v_p = v_O + ω × p; the twist J q̇ and the drift
// J̇ q̇ = [dJ_lin q̇ + (dJ_ang q̇) × p + ω × ṗ; dJ_ang q̇] (the time derivative of v_O + ω × p).
void frame_terms(const View& J, const View& dJ, const View& v,
                 const std::vector<Eigen::Index>& cols, const Eigen::Vector3d& p,
                 FrameTerms& out);

enum class Kind : int { pose = 0, com = 1, posture = 2 };

struct StandardTask {
    Kind kind = Kind::pose;
    Eigen::Index row = 0;          // first row among the level's rows
    int n = 6;                     // full dimension: 3 or 6 (pose), 3 (CoM), na (posture)
    std::vector<Eigen::Index> kept;  // kept rows (0..n−1, increasing); every row when empty
    std::vector<Eigen::Index> cols;  // pose: the velocity columns of the frame's supporting joints
    View t, R;                     // pose: frame translation (3) and rotation (3 × 3), world
    const double* params = nullptr;  // kp (n), kd (n), v_d (n), a_d (n), then the reference
    Eigen::Index q_offset = 0, v_offset = 0;  // posture: first actuated entry of q and of v
    Eigen::Index dim() const { return kept.empty() ? n : static_cast<Eigen::Index>(kept.size()); }
};

// Length of a task's parameter block: 4 n + 16 (pose: the reference's 4 × 4 homogeneous matrix,
// row-major), 4 n + 3 (CoM: c_ref), 4 n + nq (posture: q_ref).
Eigen::Index params_size(Kind kind, int n, Eigen::Index nq);

class StandardRows {
public:
    StandardRows(Eigen::Index nv, Eigen::Index nq) : nv_(nv), nq_(nq) {}
    Eigen::Index nv() const { return nv_; }
    Eigen::Index nq() const { return nq_; }
    const std::vector<StandardTask>& tasks() const { return tasks_; }
    void add(StandardTask task) { tasks_.push_back(std::move(task)); }

    // Writes every task's rows into A (row-major, nv columns) and b. Returns the indices of the
    // tasks not written (a pose whose rotation error is within 18° of π, where the caller's
    // logarithm decides); their rows are left as they were.
    std::vector<int> write(const TickTerms& in, double* A, double* b) const;

private:
    bool write_pose(const StandardTask& t, const TickTerms& in, double* A, double* b) const;
    void write_com(const StandardTask& t, const TickTerms& in, double* A, double* b) const;
    void write_posture(const StandardTask& t, const TickTerms& in, double* A, double* b) const;

    Eigen::Index nv_, nq_;
    std::vector<StandardTask> tasks_;
};

}  // namespace wbc_kernel
