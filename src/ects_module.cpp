// Python binding of the compiled ECTS rows (wbc._kernel.ects_rows), registered by module.cpp.
#include <nanobind/eigen/dense.h>
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/string.h>

#include <algorithm>
#include <cstdint>
#include <string>
#include <vector>

#include "binding_checks.hpp"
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

// ---------------------------------------------------------------- an ECTS task bound once
using wbc_bindings::AnyArray;
using wbc_bindings::as_view;
using wbc_bindings::index_list;
using wbc_bindings::IndexArray;
using wbc_bindings::raise_error;

// The bound rows and the arrays they read (kept alive while they are).
struct EctsBoundPy {
    wbc_kernel::EctsBound rows;
    std::vector<AnyArray> keep;
};

wbc_kernel::EctsFrameView frame_view(const char* t_what, const AnyArray& t, const char* R_what,
                                     const AnyArray& R, const IndexArray& cols, long nv) {
    wbc_kernel::EctsFrameView f;
    f.t = as_view(t_what, t, 3, 0);
    f.R = as_view(R_what, R, 3, 3);
    for (Eigen::Index c : index_list("cols", cols, nv, true)) f.cols.push_back(c);
    return f;
}

EctsBoundPy* make_ects_bound(const AnyArray& J, const AnyArray& dJ, const AnyArray& t1,
                             const AnyArray& R1, const IndexArray& cols1, const AnyArray& t2,
                             const AnyArray& R2, const IndexArray& cols2, const AnyArray& params,
                             const IndexArray& kept) {
    const long nv = J.ndim() == 2 ? std::max(1L, static_cast<long>(J.shape(1))) : 1;
    const wbc_kernel::View Jv = as_view("J", J, 6, nv), dJv = as_view("dJ", dJ, 6, nv);
    auto f1 = frame_view("frame 1 translation", t1, "frame 1 rotation", R1, cols1, nv);
    auto f2 = frame_view("frame 2 translation", t2, "frame 2 rotation", R2, cols2, nv);
    const long want = static_cast<long>(wbc_kernel::kEctsParams);
    if (params.ndim() != 1 || static_cast<long>(params.shape(0)) != want || params.stride(0) != 1) {
        nb::list got;
        for (size_t i = 0; i < params.ndim(); ++i) got.append(params.shape(i));
        raise_error("ShapeError", nb::make_tuple("params (contiguous)", nb::make_tuple(want),
                                                 nb::tuple(got)));
    }
    return new EctsBoundPy{
        wbc_kernel::EctsBound(nv, Jv, dJv, std::move(f1), std::move(f2), params.data(),
                              index_list("kept", kept, 12, true)),
        {J, dJ, t1, R1, t2, R2, params}};
}

int ects_bound_write(const EctsBoundPy& self, wbc_kernel::OutMat A, wbc_kernel::OutVec b,
                     const wbc_kernel::InVec& v, double alpha, double beta,
                     const wbc_kernel::InVec& phi_prev, wbc_kernel::OutVec phi) {
    if (phi.size() != 3 || (phi_prev.size() != 0 && phi_prev.size() != 3)) {
        return wbc_kernel::kEctsNotWritten;
    }
    Eigen::Vector3d out = phi;
    const int status = self.rows.write(v, alpha, beta, phi_prev, out, A, b);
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
    nb::class_<EctsBoundPy>(m, "EctsRows")
        .def(nb::new_(&make_ects_bound), "J"_a.noconvert(), "dJ"_a.noconvert(),
             "t1"_a.noconvert(), "R1"_a.noconvert(), "cols1"_a, "t2"_a.noconvert(),
             "R2"_a.noconvert(), "cols2"_a, "params"_a.noconvert(), "kept"_a,
             "An ECTS task's rows bound once: views (float64, any strides, read in place at "
             "every write) of the world joint Jacobian J and its time variation dJ (6 x nv), "
             "each end effector's world translation (3) and rotation (3x3) with the velocity "
             "columns of its supporting joints (increasing), the task's parameter block (80, "
             "contiguous: kp, kd, the reference twists and accelerations (12 each), the "
             "absolute and relative reference poses' 4x4 matrices, row-major) and its kept "
             "rows (empty for all).")
        .def_prop_ro("rows", [](const EctsBoundPy& s) { return static_cast<long>(s.rows.dim()); },
                     "Rows written (the kept rows).")
        .def("write", &ects_bound_write, "A"_a.noconvert(), "b"_a.noconvert(), "v"_a,
             "alpha"_a, "beta"_a, "phi_prev"_a, "phi"_a.noconvert(),
             "ects_rows() from the bound views at velocity v (nv) and the mode (alpha, beta); "
             "phi_prev is the last Log(R1^T R2) (3, or empty). Returns 0 (nothing written: a "
             "shape does not fit or an angle is within 18 degrees of pi), 1 (written) or 2 "
             "(written, Log(R1^T R2) continued through pi); phi receives the Log used when "
             "0 < alpha < 1.");
}
