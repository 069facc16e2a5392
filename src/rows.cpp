#include "rows.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace wbc_kernel {

bool pd_rows(const PDTerms& t, OutMat A, OutVec b) {
    const Eigen::Index n = t.J.rows(), nv = t.J.cols();
    const Eigen::Index kept = t.kept.size() ? t.kept.size() : n;
    auto full = [n](const InVec& x) { return x.size() == n; };
    auto full_or_none = [n](const InVec& x) { return x.size() == n || x.size() == 0; };
    if (!full(t.drift) || !full(t.velocity) || !full(t.error) || !full(t.kp) || !full(t.kd) ||
        !full_or_none(t.v_d) || !full_or_none(t.a_d) || A.rows() != kept || A.cols() != nv ||
        b.size() != kept) {
        return false;
    }
    for (Eigen::Index i = 0; i < t.kept.size(); ++i) {
        if (t.kept(i) < 0 || t.kept(i) >= n) return false;
    }
    for (Eigen::Index i = 0; i < kept; ++i) {
        const Eigen::Index r = t.kept.size() ? static_cast<Eigen::Index>(t.kept(i)) : i;
        // The same operations in the same order as Task.attractor, so both round alike.
        double out = t.v_d.size() ? (t.v_d(r) - t.velocity(r)) * t.kd(r) : t.kd(r) * -t.velocity(r);
        if (t.a_d.size()) out += t.a_d(r);
        out += t.kp(r) * t.error(r);
        b(i) = out - t.drift(r);
        A.row(i) = t.J.row(r);
    }
    return true;
}

bool log3(const Eigen::Matrix3d& R, Eigen::Vector3d& out) {
    const Eigen::Vector3d w(R(2, 1) - R(1, 2), R(0, 2) - R(2, 0), R(1, 0) - R(0, 1));
    const double c = 0.5 * (R.trace() - 1.0);  // cos θ
    if (!(c >= -0.95)) return false;           // near π (or NaN): the caller's log3 decides
    const double s = 0.5 * w.norm();           // sin θ, accurate away from π
    const double theta = std::atan2(s, std::min(c, 1.0));
    // w = 2 sin θ · axis, so Log R = θ / (2 sin θ) · w, with its Taylor series at small θ.
    const double half = theta < 1e-4 ? 0.5 * (1.0 + theta * theta / 6.0) : 0.5 * theta / s;
    out = half * w;
    return true;
}

bool pose_rows(const PoseTerms& t, OutMat A, OutVec b) {
    const int n = t.n;
    if ((n != 3 && n != 6) || t.J.rows() < n || t.drift.size() < n || t.velocity.size() < n ||
        t.R.rows() != 3 || t.R.cols() != 3 || t.R_ref.rows() != 3 || t.R_ref.cols() != 3 ||
        t.p.size() != 3 || t.p_ref.size() != 3) {
        return false;
    }
    Eigen::Matrix<double, 6, 1> e;
    e.head<3>() = t.p_ref - t.p;
    if (n == 6) {
        const Eigen::Matrix3d Rd = t.R_ref * t.R.transpose();
        Eigen::Vector3d w;
        if (!log3(Rd, w)) return false;
        e.tail<3>() = w;
    }
    const InVec error(e.head(n));
    return pd_rows({t.J.topRows(n), t.drift.head(n), t.velocity.head(n), error, t.kp, t.kd, t.v_d,
                    t.a_d, t.kept},
                   A, b);
}

bool pose_rows_frame(const PoseFrameTerms& t, OutMat A, OutVec b) {
    if (t.H.rows() != 4 || t.H.cols() != 4 || t.H_ref.rows() != 4 || t.H_ref.cols() != 4) {
        return false;
    }
    return pose_rows({t.J, t.drift, t.velocity, t.H.topLeftCorner(3, 3),
                      t.H_ref.topLeftCorner(3, 3), t.H.col(3).head(3), t.H_ref.col(3).head(3),
                      t.kp, t.kd, t.v_d, t.a_d, t.kept, t.n},
                     A, b);
}

double state_quaternion_norm(const InVec& q, const InVec& v, double max_speed,
                             double max_coordinate) {
    constexpr double nan = std::numeric_limits<double>::quiet_NaN();
    if (q.size() < 7) return nan;
    for (Eigen::Index i = 0; i < v.size(); ++i) {
        if (!(std::abs(v(i)) <= max_speed)) return nan;  // NaN fails the comparison
    }
    for (Eigen::Index i = 0; i < q.size(); ++i) {
        if (!(std::abs(q(i)) <= max_coordinate)) return nan;
    }
    return q.segment(3, 4).norm();
}

bool is_rigid_transform(const InMat& H, double tol) {
    if (H.rows() != 4 || H.cols() != 4) return false;
    const double a = H(0, 0), b = H(0, 1), c = H(0, 2), d = H(1, 0), e = H(1, 1), f = H(1, 2);
    const double g = H(2, 0), h = H(2, 1), i = H(2, 2);
    const double det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g);
    return std::abs(a * a + d * d + g * g - 1.0) <= tol &&
           std::abs(b * b + e * e + h * h - 1.0) <= tol &&
           std::abs(c * c + f * f + i * i - 1.0) <= tol && std::abs(a * b + d * e + g * h) <= tol &&
           std::abs(a * c + d * f + g * i) <= tol && std::abs(b * c + e * f + h * i) <= tol &&
           std::abs(det - 1.0) <= tol && std::isfinite(H(0, 3) + H(1, 3) + H(2, 3));
}

double bound_excess(const InVec& x, const InVec& lo, const InVec& hi) {
    constexpr double nan = std::numeric_limits<double>::quiet_NaN();
    if (lo.size() != x.size() || hi.size() != x.size()) return nan;
    double worst = -std::numeric_limits<double>::infinity();
    for (Eigen::Index i = 0; i < x.size(); ++i) {
        if (!std::isfinite(x(i))) return nan;
        worst = std::max(worst, std::max(x(i) - hi(i), lo(i) - x(i)));
    }
    return worst;
}

}  // namespace wbc_kernel
