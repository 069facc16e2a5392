// Python binding of the compiled ECTS rows (wbc._kernel.ects_rows), registered by module.cpp.
#include <nanobind/eigen/dense.h>
#include <nanobind/nanobind.h>

#include "ects.hpp"

namespace nb = nanobind;
using namespace nb::literals;

namespace {

int ects_rows(wbc_kernel::OutMat A, wbc_kernel::OutVec b, const wbc_kernel::InMat& J1,
              const wbc_kernel::InVec& v1, const wbc_kernel::InVec& d1,
              const wbc_kernel::InMat& H1, const wbc_kernel::InMat& J2,
              const wbc_kernel::InVec& v2, const wbc_kernel::InVec& d2,
              const wbc_kernel::InMat& H2, const wbc_kernel::InMat& H_abs,
              const wbc_kernel::InMat& H_rel, const wbc_kernel::InVec& twist_abs,
              const wbc_kernel::InVec& twist_rel, const wbc_kernel::InVec& acc_abs,
              const wbc_kernel::InVec& acc_rel, const wbc_kernel::InVec& kp,
              const wbc_kernel::InVec& kd, const wbc_kernel::Index& kept, double alpha,
              double beta, const wbc_kernel::InVec& phi_prev, wbc_kernel::OutVec phi) {
    if (phi.size() != 3) return wbc_kernel::kEctsNotWritten;
    Eigen::Vector3d out = phi;
    const int status = wbc_kernel::ects_rows(
        {{J1, v1, d1, H1}, {J2, v2, d2, H2}, H_abs, H_rel, twist_abs, twist_rel, acc_abs,
         acc_rel, kp, kd, kept, alpha, beta, phi_prev},
        A, b, out);
    phi = out;
    return status;
}

}  // namespace

void bind_ects(nb::module_& m) {
    m.def("ects_rows", &ects_rows, "A"_a.noconvert(), "b"_a.noconvert(), "J1"_a, "v1"_a, "d1"_a,
          "H1"_a, "J2"_a, "v2"_a, "d2"_a, "H2"_a, "H_abs"_a, "H_rel"_a, "twist_abs"_a,
          "twist_rel"_a, "acc_abs"_a, "acc_rel"_a, "kp"_a, "kd"_a, "kept"_a, "alpha"_a,
          "beta"_a, "phi_prev"_a, "phi"_a.noconvert(),
          "Write an ECTS task's masked PD rows in place from both end effectors' Jacobians, "
          "twists, drifts and placements (world axes, 4x4), the absolute and relative "
          "references (4x4 poses, 6-vector twists and accelerations), the 12 gains, the kept "
          "rows (empty for all) and the mode (alpha, beta); phi_prev is the last "
          "Log(R1^T R2) (3, or empty). Returns 0 (nothing written: a shape does not fit or an "
          "angle is within 18 degrees of pi), 1 (written) or 2 (written, Log(R1^T R2) "
          "continued through pi); phi receives the Log used when 0 < alpha < 1.");
}
