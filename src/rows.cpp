#include "rows.hpp"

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

}  // namespace wbc_kernel
