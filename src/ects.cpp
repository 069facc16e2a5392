#include "ects.hpp"

#include <cmath>

namespace wbc_kernel {

namespace {

constexpr double kTwoPi = 6.283185307179586;

bool fits(const EctsFrame& f, Eigen::Index nv) {
    return f.J.rows() == 6 && f.J.cols() == nv && f.v.size() == 6 && f.d.size() == 6 &&
           f.H.rows() == 4 && f.H.cols() == 4;
}

bool fits(const EctsTerms& t) {
    const Eigen::Index nv = t.f1.J.cols();
    auto six = [](const InVec& x) { return x.size() == 6; };
    return fits(t.f1, nv) && fits(t.f2, nv) && t.H_abs.rows() == 4 && t.H_abs.cols() == 4 &&
           t.H_rel.rows() == 4 && t.H_rel.cols() == 4 && six(t.twist_abs) && six(t.twist_rel) &&
           six(t.acc_abs) && six(t.acc_rel) && (t.phi_prev.size() == 0 || t.phi_prev.size() == 3);
}

// [a x₁ + s x₂; x₂ − β x₁] of a 6-row quantity of both frames into rows 0:12 of out.
template <class In, class Out>
void blend(const In& x1, const In& x2, double a, double s, double beta, Out&& out) {
    out.topRows(6) = a * x1 + s * x2;
    out.bottomRows(6) = x2 - beta * x1;
}

// φ = Log(R₁ᵀR₂), continued through π like tasks.ects_rows.RelativeLogBranch. Returns the
// status (kEctsNotWritten when the logarithm is within 18° of π).
int relative_log(const Eigen::Matrix3d& R12, const InVec& prev, Eigen::Vector3d& phi) {
    if (!log3(R12, phi)) return kEctsNotWritten;
    const double theta = phi.norm();
    if (prev.size() == 3 && theta > 1e-9) {
        const Eigen::Vector3d other = phi * (1.0 - kTwoPi / theta);
        if ((other - prev).norm() < (phi - prev).norm()) {
            phi = other;
            return kEctsBranch;
        }
    }
    return kEctsPrincipal;
}

}  // namespace

Eigen::Matrix3d exp3(const Eigen::Vector3d& w) {
    const double theta = w.norm();
    if (theta == 0.0) return Eigen::Matrix3d::Identity();
    return Eigen::AngleAxisd(theta, w / theta).toRotationMatrix();
}

int ects_rows(const EctsTerms& t, OutMat A, OutVec b, Eigen::Vector3d& phi) {
    if (!fits(t)) return kEctsNotWritten;
    const double a = t.alpha, beta = t.beta, s = 1.0 - t.alpha;
    const Eigen::Matrix3d R1 = t.f1.H.topLeftCorner(3, 3), R2 = t.f2.H.topLeftCorner(3, 3);
    const Eigen::Vector3d p1 = t.f1.H.col(3).head(3), p2 = t.f2.H.col(3).head(3);
    const Eigen::Matrix3d R12 = R1.transpose() * R2;
    int status = kEctsPrincipal;
    Eigen::Matrix3d Ra = s == 0.0 ? R1 : R2;
    Eigen::Vector3d phi_used;
    if (0.0 < s && s < 1.0) {
        status = relative_log(R12, t.phi_prev, phi_used);
        if (status == kEctsNotWritten) return status;
        Ra = R1 * exp3(s * phi_used);
    }
    Eigen::Matrix<double, 12, 1> e;
    Eigen::Vector3d w;
    e.segment<3>(0) = t.H_abs.col(3).head(3) - (a * p1 + s * p2);
    if (!log3(t.H_abs.topLeftCorner(3, 3) * Ra.transpose(), w)) return kEctsNotWritten;
    e.segment<3>(3) = w;
    e.segment<3>(6) = t.H_rel.col(3).head(3) - (p2 - beta * p1);
    const Eigen::Matrix3d R_rel = t.H_rel.topLeftCorner(3, 3);
    if (!log3(beta == 1.0 ? Eigen::Matrix3d(R_rel * R12.transpose())
                          : Eigen::Matrix3d(R_rel * R2.transpose()),
              w)) {
        return kEctsNotWritten;
    }
    e.segment<3>(9) = beta == 1.0 ? Eigen::Vector3d(R1 * w) : w;
    Eigen::MatrixXd J(12, t.f1.J.cols());
    Eigen::Matrix<double, 12, 1> drift, velocity, v_d, a_d;
    blend(t.f1.J, t.f2.J, a, s, beta, J);
    blend(t.f1.d, t.f2.d, a, s, beta, drift);
    blend(t.f1.v, t.f2.v, a, s, beta, velocity);
    v_d << t.twist_abs, t.twist_rel;
    a_d << t.acc_abs, t.acc_rel;
    if (!pd_rows({J, drift, velocity, e, t.kp, t.kd, v_d, a_d, t.kept}, A, b)) {
        return kEctsNotWritten;
    }
    if (0.0 < s && s < 1.0) phi = phi_used;
    return status;
}

void EctsBound::frame(const EctsFrameView& f, const View& v, Eigen::MatrixXd& J,
                      Eigen::Matrix<double, 6, 1>& twist, Eigen::Matrix<double, 6, 1>& drift,
                      Eigen::Matrix4d& H) const {
    const Eigen::Vector3d p(f.t(0), f.t(1), f.t(2));
    FrameTerms terms;
    frame_terms(J_, dJ_, v, f.cols, p, terms);
    J.setZero(6, nv_);
    for (size_t k = 0; k < f.cols.size(); ++k) {
        J.col(f.cols[k]) = terms.J.col(static_cast<Eigen::Index>(k));
    }
    twist = terms.twist;
    drift = terms.drift;
    H.setIdentity();
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) H(i, j) = f.R(i, j);
        H(i, 3) = p(i);
    }
}

int EctsBound::write(const InVec& v, double alpha, double beta, const InVec& phi_prev,
                     Eigen::Vector3d& phi, OutMat A, OutVec b) const {
    if (v.size() != nv_ || A.rows() != dim() || A.cols() != nv_ || b.size() != dim()) {
        return kEctsNotWritten;
    }
    const View vv{v.data(), nv_, 1, v.innerStride(), 0};
    Eigen::MatrixXd J1, J2;
    Eigen::Matrix<double, 6, 1> v1, d1, v2, d2;
    Eigen::Matrix4d H1, H2;
    frame(f1_, vv, J1, v1, d1, H1);
    frame(f2_, vv, J2, v2, d2, H2);
    using Mat4R = Eigen::Matrix<double, 4, 4, Eigen::RowMajor>;
    using MapVec = Eigen::Map<const Eigen::VectorXd>;
    const double* prm = params_;
    const Eigen::Matrix4d H_abs = Eigen::Map<const Mat4R>(prm + 48);
    const Eigen::Matrix4d H_rel = Eigen::Map<const Mat4R>(prm + 64);
    const MapVec kp(prm, 12), kd(prm + 12, 12);
    const MapVec twist_abs(prm + 24, 6), twist_rel(prm + 30, 6);
    const MapVec acc_abs(prm + 36, 6), acc_rel(prm + 42, 6);
    const Eigen::Map<const Eigen::Matrix<std::int64_t, Eigen::Dynamic, 1>> kept(
        kept_.data(), static_cast<Eigen::Index>(kept_.size()));
    return ects_rows({{J1, v1, d1, H1}, {J2, v2, d2, H2}, H_abs, H_rel, twist_abs, twist_rel,
                      acc_abs, acc_rel, kp, kd, kept, alpha, beta, phi_prev},
                     A, b, phi);
}

}  // namespace wbc_kernel
