#include "collision.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>

namespace wbc_kernel {

namespace {

constexpr double kTiny = 1e-30;      // floor of the divisors (segments.py TINY)
constexpr double kPointTol = 1e-18;  // squared length below which a segment is a point
constexpr double kParallel = 1e-12;  // sin² of the angle below which segments are parallel

double unit(double x) { return std::min(std::max(x, 0.0), 1.0); }

double inverse(double x) { return x > kPointTol ? 1.0 / std::max(x, kPointTol) : 0.0; }

// The damper's bound on d̈ (m/s²), −∞ when the pair gets no row (collision_damper.py).
double damper_bound(double d, double rate, const DamperParams& p) {
    const double e = d - p.margin;
    constexpr double none = -std::numeric_limits<double>::infinity();
    if (p.kd <= 0.0) return e < p.influence ? -p.kp * e : none;
    const double lam = p.kp / p.kd;
    const double e_c = p.deceleration / (lam * lam);
    const double v_entry = p.influence <= e_c
                               ? lam * p.influence
                               : std::sqrt(p.deceleration * (2 * p.influence - e_c));
    const double braking = std::sqrt(std::max(p.deceleration * (2.0 * e - e_c), 0.0));
    const double headroom = (e <= e_c ? lam * e : braking) + rate;
    return headroom < v_entry ? -p.kd * headroom : none;
}

// σ = ṫ d₂ − ṡ d₁, the closest points sliding along the segments (segments.py sliding_velocity):
// each parameter inside (0, 1) keeps its optimality condition dᵢᵀ g = 0; parallel segments hold
// s and slide t.
Eigen::Vector3d sliding_velocity(const Eigen::Vector3d& d1, const Eigen::Vector3d& d2,
                                 const Eigen::Vector3d& rd1, const Eigen::Vector3d& rd2,
                                 const Eigen::Vector3d& gap, const Eigen::Vector3d& w, double s,
                                 double t) {
    const double a = d1.dot(d1), e = d2.dot(d2), b = d1.dot(d2);
    const double r1 = gap.dot(rd1) + d1.dot(w), r2 = gap.dot(rd2) + d2.dot(w);
    const bool s_in = s > 0.0 && s < 1.0 && a > kPointTol;
    const bool t_in = t > 0.0 && t < 1.0 && e > kPointTol;
    const double den = a * e - b * b;
    double s_dot = 0.0, t_dot = 0.0;
    if (s_in && t_in && den > kParallel * a * e) {
        const double inv = 1.0 / std::max(den, kTiny);
        s_dot = (e * r1 - b * r2) * inv;
        t_dot = (b * r1 - a * r2) * inv;
    } else if (t_in) {
        t_dot = -r2 / std::max(e, kPointTol);
    } else if (s_in) {
        s_dot = r1 / std::max(a, kPointTol);
    }
    return t_dot * d2 - s_dot * d1;
}

}  // namespace

CollisionKernel::CollisionKernel(const Eigen::MatrixXd& ends, const std::vector<int>& body_joint,
                                 const std::vector<int>& pair_a, const std::vector<int>& pair_b,
                                 const Eigen::VectorXd& radius_sum, const Eigen::MatrixXd& masks,
                                 int n_joints)
    : ends_(ends),
      body_joint_(body_joint),
      pair_a_(pair_a),
      pair_b_(pair_b),
      radius_sum_(radius_sum),
      nv_(masks.cols()),
      n_joints_(n_joints) {
    const Eigen::Index P = n_pairs();
    inv_a_.resize(P);
    inv_e_.resize(P);
    e_.resize(P);
    ae_.resize(P);
    for (Eigen::Index k = 0; k < P; ++k) {
        const double la = (ends_.row(pair_a_[k]).tail<3>() - ends_.row(pair_a_[k]).head<3>())
                              .squaredNorm();
        const double lb = (ends_.row(pair_b_[k]).tail<3>() - ends_.row(pair_b_[k]).head<3>())
                              .squaredNorm();
        inv_a_(k) = inverse(la);
        inv_e_(k) = inverse(lb);
        e_(k) = inv_e_(k) > 0.0 ? lb : 1.0 / kTiny;
        ae_(k) = la * lb + (inv_a_(k) * inv_e_(k) > 0.0 ? 0.0 : 1.0 / kTiny);
    }
    support_.resize(static_cast<size_t>(ends_.rows()));
    for (Eigen::Index b = 0; b < ends_.rows(); ++b) {
        for (Eigen::Index c = 0; c < nv_; ++c) {
            if (masks(b, c) != 0.0) support_[static_cast<size_t>(b)].push_back(static_cast<int>(c));
        }
    }
    start_.resize(3, ends_.rows());
    axis_.resize(3, ends_.rows());
    motion_.resize(12, ends_.rows());
    witness_.resize(9, P);
    scalars_.resize(5, P);
    engaged_.reserve(static_cast<size_t>(P));
}

void CollisionKernel::place_bodies(const CollisionInputs& in) {
    using V3 = Eigen::Vector3d;
    for (Eigen::Index b = 0; b < n_bodies(); ++b) {
        const auto row = in.placements.row(body_joint_[static_cast<size_t>(b)]);
        Eigen::Matrix3d R;
        for (int c = 0; c < 3; ++c) R.col(c) = row.segment<3>(3 * c).transpose();
        const V3 t = row.segment<3>(9).transpose();
        const V3 s0 = R * ends_.row(b).head<3>().transpose() + t;
        const V3 s1 = R * ends_.row(b).tail<3>().transpose() + t;
        start_.col(b) = s0;
        axis_.col(b) = s1 - s0;
        Eigen::Matrix<double, 12, 1> m = Eigen::Matrix<double, 12, 1>::Zero();
        for (int c : support_[static_cast<size_t>(b)]) {
            m.head<6>() += in.J.col(c) * in.v(c);
            m.tail<6>() += in.dJ.col(c) * in.v(c);
        }
        motion_.col(b) = m;
    }
}

void CollisionKernel::distances(const DamperParams& p) {
    using V3 = Eigen::Vector3d;
    engaged_.clear();
    for (Eigen::Index k = 0; k < n_pairs(); ++k) {
        const int ba = pair_a_[static_cast<size_t>(k)], bb = pair_b_[static_cast<size_t>(k)];
        const V3 a0 = start_.col(ba), d1 = axis_.col(ba), b0 = start_.col(bb), d2 = axis_.col(bb);
        const V3 rr = a0 - b0;
        const double bd = d1.dot(d2), c = d1.dot(rr), f = d2.dot(rr);
        const double den = ae_(k) - bd * bd;
        double s = den > kParallel * ae_(k) ? unit((bd * f - c * e_(k)) / std::max(den, kTiny))
                                            : 0.0;
        const double tt = unit((bd * s + f) * inv_e_(k));
        s = unit((bd * tt - c) * inv_a_(k));
        const V3 c1 = a0 + s * d1, c2 = b0 + tt * d2;
        V3 gap = c2 - c1;
        double core = gap.norm();
        const double d = core - radius_sum_(k);
        if (core < 1e-12) {  // crossing cores: any unit normal
            gap = V3(0.0, 0.0, 1.0);
            core = 1.0;
        }
        const V3 n = gap / core;
        const auto ma = motion_.col(ba), mb = motion_.col(bb);
        const V3 pd1 = ma.head<3>() + ma.segment<3>(3).cross(c1);
        const V3 pd2 = mb.head<3>() + mb.segment<3>(3).cross(c2);
        const double rate = n.dot(pd2 - pd1);
        const double bound = damper_bound(d, rate, p);
        witness_.col(k) << c1, c2, n;
        scalars_.col(k) << d, rate, bound, s, tt;
        if (bound > -std::numeric_limits<double>::infinity()) engaged_.push_back(k);
    }
}

void CollisionKernel::write_row(const CollisionInputs& in, Eigen::Index k, Eigen::Index r,
                                CollisionOutputs& out) const {
    using V3 = Eigen::Vector3d;
    const int ba = pair_a_[static_cast<size_t>(k)], bb = pair_b_[static_cast<size_t>(k)];
    const V3 c1 = witness_.col(k).head<3>(), c2 = witness_.col(k).segment<3>(3);
    const V3 n = witness_.col(k).tail<3>();
    const double d = scalars_(0, k), rate = scalars_(1, k), bound = scalars_(2, k);
    const auto ma = motion_.col(ba), mb = motion_.col(bb);
    const V3 pd1 = ma.head<3>() + ma.segment<3>(3).cross(c1);
    const V3 pd2 = mb.head<3>() + mb.segment<3>(3).cross(c2);
    const V3 vrel = pd2 - pd1;
    // rows: nᵀ J_lin + (c × n)ᵀ J_ang on each body's support, second minus first
    const V3 w1 = c1.cross(n), w2 = c2.cross(n);
    auto row = out.Jd.row(r);
    row.setZero();
    for (int col : support_[static_cast<size_t>(bb)]) {
        row(col) += n.dot(in.J.col(col).head<3>()) + w2.dot(in.J.col(col).tail<3>());
    }
    for (int col : support_[static_cast<size_t>(ba)]) {
        row(col) -= n.dot(in.J.col(col).head<3>()) + w1.dot(in.J.col(col).tail<3>());
    }
    const double acc1 = n.dot(ma.segment<3>(6)) + w1.dot(ma.segment<3>(9)) +
                        n.dot(ma.segment<3>(3).cross(pd1));
    const double acc2 = n.dot(mb.segment<3>(6)) + w2.dot(mb.segment<3>(9)) +
                        n.dot(mb.segment<3>(3).cross(pd2));
    const double core_k = d + radius_sum_(k);
    const V3 sigma = sliding_velocity(axis_.col(ba), axis_.col(bb),
                                      ma.segment<3>(3).cross(axis_.col(ba)),
                                      mb.segment<3>(3).cross(axis_.col(bb)), c2 - c1, vrel,
                                      scalars_(3, k), scalars_(4, k));
    const double tangential2 = vrel.dot(vrel) - rate * rate - sigma.dot(sigma);
    const double curvature = core_k > 1e-9 ? tangential2 / std::max(core_k, 1e-9) : 0.0;
    const double drift = acc2 - acc1 + curvature;
    out.keep(r) = k;
    out.values.row(r) << d, rate, bound - drift, drift;
}

Eigen::Index CollisionKernel::rows(const CollisionInputs& in, const DamperParams& p,
                                   CollisionOutputs& out) {
    using Clock = std::chrono::steady_clock;
    const auto t0 = Clock::now();
    place_bodies(in);
    distances(p);
    const auto t1 = Clock::now();
    const auto n_rows = static_cast<Eigen::Index>(engaged_.size());
    for (Eigen::Index r = 0; r < n_rows; ++r) {
        write_row(in, engaged_[static_cast<size_t>(r)], r, out);
    }
    const auto t2 = Clock::now();
    times_.distances = std::chrono::duration<double>(t1 - t0).count();
    times_.rows = std::chrono::duration<double>(t2 - t1).count();
    return n_rows;
}

}  // namespace wbc_kernel
