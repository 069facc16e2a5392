#include "standard_rows.hpp"

#include <algorithm>

#include "rows.hpp"

namespace wbc_kernel {

namespace {

// b = a_d + K_d (v_d − v) + K_p e − J̇q̇ of one row, in Task.attractor's order of operations.
inline double pd_value(const double* params, int n, Eigen::Index r, double vel, double err,
                       double drift) {
    const double kp = params[r], kd = params[n + r], v_d = params[2 * n + r];
    const double a_d = params[3 * n + r];
    double out = (v_d - vel) * kd;
    out += a_d;
    out += kp * err;
    return out - drift;
}

inline Eigen::Index kept_row(const StandardTask& t, Eigen::Index i) {
    return t.kept.empty() ? i : t.kept[static_cast<size_t>(i)];
}

}  // namespace

void frame_terms(const View& J, const View& dJ, const View& v,
                 const std::vector<Eigen::Index>& cols, const Eigen::Vector3d& p,
                 FrameTerms& out) {
    const size_t nc = cols.size();
    auto& Jl = out.J;
    Jl.resize(6, static_cast<Eigen::Index>(nc));
    Eigen::Matrix<double, 6, 1> twist = Eigen::Matrix<double, 6, 1>::Zero(), dJv = twist;
    for (size_t k = 0; k < nc; ++k) {
        const Eigen::Index c = cols[k];
        const Eigen::Vector3d lin(J(0, c), J(1, c), J(2, c));
        const Eigen::Vector3d ang(J(3, c), J(4, c), J(5, c));
        const auto kk = static_cast<Eigen::Index>(k);
        Jl.col(kk).head<3>() = lin + ang.cross(p);
        Jl.col(kk).tail<3>() = ang;
        const double vc = v(c);
        twist += Jl.col(kk) * vc;
        for (int i = 0; i < 6; ++i) dJv(i) += dJ(i, c) * vc;
    }
    const Eigen::Vector3d omega = twist.tail<3>(), pdot = twist.head<3>();
    out.drift.head<3>() = dJv.head<3>() + dJv.tail<3>().cross(p) + omega.cross(pdot);
    out.drift.tail<3>() = dJv.tail<3>();
    out.twist = twist;
}

Eigen::Index params_size(Kind kind, int n, Eigen::Index nq) {
    switch (kind) {
        case Kind::pose:
            return 4 * n + 16;
        case Kind::com:
            return 4 * n + 3;
        case Kind::posture:
            return 4 * n + nq;
    }
    return -1;
}

std::vector<int> StandardRows::write(const TickTerms& in, double* A, double* b) const {
    std::vector<int> failed;
    for (size_t k = 0; k < tasks_.size(); ++k) {
        const StandardTask& t = tasks_[k];
        switch (t.kind) {
            case Kind::pose:
                if (!write_pose(t, in, A, b)) failed.push_back(static_cast<int>(k));
                break;
            case Kind::com:
                write_com(t, in, A, b);
                break;
            case Kind::posture:
                write_posture(t, in, A, b);
                break;
        }
    }
    return failed;
}

bool StandardRows::write_pose(const StandardTask& t, const TickTerms& in, double* A,
                              double* b) const {
    const int n = t.n;
    const double* prm = t.params;
    const Eigen::Vector3d p(t.t(0), t.t(1), t.t(2));
    Eigen::Matrix<double, 6, 1> e;
    const double* H_ref = prm + 4 * n;  // the reference's 4 × 4 homogeneous matrix, row-major
    e.head<3>() = Eigen::Vector3d(H_ref[3], H_ref[7], H_ref[11]) - p;
    if (n == 6) {
        Eigen::Matrix3d R, R_ref;
        for (int i = 0; i < 3; ++i) {
            for (int j = 0; j < 3; ++j) {
                R(i, j) = t.R(i, j);
                R_ref(i, j) = H_ref[4 * i + j];
            }
        }
        Eigen::Vector3d w;
        if (!log3(R_ref * R.transpose(), w)) return false;
        e.tail<3>() = w;
    }
    FrameTerms f;
    frame_terms(in.J, in.dJ, in.v, t.cols, p, f);
    const auto& Jl = f.J;
    const auto& twist = f.twist;
    const auto& drift = f.drift;
    const size_t nc = t.cols.size();
    const Eigen::Index d = t.dim();
    for (Eigen::Index i = 0; i < d; ++i) {
        const Eigen::Index r = kept_row(t, i);
        double* Ai = A + (t.row + i) * nv_;
        std::fill(Ai, Ai + nv_, 0.0);
        for (size_t k = 0; k < nc; ++k) Ai[t.cols[k]] = Jl(r, static_cast<Eigen::Index>(k));
        b[t.row + i] = pd_value(prm, n, r, twist(r), e(r), drift(r));
    }
    return true;
}

void StandardRows::write_com(const StandardTask& t, const TickTerms& in, double* A,
                             double* b) const {
    const int n = t.n;
    const double* prm = t.params;
    const Eigen::Index d = t.dim();
    for (Eigen::Index i = 0; i < d; ++i) {
        const Eigen::Index r = kept_row(t, i);
        double* Ai = A + (t.row + i) * nv_;
        for (Eigen::Index c = 0; c < nv_; ++c) Ai[c] = in.Jcom(r, c);
        const double err = prm[4 * n + r] - in.com(r);
        b[t.row + i] = pd_value(prm, n, r, in.vcom(r), err, in.acom(r));
    }
}

void StandardRows::write_posture(const StandardTask& t, const TickTerms& in, double* A,
                                 double* b) const {
    const int n = t.n;
    const double* prm = t.params;
    const Eigen::Index d = t.dim();
    for (Eigen::Index i = 0; i < d; ++i) {
        const Eigen::Index r = kept_row(t, i);
        double* Ai = A + (t.row + i) * nv_;
        std::fill(Ai, Ai + nv_, 0.0);
        Ai[t.v_offset + r] = 1.0;
        const Eigen::Index qi = t.q_offset + r;
        const double err = prm[4 * n + qi] - in.q(qi);
        b[t.row + i] = pd_value(prm, n, r, in.v(t.v_offset + r), err, 0.0);
    }
}

}  // namespace wbc_kernel
