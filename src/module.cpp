// Python bindings of the compiled closed form: wbc._kernel.GaussKernel. Every argument is
// checked here (shapes, finiteness, ranges) and a bad one raises the matching wbc.errors
// exception before any arithmetic touches it.
#include <nanobind/eigen/dense.h>
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <optional>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "active_set.hpp"
#include "binding_checks.hpp"
#include "certified.hpp"
#include "collision.hpp"
#include "degenerate.hpp"
#include "gauss.hpp"
#include "held_rows.hpp"
#include "level_stage.hpp"
#include "nnls.hpp"
#include "pinning.hpp"
#include "primal.hpp"
#include "qp_stage.hpp"
#include "rows.hpp"
#include "stage_paths.hpp"
#include "standard_rows.hpp"

void bind_ects(nanobind::module_& m);  // ects_module.cpp

namespace nb = nanobind;
using namespace nb::literals;
using wbc_kernel::Mat;
using wbc_kernel::MatR;
using wbc_kernel::Vec;

namespace {

using Array = nb::ndarray<const double, nb::c_contig, nb::device::cpu>;
using MapMatR = Eigen::Map<const MatR>;
using MapVec = Eigen::Map<const Vec>;

using wbc_bindings::raise_error;

void check_shape(const char* what, Eigen::Index rows, Eigen::Index cols, Eigen::Index want_rows,
                 Eigen::Index want_cols, bool matrix) {
    if (rows == want_rows && (!matrix || cols == want_cols)) return;
    nb::tuple expected = matrix ? nb::make_tuple(want_rows, want_cols) : nb::make_tuple(want_rows);
    nb::tuple got = matrix ? nb::make_tuple(rows, cols) : nb::make_tuple(rows);
    raise_error("ShapeError", nb::make_tuple(what, expected, got));
}

template <class Derived>
void check_finite(const char* what, const Eigen::DenseBase<Derived>& x, bool upper_only = false) {
    // The common case first: a finite sum means finite entries (NaN and infinity propagate);
    // only a non-finite sum (or an overflow of finite entries) takes the entrywise search.
    if (!upper_only && std::isfinite(x.sum())) return;
    if (upper_only) {
        double sum = 0.0;
        for (Eigen::Index j = 0; j < x.cols(); ++j) sum += x.col(j).head(std::min(j + 1, x.rows())).sum();
        if (std::isfinite(sum)) return;
    }
    std::vector<Eigen::Index> bad;
    for (Eigen::Index i = 0; i < x.rows(); ++i) {
        for (Eigen::Index j = upper_only ? i : 0; j < x.cols(); ++j) {
            if (!std::isfinite(x(i, j))) bad.push_back(i * x.cols() + j);
        }
    }
    if (bad.empty()) return;
    nb::list idx;
    for (auto k : bad) idx.append(k);
    raise_error("NonFiniteError", nb::make_tuple(what, idx));
}

void check_parameter(const char* what, double value, double hi, bool hi_open) {
    const bool ok = std::isfinite(value) && value >= 0.0 && (hi_open ? value < hi : value <= hi);
    if (ok) return;
    std::string range = hi_open ? "[0, " + std::to_string(hi) + ")" : "[0, inf)";
    raise_error("InvalidParameterError",
                nb::make_tuple(std::string(what) + " must be in " + range + ", got " +
                               std::to_string(value)));
}

// A vector or matrix handed to Python as a NumPy array without a copy: the array owns it.
template <class T>
nb::object to_numpy(T&& x) {
    using D = std::decay_t<T>;
    auto* p = new D(std::move(x));
    nb::capsule owner(p, [](void* ptr) noexcept { delete static_cast<D*>(ptr); });
    if constexpr (D::ColsAtCompileTime == 1) {
        const size_t shape[1] = {static_cast<size_t>(p->size())};
        return nb::cast(nb::ndarray<nb::numpy, double, nb::ndim<1>>(p->data(), 1, shape, owner));
    } else {
        const size_t shape[2] = {static_cast<size_t>(p->rows()), static_cast<size_t>(p->cols())};
        const int64_t strides[2] = {1, static_cast<int64_t>(p->rows())};  // column-major
        return nb::cast(
            nb::ndarray<nb::numpy, double, nb::ndim<2>>(p->data(), 2, shape, owner, strides));
    }
}

nb::tuple result_tuple(wbc_kernel::Result& out) {
    return nb::make_tuple(to_numpy(std::move(out.qdd)), to_numpy(std::move(out.u)),
                          to_numpy(std::move(out.tau)), to_numpy(std::move(out.f)),
                          to_numpy(std::move(out.diagnostics)), out.gauss_cost,
                          out.split_residual, out.dynamics_residual, out.base_constraint_rows,
                          out.tall_path, out.stack_considered, out.stack_deficient);
}

// Checks every argument, then solves; raises the wbc.errors exception of a bad one.
void solve_checked(wbc_kernel::GaussKernel& self, const Eigen::Ref<const Mat>& M,
                   const Eigen::Ref<const Vec>& h, const Eigen::Ref<const MatR>& A,
                   const Eigen::Ref<const Vec>& b, const std::vector<int>& rows,
                   const Eigen::Ref<const MatR>& Jc, double rcond, double damping, bool use_svd,
                   bool exact_sigma, bool try_stack, int n_unactuated, wbc_kernel::Result& out) {
    const Eigen::Index nv = M.rows();
    if (n_unactuated < 6 || n_unactuated % 6 != 0) {
        raise_error("InvalidParameterError",
                    nb::make_tuple("n_unactuated must be a positive multiple of 6 (one per "
                                   "free-flyer), got " + std::to_string(n_unactuated)));
    }
    if (nv <= n_unactuated)
        raise_error("ShapeError",
                    nb::make_tuple("M", nb::make_tuple(n_unactuated + 1, n_unactuated + 1),
                                   nb::make_tuple(M.rows(), M.cols())));
    check_shape("M", M.rows(), M.cols(), nv, nv, true);
    check_shape("h", h.rows(), 1, nv, 1, false);
    check_shape("A", A.rows(), A.cols(), A.rows(), nv, true);
    check_shape("b", b.rows(), 1, A.rows(), 1, false);
    check_shape("Jc", Jc.rows(), Jc.cols(), Jc.rows(), nv, true);
    long total = 0;
    for (int m : rows) {
        if (m < 0) {
            raise_error("InvalidParameterError",
                        nb::make_tuple("level rows must be >= 0, got " + std::to_string(m)));
        }
        total += m;
    }
    if (total != A.rows()) {
        raise_error("ShapeError", nb::make_tuple("A", nb::make_tuple(total, nv),
                                                 nb::make_tuple(A.rows(), A.cols())));
    }
    check_parameter("rcond", rcond, 1.0, true);
    check_parameter("damping", damping, HUGE_VAL, false);
    check_finite("M", M, true);
    check_finite("h", h);
    check_finite("A", A);
    check_finite("b", b);
    check_finite("Jc", Jc);
    wbc_kernel::Options opt;
    opt.rcond = rcond;
    opt.damping = damping;
    opt.use_svd = use_svd || damping > 0.0;
    opt.exact_sigma = exact_sigma;
    opt.try_stack = try_stack;
    opt.n_unactuated = n_unactuated;
    {
        nb::gil_scoped_release release;
        try {
            self.solve(M, h, A, b, rows, Jc, opt, out);
        } catch (const std::runtime_error& err) {
            nb::gil_scoped_acquire acquire;
            PyErr_SetString(PyExc_FloatingPointError, err.what());
            throw nb::python_error();
        }
    }
}

nb::tuple solve(wbc_kernel::GaussKernel& self, const Eigen::Ref<const Mat>& M,
                const Eigen::Ref<const Vec>& h, const Eigen::Ref<const MatR>& A,
                const Eigen::Ref<const Vec>& b, const std::vector<int>& rows,
                const Eigen::Ref<const MatR>& Jc, double rcond, double damping, bool use_svd,
                bool exact_sigma, bool try_stack, int n_unactuated) {
    wbc_kernel::Result out;
    solve_checked(self, M, h, A, b, rows, Jc, rcond, damping, use_svd, exact_sigma, try_stack,
                  n_unactuated, out);
    return result_tuple(out);
}

// One tick from the levels as the stack collects them: unweighted rows per level, √weight per
// row, and the indices of the contact rows among all rows. The weighted stacked (A, b) and J_c are
// assembled here, then solve() runs; the unweighted residuals A q̈ − b of every row are returned
// after its tuple.
nb::tuple solve_levels(wbc_kernel::GaussKernel& self, const Eigen::Ref<const Mat>& M,
                       const Eigen::Ref<const Vec>& h,
                       const std::vector<Array>& A_list, const std::vector<Array>& b_list,
                       const std::vector<Array>& sw_list,
                       const Eigen::Ref<const Eigen::Matrix<std::int64_t, Eigen::Dynamic, 1>>& contact,
                       double rcond, double damping, bool use_svd, bool exact_sigma,
                       bool try_stack, int n_unactuated) {
    const Eigen::Index nv = M.rows();
    // Views of the arrays (each ndarray keeps its Python object alive during the call).
    std::vector<MapMatR> As;
    std::vector<MapVec> bs, sws;
    for (const Array& a : A_list) {
        if (a.ndim() != 2) raise_error("ShapeError", nb::make_tuple("A", nb::make_tuple(-1, nv), nb::make_tuple(a.ndim())));
        As.emplace_back(a.data(), static_cast<Eigen::Index>(a.shape(0)), static_cast<Eigen::Index>(a.shape(1)));
    }
    for (const Array& x : b_list) {
        if (x.ndim() != 1) raise_error("ShapeError", nb::make_tuple("b", nb::make_tuple(-1), nb::make_tuple(x.ndim())));
        bs.emplace_back(x.data(), static_cast<Eigen::Index>(x.shape(0)));
    }
    for (const Array& x : sw_list) {
        if (x.ndim() != 1) raise_error("ShapeError", nb::make_tuple("sqrt_weights", nb::make_tuple(-1), nb::make_tuple(x.ndim())));
        sws.emplace_back(x.data(), static_cast<Eigen::Index>(x.shape(0)));
    }
    if (bs.size() != As.size() || sws.size() != As.size()) {
        raise_error("ShapeError", nb::make_tuple("levels", nb::make_tuple(As.size()),
                                                 nb::make_tuple(bs.size(), sws.size())));
    }
    std::vector<int> rows;
    Eigen::Index m = 0;
    for (size_t k = 0; k < As.size(); ++k) {
        check_shape("A", As[k].rows(), As[k].cols(), As[k].rows(), nv, true);
        check_shape("b", bs[k].rows(), 1, As[k].rows(), 1, false);
        check_shape("sqrt_weights", sws[k].rows(), 1, As[k].rows(), 1, false);
        check_finite("sqrt_weights", sws[k]);
        if (sws[k].size() && sws[k].minCoeff() < 0.0) {
            raise_error("InvalidParameterError",
                        nb::make_tuple(std::string("sqrt_weights must be >= 0")));
        }
        rows.push_back(static_cast<int>(As[k].rows()));
        m += As[k].rows();
    }
    MatR A(m, nv), Jc(contact.size(), nv);
    Vec b(m);
    Eigen::Index start = 0;
    for (size_t k = 0; k < As.size(); ++k) {
        const Eigen::Index mk = As[k].rows();
        A.middleRows(start, mk) = sws[k].asDiagonal() * As[k];
        b.segment(start, mk) = sws[k].cwiseProduct(bs[k]);
        start += mk;
    }
    for (Eigen::Index i = 0; i < contact.size(); ++i) {
        if (contact(i) < 0 || contact(i) >= m) {
            raise_error("InvalidParameterError",
                        nb::make_tuple("contact row index " + std::to_string(contact(i)) +
                                       " outside 0.." + std::to_string(m - 1)));
        }
        // the contact rows unweighted: find the level of row contact(i)
        Eigen::Index r = contact(i);
        size_t k = 0;
        while (r >= As[k].rows()) r -= As[k++].rows();
        Jc.row(i) = As[k].row(r);
    }
    wbc_kernel::Result out;
    solve_checked(self, M, h, A, b, rows, Jc, rcond, damping, use_svd, exact_sigma, try_stack,
                  n_unactuated, out);
    Vec residual(m);
    start = 0;
    for (size_t k = 0; k < As.size(); ++k) {
        const Eigen::Index mk = As[k].rows();
        residual.segment(start, mk) = As[k] * out.qdd - bs[k];
        start += mk;
    }
    nb::object res = to_numpy(std::move(residual));
    return nb::make_tuple(result_tuple(out), res);
}

bool pd_rows(wbc_kernel::OutMat A, wbc_kernel::OutVec b, const wbc_kernel::InMat& J,
             const wbc_kernel::InVec& drift, const wbc_kernel::InVec& velocity,
             const wbc_kernel::InVec& error, const wbc_kernel::InVec& kp,
             const wbc_kernel::InVec& kd, const wbc_kernel::InVec& v_d,
             const wbc_kernel::InVec& a_d, const wbc_kernel::Index& kept) {
    return wbc_kernel::pd_rows({J, drift, velocity, error, kp, kd, v_d, a_d, kept}, A, b);
}

bool pose_rows(wbc_kernel::OutMat A, wbc_kernel::OutVec b, const wbc_kernel::InMat& J,
               const wbc_kernel::InVec& drift, const wbc_kernel::InVec& velocity,
               const wbc_kernel::InMat& R, const wbc_kernel::InVec& p,
               const wbc_kernel::InMat& R_ref, const wbc_kernel::InVec& p_ref,
               const wbc_kernel::InVec& kp, const wbc_kernel::InVec& kd,
               const wbc_kernel::InVec& v_d, const wbc_kernel::InVec& a_d,
               const wbc_kernel::Index& kept, int n) {
    return wbc_kernel::pose_rows({J, drift, velocity, R, R_ref, p, p_ref, kp, kd, v_d, a_d, kept, n},
                                 A, b);
}

bool pose_rows_frame(wbc_kernel::OutMat A, wbc_kernel::OutVec b, const wbc_kernel::InMat& J,
                     const wbc_kernel::InVec& drift, const wbc_kernel::InVec& velocity,
                     const wbc_kernel::InMat& H, const wbc_kernel::InMat& H_ref,
                     const wbc_kernel::InVec& kp, const wbc_kernel::InVec& kd,
                     const wbc_kernel::InVec& v_d, const wbc_kernel::InVec& a_d,
                     const wbc_kernel::Index& kept, int n) {
    return wbc_kernel::pose_rows_frame({J, drift, velocity, H, H_ref, kp, kd, v_d, a_d, kept, n},
                                       A, b);
}

bool all_finite(const std::vector<Array>& arrays) {
    for (const Array& a : arrays) {
        const MapVec x(a.data(), static_cast<Eigen::Index>(a.size()));
        // A finite sum means finite entries; only a non-finite sum needs the entrywise test.
        if (!std::isfinite(x.sum()) && !x.allFinite()) return false;
    }
    return true;
}

Eigen::Vector3d log3(const Eigen::Matrix3d& R) {
    Eigen::Vector3d out;
    if (!wbc_kernel::log3(R, out)) out.setConstant(std::nan(""));
    return out;
}

void check_positive(const char* what, double value, bool zero_ok) {
    if (std::isfinite(value) && (zero_ok ? value >= 0.0 : value > 0.0)) return;
    raise_error("InvalidParameterError",
                nb::make_tuple(std::string(what) + (zero_ok ? " must be finite and >= 0, got "
                                                            : " must be finite and > 0, got ") +
                               std::to_string(value)));
}

void check_index(const char* what, int value, int size) {
    if (value >= 0 && value < size) return;
    raise_error("InvalidParameterError",
                nb::make_tuple(std::string(what) + " index " + std::to_string(value) +
                               " outside 0.." + std::to_string(size - 1)));
}

wbc_kernel::CollisionKernel* make_collision_kernel(const Eigen::MatrixXd& ends,
                                                   const std::vector<int>& body_joint,
                                                   const std::vector<int>& pair_a,
                                                   const std::vector<int>& pair_b,
                                                   const Eigen::VectorXd& radius_sum,
                                                   const Eigen::MatrixXd& masks, int n_joints) {
    const Eigen::Index nb_ = ends.rows(), np_ = static_cast<Eigen::Index>(pair_a.size());
    check_shape("ends", ends.rows(), ends.cols(), nb_, 6, true);
    check_shape("body_joint", static_cast<Eigen::Index>(body_joint.size()), 1, nb_, 1, false);
    check_shape("pair_b", static_cast<Eigen::Index>(pair_b.size()), 1, np_, 1, false);
    check_shape("radius_sum", radius_sum.rows(), 1, np_, 1, false);
    check_shape("masks", masks.rows(), masks.cols(), nb_, masks.cols(), true);
    check_finite("ends", ends);
    check_finite("radius_sum", radius_sum);
    for (int j : body_joint) check_index("body_joint", j, n_joints);
    for (Eigen::Index k = 0; k < np_; ++k) {
        check_index("pair body", pair_a[static_cast<size_t>(k)], static_cast<int>(nb_));
        check_index("pair body", pair_b[static_cast<size_t>(k)], static_cast<int>(nb_));
    }
    return new wbc_kernel::CollisionKernel(ends, body_joint, pair_a, pair_b, radius_sum, masks,
                                           n_joints);
}

Eigen::Index collision_rows(wbc_kernel::CollisionKernel& self,
                            const wbc_kernel::InMat& placements,
                            const wbc_kernel::InMat& J, const wbc_kernel::InMat& dJ,
                            const wbc_kernel::InVec& v, double margin, double influence,
                            double kp, double kd, double deceleration,
                            Eigen::Ref<Eigen::Matrix<std::int64_t, Eigen::Dynamic, 1>> keep,
                            wbc_kernel::OutMat Jd, wbc_kernel::OutMat values) {
    const Eigen::Index nv = self.nv(), P = self.n_pairs();
    check_shape("placements", placements.rows(), placements.cols(), self.n_joints(), 12, true);
    check_shape("J", J.rows(), J.cols(), 6, nv, true);
    check_shape("dJ", dJ.rows(), dJ.cols(), 6, nv, true);
    check_shape("v", v.rows(), 1, nv, 1, false);
    check_shape("keep", keep.rows(), 1, P, 1, false);
    check_shape("Jd", Jd.rows(), Jd.cols(), P, nv, true);
    check_shape("values", values.rows(), values.cols(), P, 4, true);
    check_finite("placements", placements);
    check_finite("J", J);
    check_finite("dJ", dJ);
    check_finite("v", v);
    if (!std::isfinite(margin)) {
        raise_error("InvalidParameterError",
                    nb::make_tuple("margin must be finite, got " + std::to_string(margin)));
    }
    check_positive("influence", influence, false);
    check_positive("kp", kp, true);
    check_positive("kd", kd, true);
    check_positive("deceleration", deceleration, false);
    wbc_kernel::CollisionOutputs out{keep, Jd, values};
    return self.rows({placements, J, dJ, v}, {margin, influence, kp, kd, deceleration}, out);
}

// ------------------------------------------------------------------ QP stage on an active set
using Mask = nb::ndarray<const std::int8_t, nb::ndim<1>, nb::c_contig, nb::device::cpu>;

// NaN anywhere in a bound vector (±inf is a valid bound).
void check_not_nan(const char* what, const Eigen::Ref<const Vec>& x) {
    std::vector<Eigen::Index> bad;
    for (Eigen::Index i = 0; i < x.size(); ++i) {
        if (std::isnan(x(i))) bad.push_back(i);
    }
    if (bad.empty()) return;
    nb::list idx;
    for (auto k : bad) idx.append(k);
    raise_error("NonFiniteError", nb::make_tuple(what, idx));
}

// Shapes and finiteness of a stage (H n x n, g n, C m x n, lo and hi m, y n).
void check_stage(const Eigen::Ref<const MatR>& H, const Eigen::Ref<const Vec>& g,
                 const Eigen::Ref<const MatR>& C, const Eigen::Ref<const Vec>& lo,
                 const Eigen::Ref<const Vec>& hi, const Eigen::Ref<const Vec>& y) {
    const Eigen::Index n = y.size(), m = C.rows();
    check_shape("H", H.rows(), H.cols(), n, n, true);
    check_shape("g", g.size(), 1, n, 1, false);
    check_shape("C", C.rows(), C.cols(), m, n, true);
    check_shape("lo", lo.size(), 1, m, 1, false);
    check_shape("hi", hi.size(), 1, m, 1, false);
    check_finite("H", H);
    check_finite("g", g);
    check_finite("C", C);
    check_finite("y", y);
    check_not_nan("lo", lo);
    check_not_nan("hi", hi);
}

wbc_kernel::StageWorkspace& stage_workspace() {
    static wbc_kernel::StageWorkspace ws;  // the GIL is held: one caller at a time
    return ws;
}

nb::tuple qp_kkt_point(const Eigen::Ref<const MatR>& H, const Eigen::Ref<const Vec>& g,
                       const Eigen::Ref<const MatR>& C, const Eigen::Ref<const Vec>& lo,
                       const Eigen::Ref<const Vec>& hi, const Mask& side,
                       const Eigen::Ref<const Vec>& y, double rcond) {
    check_stage(H, g, C, lo, hi, y);
    if (!(rcond > 0.0 && rcond < 1.0)) {
        raise_error("InvalidParameterError",
                    nb::make_tuple("rcond must be in (0, 1), got " + std::to_string(rcond)));
    }
    check_shape("side", static_cast<Eigen::Index>(side.shape(0)), 1, C.rows(), 1, false);
    const std::int8_t* s = side.data();
    for (Eigen::Index i = 0; i < C.rows(); ++i) {
        if (s[i] < -1 || s[i] > 1) {
            raise_error("InvalidParameterError",
                        nb::make_tuple("side must hold -1 (lower), 0 (free) or +1 (upper), got " +
                                       std::to_string(int(s[i])) + " at row " +
                                       std::to_string(i)));
        }
    }
    Vec yp, z;
    stage_workspace().kkt_point(H, g, C, lo, hi, s, y, yp, z, rcond);
    return nb::make_tuple(yp, z);
}

nb::tuple qp_certificate(const Eigen::Ref<const MatR>& H, const Eigen::Ref<const Vec>& g,
                         const Eigen::Ref<const MatR>& C, const Eigen::Ref<const Vec>& lo,
                         const Eigen::Ref<const Vec>& hi, const Eigen::Ref<const Vec>& y,
                         const Eigen::Ref<const Vec>& z) {
    check_stage(H, g, C, lo, hi, y);
    check_shape("z", z.size(), 1, C.rows(), 1, false);
    check_finite("z", z);
    const wbc_kernel::KKTResiduals r = stage_workspace().certify(H, g, C, lo, hi, y, z);
    return nb::make_tuple(r.primal, r.stationarity, r.dual, r.complementarity, r.active, r.gap);
}

// ------------------------------------------------------------------ closed form with held rows
nb::tuple held_rows_closed_form(const Eigen::Ref<const MatR>& M, const Eigen::Ref<const Vec>& h,
                                const Eigen::Ref<const MatR>& Jc, const Eigen::Ref<const MatR>& A,
                                const Eigen::Ref<const Vec>& b, const std::vector<int>& rows,
                                const Eigen::Ref<const MatR>& CA, const Eigen::Ref<const Vec>& bA,
                                double rcond, double damping, int nu) {
    const Eigen::Index nv = M.rows(), nc = Jc.rows();
    check_shape("M", M.rows(), M.cols(), nv, nv, true);
    check_shape("h", h.size(), 1, nv, 1, false);
    check_shape("Jc", Jc.rows(), Jc.cols(), nc, nv, true);
    check_shape("A", A.rows(), A.cols(), A.rows(), nv, true);
    check_shape("b", b.size(), 1, A.rows(), 1, false);
    check_shape("C_held", CA.rows(), CA.cols(), CA.rows(), nv + nc, true);
    check_shape("b_held", bA.size(), 1, CA.rows(), 1, false);
    Eigen::Index total = 0;
    for (int r : rows) {
        if (r < 0) {
            raise_error("InvalidParameterError",
                        nb::make_tuple("level row counts must be >= 0, got " + std::to_string(r)));
        }
        total += r;
    }
    if (total != A.rows()) {
        raise_error("InvalidParameterError",
                    nb::make_tuple("level row counts add up to " + std::to_string(total) +
                                   ", A has " + std::to_string(A.rows()) + " rows"));
    }
    if (nu < 0 || nu > nv || nu > nv + nc) {
        raise_error("InvalidParameterError",
                    nb::make_tuple("nu must be in [0, nv = " + std::to_string(nv) + "], got " +
                                   std::to_string(nu)));
    }
    check_finite("M", M);
    check_finite("h", h);
    check_finite("Jc", Jc);
    check_finite("A", A);
    check_finite("b", b);
    check_finite("C_held", CA);
    check_finite("b_held", bA);
    check_parameter("rcond", rcond, 1.0, true);
    check_parameter("damping", damping, HUGE_VAL, false);
    wbc_kernel::HeldRowsSolution out;
    wbc_kernel::closed_form_with_rows(M, h, Jc, A, b, rows.data(), static_cast<int>(rows.size()),
                                      CA, bA, rcond, damping, nu, out);
    return nb::make_tuple(to_numpy(std::move(out.qdd)), to_numpy(std::move(out.f)),
                          out.top_residual);
}

// ------------------------------------------------------------ QP stage: active-set corrections
void check_correction_args(int max_corrections, double remaining) {
    if (max_corrections < 0) {
        raise_error("InvalidParameterError",
                    nb::make_tuple("max_corrections must be >= 0, got " +
                                   std::to_string(max_corrections)));
    }
    if (std::isnan(remaining)) {
        raise_error("InvalidParameterError",
                    nb::make_tuple(std::string("remaining must be a time in seconds (inf: no "
                                               "deadline), got nan")));
    }
}

wbc_kernel::Stage stage_copy(const Eigen::Ref<const MatR>& H, const Eigen::Ref<const Vec>& g,
                             const Eigen::Ref<const MatR>& C, const Eigen::Ref<const Vec>& lo,
                             const Eigen::Ref<const Vec>& hi) {
    return wbc_kernel::Stage{wbc_kernel::MatS(H), wbc_kernel::MatS(C), Vec(g), Vec(lo), Vec(hi)};
}

nb::object side_array(const std::vector<std::int8_t>& side) {
    auto* p = new std::vector<std::int8_t>(side);
    nb::capsule owner(p, [](void* ptr) noexcept {
        delete static_cast<std::vector<std::int8_t>*>(ptr);
    });
    const size_t shape[1] = {p->size()};
    return nb::cast(nb::ndarray<nb::numpy, std::int8_t, nb::ndim<1>>(p->data(), 1, shape, owner));
}

nb::object point_tuple(const wbc_kernel::StagePoint& p) {
    const wbc_kernel::KKTResiduals& r = p.cert;
    return nb::make_tuple(p.y, p.z, side_array(p.side),
                          nb::make_tuple(r.primal, r.stationarity, r.dual, r.complementarity,
                                         r.active, r.gap),
                          p.corrections);
}

// The entries of an active-set mask (one per row of C: +1 upper, -1 lower, 0 free), checked.
std::vector<std::int8_t> side_entries(const Mask& side, Eigen::Index rows) {
    check_shape("side", static_cast<Eigen::Index>(side.shape(0)), 1, rows, 1, false);
    std::vector<std::int8_t> sd(side.data(), side.data() + side.shape(0));
    for (size_t i = 0; i < sd.size(); ++i) {
        if (sd[i] < -1 || sd[i] > 1) {
            raise_error("InvalidParameterError",
                        nb::make_tuple("side must hold -1 (lower), 0 (free) or +1 (upper), got " +
                                       std::to_string(int(sd[i])) + " at row " +
                                       std::to_string(i)));
        }
    }
    return sd;
}

// The checked stage of a corrections call from a point (y, z) or a start set: its copy and the
// start set's entries (empty without one).
std::pair<wbc_kernel::Stage, std::vector<std::int8_t>> correction_call(
    const Eigen::Ref<const MatR>& H, const Eigen::Ref<const Vec>& g,
    const Eigen::Ref<const MatR>& C, const Eigen::Ref<const Vec>& lo,
    const Eigen::Ref<const Vec>& hi, const Eigen::Ref<const Vec>& y, const std::optional<Vec>& z,
    int max_corrections, double remaining, const std::optional<Mask>& start) {
    check_stage(H, g, C, lo, hi, y);
    if (z) check_shape("z", z->size(), 1, C.rows(), 1, false);
    check_correction_args(max_corrections, remaining);
    std::vector<std::int8_t> sd;
    if (start) sd = side_entries(*start, C.rows());
    return {stage_copy(H, g, C, lo, hi), std::move(sd)};
}

nb::object qp_correct_active_set(const Eigen::Ref<const MatR>& H, const Eigen::Ref<const Vec>& g,
                                 const Eigen::Ref<const MatR>& C, const Eigen::Ref<const Vec>& lo,
                                 const Eigen::Ref<const Vec>& hi, const Eigen::Ref<const Vec>& y,
                                 const std::optional<Vec>& z, int max_corrections,
                                 double remaining, bool tighten, const std::optional<Mask>& start,
                                 bool feasible) {
    const auto [s, sd] = correction_call(H, g, C, lo, hi, y, z, max_corrections, remaining, start);
    const wbc_kernel::Deadline deadline(remaining);
    wbc_kernel::StagePoint p;
    const Vec y0 = y;
    Vec visited;
    if (!wbc_kernel::guessed_set_corrections(stage_workspace(), s, y0, z ? &*z : nullptr,
                                             max_corrections, deadline, p,
                                             start ? &sd : nullptr, &visited)) {
        if (!feasible) return nb::none();
        return nb::make_tuple(nb::none(), visited.size() ? nb::cast(visited) : nb::none());
    }
    if (tighten) wbc_kernel::tighten(stage_workspace(), s, p, deadline);
    if (!feasible) return point_tuple(p);
    return nb::make_tuple(point_tuple(p), nb::none());
}

nb::object qp_certified_optimum(const Eigen::Ref<const MatR>& H, const Eigen::Ref<const Vec>& g,
                                const Eigen::Ref<const MatR>& C, const Eigen::Ref<const Vec>& lo,
                                const Eigen::Ref<const Vec>& hi, const Eigen::Ref<const Vec>& y,
                                const std::optional<Vec>& z, int max_corrections,
                                double remaining, const std::optional<Mask>& start,
                                bool fallbacks) {
    const auto [s, sd] = correction_call(H, g, C, lo, hi, y, z, max_corrections, remaining, start);
    wbc_kernel::StagePoint p;
    if (!wbc_kernel::certified_optimum(stage_workspace(), s, Vec(y), z ? &*z : nullptr,
                                       max_corrections, wbc_kernel::Deadline(remaining),
                                       start ? &sd : nullptr, p, fallbacks)) {
        return nb::none();
    }
    return point_tuple(p);
}

nb::object qp_stage_first(const Eigen::Ref<const MatR>& H, const Eigen::Ref<const Vec>& g,
                          const Eigen::Ref<const MatR>& CZ, const Eigen::Ref<const Vec>& cx,
                          const Eigen::Ref<const Vec>& ln, const Eigen::Ref<const Vec>& un,
                          bool feasible, const std::optional<Mask>& frozen,
                          const std::optional<Vec>& y0, const std::optional<Vec>& free,
                          const std::optional<Mask>& start, bool kkt_first, double remaining) {
    const Eigen::Index n = H.rows(), m = CZ.rows();
    check_shape("H", H.rows(), H.cols(), n, n, true);
    check_shape("g", g.size(), 1, n, 1, false);
    check_shape("CZ", CZ.rows(), CZ.cols(), m, n, true);
    check_shape("cx", cx.size(), 1, m, 1, false);
    check_shape("ln", ln.size(), 1, m, 1, false);
    check_shape("un", un.size(), 1, m, 1, false);
    if (y0) check_shape("y0", y0->size(), 1, n, 1, false);
    if (free) check_shape("free", free->size(), 1, n, 1, false);
    check_finite("H", H);
    check_finite("g", g);
    check_finite("CZ", CZ);
    check_finite("cx", cx);
    if (y0) check_finite("y0", *y0);
    check_not_nan("ln", ln);
    check_not_nan("un", un);
    check_correction_args(0, remaining);
    wbc_kernel::StageStart in;
    in.H = H;
    in.g = g;
    in.CZ = CZ;
    in.cx = cx;
    in.ln = ln;
    in.un = un;
    in.feasible = feasible;
    if (frozen) {
        const std::vector<std::int8_t> fz = side_entries(*frozen, m);
        in.frozen.assign(fz.begin(), fz.end());
    }
    in.y0 = y0;
    in.free = free;
    if (start) in.start = side_entries(*start, m);
    in.kkt_first = kkt_first;
    wbc_kernel::StageFirst out;
    wbc_kernel::stage_first_paths(stage_workspace(), in, wbc_kernel::Deadline(remaining), out);
    const bool reduced = out.R.has_value();
    const bool done = out.path == wbc_kernel::FirstPath::unconstrained ||
                      out.path == wbc_kernel::FirstPath::kkt_first;
    const auto opt = [](std::optional<Vec>& v) -> nb::object {
        return v ? to_numpy(std::move(*v)) : nb::none();
    };
    return nb::make_tuple(
        static_cast<int>(out.path), to_numpy(std::move(out.lo)), to_numpy(std::move(out.hi)),
        to_numpy(std::move(out.CZ)), reduced ? to_numpy(std::move(*out.R)) : nb::none(),
        reduced ? to_numpy(std::move(out.H)) : nb::none(),
        reduced ? to_numpy(std::move(out.g)) : nb::none(), reduced ? opt(out.y0) : nb::none(),
        reduced ? opt(out.free) : nb::none(), done ? point_tuple(out.point) : nb::none(),
        done ? side_array(out.strict) : nb::none());
}

nb::tuple qp_level_stage(const Eigen::Ref<const MatR>& B, const Eigen::Ref<const Vec>& e,
                         double tol) {
    check_shape("e", e.size(), 1, B.rows(), 1, false);
    check_finite("B", B);
    check_finite("e", e);
    if (!(tol >= 0.0) || !std::isfinite(tol)) {
        raise_error("InvalidParameterError",
                    nb::make_tuple("tol must be a finite threshold >= 0, got " +
                                   std::to_string(tol)));
    }
    wbc_kernel::LevelStage out;
    wbc_kernel::level_stage(wbc_kernel::Mat(B), e, tol, out);
    const bool seen = out.rank > 0;
    return nb::make_tuple(out.rank, to_numpy(std::move(out.N)),
                          seen ? to_numpy(std::move(out.free)) : nb::none(),
                          seen ? to_numpy(std::move(out.H)) : nb::none(),
                          seen ? to_numpy(std::move(out.g)) : nb::none());
}

nb::tuple qp_null_space(const Eigen::Ref<const MatR>& B, double tol) {
    check_finite("B", B);
    if (!(tol >= 0.0) || !std::isfinite(tol)) {
        raise_error("InvalidParameterError",
                    nb::make_tuple("tol must be a finite threshold >= 0, got " +
                                   std::to_string(tol)));
    }
    wbc_kernel::NullSpace out = wbc_kernel::null_space_of(wbc_kernel::Mat(B), tol);
    return nb::make_tuple(out.rank, to_numpy(std::move(out.N)), out.lead);
}

nb::tuple qp_pin_search(const Eigen::Ref<const MatR>& CZ, const Eigen::Ref<const Vec>& cx,
                        const Eigen::Ref<const Vec>& ln, const Eigen::Ref<const Vec>& un,
                        const std::optional<Mask>& frozen, const std::optional<Vec>& trial) {
    const Eigen::Index m = CZ.rows(), p = CZ.cols();
    check_shape("cx", cx.size(), 1, m, 1, false);
    check_shape("ln", ln.size(), 1, m, 1, false);
    check_shape("un", un.size(), 1, m, 1, false);
    if (trial) check_shape("trial", trial->size(), 1, p, 1, false);
    check_finite("CZ", CZ);
    check_finite("cx", cx);
    if (trial) check_finite("trial", *trial);
    check_not_nan("ln", ln);
    check_not_nan("un", un);
    std::vector<bool> fz;
    if (frozen) {
        const std::vector<std::int8_t> f = side_entries(*frozen, m);
        fz.assign(f.begin(), f.end());
    }
    wbc_kernel::PinSearch out =
        wbc_kernel::pin_search(wbc_kernel::MatS(CZ), cx, ln, un, fz, trial);
    return nb::make_tuple(out.rows.empty() ? nb::none() : side_array(out.rows),
                          out.witness ? to_numpy(std::move(*out.witness)) : nb::none());
}

nb::object qp_base_rows(const Eigen::Ref<const MatR>& Mb, const Eigen::Ref<const MatR>& Jc,
                        const Eigen::Ref<const Vec>& hb) {
    const Eigen::Index nu = Mb.rows(), nv = Mb.cols();
    if (nu > nv || nu == 0) {
        raise_error("InvalidParameterError",
                    nb::make_tuple("M_b must have 0 < rows <= columns, got " +
                                   std::to_string(nu) + " x " + std::to_string(nv)));
    }
    check_shape("Jc", Jc.rows(), Jc.cols(), Jc.rows(), nv, true);
    check_shape("h_b", hb.size(), 1, nu, 1, false);
    check_finite("M_b", Mb);
    check_finite("Jc", Jc);
    check_finite("h_b", hb);
    wbc_kernel::Vec x0;
    wbc_kernel::Mat Z;
    if (!wbc_kernel::base_rows(Mb, Jc, hb, x0, Z)) return nb::none();
    return nb::make_tuple(to_numpy(std::move(x0)), to_numpy(std::move(Z)));
}

nb::object qp_tighten(const Eigen::Ref<const MatR>& H, const Eigen::Ref<const Vec>& g,
                      const Eigen::Ref<const MatR>& C, const Eigen::Ref<const Vec>& lo,
                      const Eigen::Ref<const Vec>& hi, const Eigen::Ref<const Vec>& y,
                      const Eigen::Ref<const Vec>& z, const Mask& side, int corrections,
                      double remaining) {
    check_stage(H, g, C, lo, hi, y);
    check_shape("z", z.size(), 1, C.rows(), 1, false);
    check_finite("z", z);
    check_correction_args(corrections, remaining);
    std::vector<std::int8_t> sd = side_entries(side, C.rows());
    const wbc_kernel::Stage s = stage_copy(H, g, C, lo, hi);
    wbc_kernel::StagePoint p{Vec(y), Vec(z), std::move(sd), {}, corrections};
    if (!wbc_kernel::tighten(stage_workspace(), s, p, wbc_kernel::Deadline(remaining))) {
        return nb::none();
    }
    return point_tuple(p);
}

nb::object qp_resolve_degenerate_vertex(const Eigen::Ref<const MatR>& H,
                                        const Eigen::Ref<const Vec>& g,
                                        const Eigen::Ref<const MatR>& C,
                                        const Eigen::Ref<const Vec>& lo,
                                        const Eigen::Ref<const Vec>& hi,
                                        const Eigen::Ref<const Vec>& y, double remaining) {
    check_stage(H, g, C, lo, hi, y);
    check_correction_args(0, remaining);
    const wbc_kernel::Stage s = stage_copy(H, g, C, lo, hi);
    wbc_kernel::StagePoint p;
    if (!wbc_kernel::resolve_degenerate_vertex(stage_workspace(), s, Vec(y),
                                               wbc_kernel::Deadline(remaining), p)) {
        return nb::none();
    }
    return point_tuple(p);
}

nb::object qp_primal_active_set(const Eigen::Ref<const MatR>& H, const Eigen::Ref<const Vec>& g,
                                const Eigen::Ref<const MatR>& C, const Eigen::Ref<const Vec>& lo,
                                const Eigen::Ref<const Vec>& hi, const Eigen::Ref<const Vec>& y,
                                int max_steps, double remaining) {
    check_stage(H, g, C, lo, hi, y);
    if (max_steps < 0) {
        raise_error("InvalidParameterError",
                    nb::make_tuple("max_steps must be >= 0, got " + std::to_string(max_steps)));
    }
    check_correction_args(0, remaining);
    const wbc_kernel::Stage s = stage_copy(H, g, C, lo, hi);
    wbc_kernel::StagePoint p;
    if (!wbc_kernel::primal_active_set(stage_workspace(), s, Vec(y), max_steps,
                                       wbc_kernel::Deadline(remaining), p)) {
        return nb::none();
    }
    return point_tuple(p);
}

nb::object nnls_solve(const Eigen::Ref<const MatR>& A, const Eigen::Ref<const Vec>& b,
                      int maxiter) {
    check_shape("b", b.size(), 1, A.rows(), 1, false);
    check_finite("A", A);
    check_finite("b", b);
    if (maxiter < 1) {
        raise_error("InvalidParameterError",
                    nb::make_tuple("maxiter must be >= 1, got " + std::to_string(maxiter)));
    }
    Vec x;
    if (!wbc_kernel::nnls(wbc_kernel::MatS(A), Vec(b), maxiter, x)) return nb::none();
    return nb::cast(x);
}


// ---------------------------------------------------------------- the standard tasks' rows
using wbc_bindings::AnyArray;
using wbc_bindings::IndexArray;

// The kernel and the arrays it reads every tick (kept alive while it is).
struct StandardRowsPy {
    wbc_kernel::StandardRows rows;
    std::vector<AnyArray> keep;
    Eigen::Index m = 0;  // rows needed: the end of the last task's rows
    wbc_kernel::TickTerms terms;        // set_terms: the robot's registered views
    std::vector<AnyArray> term_arrays;  // (kept alive)
    bool have_terms = false;
    StandardRowsPy(Eigen::Index nv, Eigen::Index nq) : rows(nv, nq) {}
};

StandardRowsPy* make_standard_rows(long nv, long nq) {
    if (nv < 1 || nq < nv) {
        raise_error("InvalidParameterError",
                    nb::make_tuple("need nv >= 1 and nq >= nv, got nv = " + std::to_string(nv) +
                                   ", nq = " + std::to_string(nq)));
    }
    return new StandardRowsPy(nv, nq);
}

using wbc_bindings::as_view;
using wbc_bindings::index_list;

int add_task(StandardRowsPy& self, wbc_kernel::StandardTask task, long row,
             const IndexArray& kept, const AnyArray& params, long nq) {
    if (row < 0) {
        raise_error("InvalidParameterError",
                    nb::make_tuple("row must be >= 0, got " + std::to_string(row)));
    }
    task.row = row;
    task.kept = index_list("kept", kept, task.n, true);
    const long want = static_cast<long>(wbc_kernel::params_size(task.kind, task.n, nq));
    if (params.ndim() != 1 || static_cast<long>(params.shape(0)) != want || params.stride(0) != 1) {
        nb::list got;
        for (size_t i = 0; i < params.ndim(); ++i) got.append(params.shape(i));
        raise_error("ShapeError", nb::make_tuple("params (contiguous)", nb::make_tuple(want),
                                                 nb::tuple(got)));
    }
    task.params = params.data();
    self.keep.push_back(params);
    self.m = std::max<Eigen::Index>(self.m, task.row + task.dim());
    self.rows.add(std::move(task));
    return static_cast<int>(self.rows.tasks().size()) - 1;
}

int standard_add_pose(StandardRowsPy& self, long row, int n, const IndexArray& kept,
                      const IndexArray& cols, const AnyArray& t, const AnyArray& R,
                      const AnyArray& params) {
    if (n != 3 && n != 6) {
        raise_error("InvalidParameterError",
                    nb::make_tuple("a pose task has n = 3 or 6 rows, got " + std::to_string(n)));
    }
    wbc_kernel::StandardTask task;
    task.kind = wbc_kernel::Kind::pose;
    task.n = n;
    task.cols = index_list("cols", cols, static_cast<long>(self.rows.nv()), true);
    task.t = as_view("frame translation", t, 3, 0);
    task.R = as_view("frame rotation", R, 3, 3);
    self.keep.push_back(t);
    self.keep.push_back(R);
    return add_task(self, std::move(task), row, kept, params, static_cast<long>(self.rows.nq()));
}

int standard_add_com(StandardRowsPy& self, long row, const IndexArray& kept,
                     const AnyArray& params) {
    wbc_kernel::StandardTask task;
    task.kind = wbc_kernel::Kind::com;
    task.n = 3;
    return add_task(self, std::move(task), row, kept, params, static_cast<long>(self.rows.nq()));
}

int standard_add_posture(StandardRowsPy& self, long row, int n, const IndexArray& kept,
                         long q_offset, long v_offset, const AnyArray& params) {
    const long nv = static_cast<long>(self.rows.nv()), nq = static_cast<long>(self.rows.nq());
    if (n < 1 || q_offset < 0 || v_offset < 0 || q_offset + n > nq || v_offset + n > nv) {
        raise_error("InvalidParameterError",
                    nb::make_tuple("posture rows " + std::to_string(n) + " at q offset " +
                                   std::to_string(q_offset) + ", v offset " +
                                   std::to_string(v_offset) + " do not fit nq = " +
                                   std::to_string(nq) + ", nv = " + std::to_string(nv)));
    }
    wbc_kernel::StandardTask task;
    task.kind = wbc_kernel::Kind::posture;
    task.n = n;
    task.q_offset = q_offset;
    task.v_offset = v_offset;
    return add_task(self, std::move(task), row, kept, params, nq);
}

// The robot's per-tick terms registered once: views of arrays the robot updates in place
// (pinocchio's data.J, data.dJ, data.Jcom, data.com[0], data.vcom[0], data.acom[0]).
void standard_set_terms(StandardRowsPy& self, const AnyArray& J, const AnyArray& dJ,
                        const AnyArray& Jcom, const AnyArray& com, const AnyArray& vcom,
                        const AnyArray& acom) {
    const long nv = static_cast<long>(self.rows.nv());
    wbc_kernel::TickTerms in;
    in.J = as_view("J", J, 6, nv);
    in.dJ = as_view("dJ", dJ, 6, nv);
    in.Jcom = as_view("Jcom", Jcom, 3, nv);
    in.com = as_view("com", com, 3, 0);
    in.vcom = as_view("vcom", vcom, 3, 0);
    in.acom = as_view("acom", acom, 3, 0);
    self.terms = in;
    self.term_arrays = {J, dJ, Jcom, com, vcom, acom};
    self.have_terms = true;
}

using OutRows = nb::ndarray<double, nb::ndim<2>, nb::c_contig, nb::device::cpu>;
using OutRhs = nb::ndarray<double, nb::ndim<1>, nb::c_contig, nb::device::cpu>;

// The rows' outputs: A at least (registered rows × nv), b as many rows as A; else ShapeError.
void check_outputs(const StandardRowsPy& self, const OutRows& A, const OutRhs& b, long nv) {
    const long m = static_cast<long>(A.shape(0));
    if (m < static_cast<long>(self.m) || static_cast<long>(A.shape(1)) != nv) {
        raise_error("ShapeError", nb::make_tuple("A", nb::make_tuple(static_cast<long>(self.m), nv),
                                                 nb::make_tuple(m, static_cast<long>(A.shape(1)))));
    }
    if (static_cast<long>(b.shape(0)) != m) {
        raise_error("ShapeError", nb::make_tuple("b", nb::make_tuple(m),
                                                 nb::make_tuple(static_cast<long>(b.shape(0)))));
    }
}

std::vector<int> standard_write_tick(
    const StandardRowsPy& self, nb::ndarray<double, nb::ndim<2>, nb::c_contig, nb::device::cpu> A,
    nb::ndarray<double, nb::ndim<1>, nb::c_contig, nb::device::cpu> b, const AnyArray& q,
    const AnyArray& v) {
    if (!self.have_terms) {
        raise_error("InvalidParameterError",
                    nb::make_tuple(std::string("register the robot's terms (set_terms) first")));
    }
    const long nv = static_cast<long>(self.rows.nv()), nq = static_cast<long>(self.rows.nq());
    check_outputs(self, A, b, nv);
    wbc_kernel::TickTerms in = self.terms;
    in.q = as_view("q", q, nq, 0);
    in.v = as_view("v", v, nv, 0);
    return self.rows.write(in, A.data(), b.data());
}

std::vector<int> standard_write(const StandardRowsPy& self, nb::ndarray<double, nb::ndim<2>, nb::c_contig, nb::device::cpu> A,
                                nb::ndarray<double, nb::ndim<1>, nb::c_contig, nb::device::cpu> b,
                                const AnyArray& J, const AnyArray& dJ, const AnyArray& Jcom,
                                const AnyArray& com, const AnyArray& vcom, const AnyArray& acom,
                                const AnyArray& q, const AnyArray& v) {
    const long nv = static_cast<long>(self.rows.nv()), nq = static_cast<long>(self.rows.nq());
    check_outputs(self, A, b, nv);
    wbc_kernel::TickTerms in;
    in.J = as_view("J", J, 6, nv);
    in.dJ = as_view("dJ", dJ, 6, nv);
    in.Jcom = as_view("Jcom", Jcom, 3, nv);
    in.com = as_view("com", com, 3, 0);
    in.vcom = as_view("vcom", vcom, 3, 0);
    in.acom = as_view("acom", acom, 3, 0);
    in.q = as_view("q", q, nq, 0);
    in.v = as_view("v", v, nv, 0);
    return self.rows.write(in, A.data(), b.data());
}

}  // namespace

NB_MODULE(_kernel, m) {
    m.doc() = "Compiled closed form of Gauss's principle with strict priorities (Eigen).";
    m.attr("DIAGNOSTIC_COLUMNS") =
        nb::make_tuple("rows", "rank", "sigma_min", "sigma_min_all", "truncated",
                       "residual_norm", "null_space_dim");
    m.attr("ISA") = WBC_KERNEL_ISA_NAME;
    m.attr("EIGEN_VERSION") = std::to_string(EIGEN_WORLD_VERSION) + "." +
                              std::to_string(EIGEN_MAJOR_VERSION) + "." +
                              std::to_string(EIGEN_MINOR_VERSION);
    m.def("pd_rows", &pd_rows, "A"_a.noconvert(), "b"_a.noconvert(), "J"_a, "drift"_a,
          "velocity"_a, "error"_a, "kp"_a, "kd"_a, "v_d"_a, "a_d"_a, "kept"_a,
          "Write one task's masked PD rows in place: A = J[kept], b = (a_d + kd (v_d - v) + "
          "kp e - drift)[kept] (empty v_d / a_d for zero, empty kept for every row). Returns "
          "False, writing nothing, when a shape does not fit.");
    m.def("pose_rows", &pose_rows, "A"_a.noconvert(), "b"_a.noconvert(), "J"_a, "drift"_a,
          "velocity"_a, "R"_a, "p"_a, "R_ref"_a, "p_ref"_a, "kp"_a, "kd"_a, "v_d"_a, "a_d"_a,
          "kept"_a, "n"_a,
          "Write a pose task's masked PD rows in place from its first n (3 or 6) rows, with the "
          "error e = [p_ref - p; Log(R_ref R^T)]. Returns False, writing nothing, when a shape "
          "does not fit or the rotation error is within 18 degrees of pi.");
    m.def("pose_rows_frame", &pose_rows_frame, "A"_a.noconvert(), "b"_a.noconvert(), "J"_a,
          "drift"_a, "velocity"_a, "H"_a, "H_ref"_a, "kp"_a, "kd"_a, "v_d"_a, "a_d"_a, "kept"_a,
          "n"_a,
          "pose_rows with R, p from the frame's placement H and R_ref, p_ref from the reference "
          "H_ref (4x4 homogeneous, world). Returns False, writing nothing, as pose_rows does or "
          "when H or H_ref is not 4x4.");
    m.def("log3", &log3, "R"_a,
          "Log of a rotation matrix (3,), rad; NaN when its angle is within 18 degrees of pi.");
    m.def("is_rigid_transform", &wbc_kernel::is_rigid_transform, "H"_a.noconvert(), "tol"_a,
          "Whether the 4x4 H holds a rotation (orthonormal columns, determinant 1, within tol) "
          "and a finite translation; False for a NaN in them.");
    m.def("bound_excess", &wbc_kernel::bound_excess, "x"_a.noconvert(), "lo"_a.noconvert(),
          "hi"_a.noconvert(),
          "Largest excess max(x - hi, lo - x) of x over the bounds (<= 0 within them, -inf for "
          "an empty x), NaN when an entry of x is not finite or a size differs.");
    m.def("all_finite", &all_finite, "arrays"_a,
          "Whether every entry of every array (float64, C-contiguous) is finite.");
    m.def("state_quaternion_norm", &wbc_kernel::state_quaternion_norm, "q"_a.noconvert(),
          "v"_a.noconvert(), "max_speed"_a, "max_coordinate"_a,
          "Norm of q[3:7] when q and v are finite and within the bounds, NaN otherwise.");
    bind_ects(m);
    m.def("qp_kkt_point", &qp_kkt_point, "H"_a, "g"_a, "C"_a, "lo"_a, "hi"_a, "side"_a, "y"_a,
          "rcond"_a = wbc_kernel::kKktRcond,
          "Exact KKT point of the stage min 1/2 y'Hy + g'y, lo <= C y <= hi with the rows "
          "side = +1 held at hi and -1 at lo (int8), nearest y (null-space method, minimum-norm "
          "solves; rcond: relative rank threshold of the held rows). Returns (y', z), z zero "
          "off the held rows.");
    m.def("qp_certificate", &qp_certificate, "H"_a, "g"_a, "C"_a, "lo"_a, "hi"_a, "y"_a, "z"_a,
          "KKT residuals of (y, z) for the stage: (primal, stationarity, dual, "
          "complementarity, active rows, face gap), each relative to the data's scale.");
    m.def("held_rows_closed_form", &held_rows_closed_form, "M"_a, "h"_a, "Jc"_a, "A"_a, "b"_a,
          "rows"_a, "C_held"_a, "b_held"_a, "rcond"_a, "damping"_a, "nu"_a,
          "Closed form of the levels (stacked rows A, b with rows[k] rows per level, scaled by "
          "sqrt(weight)) with the rows C_held x = b_held (x = (qdd, f)) held on top of the base "
          "rows. Returns (qdd, f, top residual).");
    m.def("qp_correct_active_set", &qp_correct_active_set, "H"_a, "g"_a, "C"_a, "lo"_a, "hi"_a,
          "y"_a, "z"_a.none(), "max_corrections"_a, "remaining"_a, "tighten"_a,
          "start"_a.none() = nb::none(), "feasible"_a = false,
          "Active-set corrections of the stage from the point y and multipliers z (or None): "
          "the guessed set (or the set `start`, int8 per row: +1 upper, -1 lower, 0 free) "
          "solved exactly and corrected until its KKT certificate passes, then "
          "(tighten) tightened to the exact optimum; no correction starts after `remaining` "
          "seconds (inf: none). Returns (y, z, side int8, (primal, stationarity, dual, "
          "complementarity, active rows, face gap), corrections), or None when no set "
          "certifies. With `feasible`: (that tuple or None, and on failure the feasible point "
          "of least objective the corrections solved, or None).");
    m.def("qp_certified_optimum", &qp_certified_optimum, "H"_a, "g"_a, "C"_a, "lo"_a, "hi"_a,
          "y"_a, "z"_a.none(), "max_corrections"_a, "remaining"_a,
          "start"_a.none() = nb::none(), "fallbacks"_a = true,
          "The stage's exact optimum reached from (y, z) (or from the set `start` as in "
          "qp_correct_active_set): the guessed-set corrections, or when they fail (and "
          "`fallbacks`) the degenerate-vertex resolution, the primal active-set steps (from a "
          "feasible point) and the point as given; then the tightening and the descent along "
          "the flat directions of its face; no step starts after `remaining` seconds (inf: none). "
          "Returns the point as qp_correct_active_set does, or None.");
    m.def("qp_stage_first", &qp_stage_first, "H"_a, "g"_a, "CZ"_a, "cx"_a, "ln"_a, "un"_a,
          "feasible"_a, "frozen"_a.none(), "y0"_a.none(), "free"_a.none(), "start"_a.none(),
          "kkt_first"_a, "remaining"_a,
          "The first paths of a cascade stage (H, g in y; rows CZ, their values cx at the start "
          "point and their bounds ln, un in x): the stage's bounds and constant rows (frozen: "
          "int8 per row), its unconstrained optimum (`free`, or H's minimum-norm one) when it "
          "meets every row, the directions it sees, the previous set `start` corrected until "
          "certified from y0 (kkt_first); no path after the first starts after `remaining` "
          "seconds. Returns (path: 0 unconstrained, 1 kkt_first, 2 skipped, 3 open; lo, hi, "
          "CZ, and when reduced R, H, g, y0, free; the point as qp_correct_active_set returns "
          "it and the strictly active rows int8, or None).");
    m.def("qp_level_stage", &qp_level_stage, "B"_a, "e"_a, "tol"_a,
          "The stage data of a priority level with rows B (m x p, in the stage's basis) and "
          "residual e: (rank at the absolute pivot threshold tol, null-space basis N, the "
          "level's minimum-norm optimum, H = Bt^T Bt / lead^2 and g = -Bt^T e / lead^2 with Bt "
          "= B without its part along N and lead its largest row norm); the last three None at "
          "rank 0.");
    m.def("qp_null_space", &qp_null_space, "B"_a, "tol"_a,
          "Rank of B (m x p) at the absolute pivot threshold tol, an orthonormal basis N (p x "
          "(p - rank)) of its null space and its leading pivot |R_00| (0 for an empty B), from "
          "the pivoted QR of B^T.");
    m.def("qp_pin_search", &qp_pin_search, "CZ"_a, "cx"_a, "ln"_a, "un"_a, "frozen"_a.none(),
          "trial"_a.none(),
          "The rows of CZ tight at the start point (values cx, bounds ln, un; frozen rows, int8, "
          "left out) that a nearly vanishing convex combination of their signed unit normals "
          "pins, and the direction that showed the tight rows apart (`trial` tried first). "
          "Returns (rows int8 or None when none is pinned, witness or None).");
    m.def("qp_base_rows", &qp_base_rows, "Mb"_a, "Jc"_a, "hb"_a,
          "The base rows E x = -h_b of the dynamics, E = [M_b, -(J_c^T)_b]: (x0, Z), the "
          "minimum-norm solution and an orthonormal basis of the null space from the "
          "Householder QR of E^T, or None when E is row-rank deficient.");
    m.def("qp_resolve_degenerate_vertex", &qp_resolve_degenerate_vertex, "H"_a, "g"_a, "C"_a,
          "lo"_a, "hi"_a, "y"_a, "remaining"_a,
          "The certified point of the rows near their bound at y (a degenerate vertex), held on "
          "their well-conditioned span, then on well-conditioned subsets of them (fewer rows "
          "first, then the smallest indices); no subset starts after `remaining` seconds (inf: "
          "none). Returns the point as qp_correct_active_set does, or None.");
    m.def("qp_primal_active_set", &qp_primal_active_set, "H"_a, "g"_a, "C"_a, "lo"_a, "hi"_a,
          "y"_a, "max_steps"_a, "remaining"_a,
          "Primal active-set steps (ratio test) from the feasible point y until the KKT "
          "certificate passes, at most max_steps; no step starts after `remaining` seconds "
          "(inf: none). Returns the point as qp_correct_active_set does, or None.");
    m.def("nnls", &nnls_solve, "A"_a, "b"_a, "maxiter"_a,
          "Non-negative least squares x >= 0 minimizing |A x - b| (Lawson-Hanson, the decisions "
          "of scipy.optimize.nnls). Returns x, or None after maxiter inner iterations.");
    m.def("qp_tighten", &qp_tighten, "H"_a, "g"_a, "C"_a, "lo"_a, "hi"_a, "y"_a, "z"_a,
          "side"_a, "corrections"_a, "remaining"_a,
          "Tighten a certified point (y, z) on the set side (int8) to the stage's exact "
          "optimum. Returns the point as qp_correct_active_set does, or None when no change "
          "is due or the tightened point is not accepted.");
    nb::class_<wbc_kernel::CollisionKernel>(m, "CollisionKernel")
        .def(nb::new_(&make_collision_kernel), "ends"_a, "body_joint"_a, "pair_a"_a,
             "pair_b"_a, "radius_sum"_a, "masks"_a, "n_joints"_a,
             "Capsule and sphere bodies (segment ends n_bodies x 6 in the parent joint's frame, "
             "m), the row of each body's joint in the placements, the pairs, r1 + r2 per pair "
             "and the bodies' joint-support masks (n_bodies x nv).")
        .def_prop_ro("n_pairs", &wbc_kernel::CollisionKernel::n_pairs, "Number of pairs.")
        .def_prop_ro(
            "seconds",
            [](const wbc_kernel::CollisionKernel& k) {
                return nb::make_tuple(k.times().distances, k.times().rows);
            },
            "Wall time of the last rows call (s): (the bodies' placements and every pair's "
            "distance, rate and engagement test; the rows of the engaged pairs).")
        .def("rows", &collision_rows, "placements"_a, "J"_a, "dJ"_a, "v"_a, "margin"_a,
             "influence"_a, "kp"_a, "kd"_a, "deceleration"_a, "keep"_a.noconvert(),
             "Jd"_a.noconvert(), "values"_a.noconvert(),
             "One tick: every pair's distance, rate and damper bound from the joint placements "
             "(n_joints x 12: each joint's rotation, column-major, then its position; any "
             "strides), the world joint Jacobian J and its time variation dJ (6 x nv) and v; "
             "writes the engaged pairs' indices, J_d rows and (d, rate, lower, drift) at the "
             "top of keep, Jd and values. Returns the number of rows.");
    nb::class_<StandardRowsPy>(m, "StandardRows")
        .def(nb::new_(&make_standard_rows), "nv"_a, "nq"_a,
             "The rows of registered standard tasks for a robot of nv velocities and nq "
             "coordinates.")
        .def_prop_ro("rows", [](const StandardRowsPy& s) { return static_cast<long>(s.m); },
                     "Rows the registered tasks need (the end of the last one's rows).")
        .def_prop_ro("tasks", [](const StandardRowsPy& s) { return s.rows.tasks().size(); },
                     "Number of registered tasks.")
        .def("add_pose", &standard_add_pose, "row"_a, "n"_a, "kept"_a, "cols"_a,
             "t"_a.noconvert(), "R"_a.noconvert(), "params"_a.noconvert(),
             "Register a pose task: its first row, n (6, or 3 for the position), its kept rows, "
             "the velocity columns of the frame's supporting joints, views of the frame's world "
             "translation (3) and rotation (3x3), and its parameter block (float64 arrays read "
             "in place every tick, never copied): kp, kd, v_d, a_d (n each), then the "
             "reference's 4x4 homogeneous matrix (row-major). Returns its index.")
        .def("add_com", &standard_add_com, "row"_a, "kept"_a, "params"_a.noconvert(),
             "Register a CoM task: first row, kept rows, block (kp, kd, v_d, a_d: 3 each; "
             "c_ref (3)). Returns its index.")
        .def("add_posture", &standard_add_posture, "row"_a, "n"_a, "kept"_a, "q_offset"_a,
             "v_offset"_a, "params"_a.noconvert(),
             "Register a posture task of n one-dof joints starting at q[q_offset] and "
             "v[v_offset]: first row, kept rows, block (kp, kd, v_d, a_d: n each; q_ref (nq)). "
             "Returns its index.")
        .def("set_terms", &standard_set_terms, "J"_a.noconvert(), "dJ"_a.noconvert(),
             "Jcom"_a.noconvert(), "com"_a.noconvert(), "vcom"_a.noconvert(),
             "acom"_a.noconvert(),
             "Register the robot's per-tick terms once: views (float64, any strides) of the "
             "arrays it updates in place, read at every write_tick: the world joint Jacobian J "
             "and its time variation dJ (6 x nv), the CoM Jacobian (3 x nv), the CoM, its "
             "velocity and its drift (3).")
        .def("write_tick", &standard_write_tick, "A"_a.noconvert(), "b"_a.noconvert(), "q"_a,
             "v"_a,
             "write() with the terms registered by set_terms: only the rows, q and v cross.")
        .def("write", &standard_write, "A"_a.noconvert(), "b"_a.noconvert(), "J"_a, "dJ"_a,
             "Jcom"_a, "com"_a, "vcom"_a, "acom"_a, "q"_a, "v"_a,
             "Write every registered task's rows into A (m x nv, C order) and b (m) from the "
             "world joint Jacobian J and its time variation dJ (6 x nv), the CoM terms, q and v. "
             "Returns the indices of the tasks not written (a rotation error within 18 degrees "
             "of pi).");
    nb::class_<wbc_kernel::GaussKernel>(m, "GaussKernel")
        .def(nb::init<>())
        .def_prop_ro("ticks", &wbc_kernel::GaussKernel::ticks,
                     "Number of solves this kernel has run.")
        .def("solve_levels", &solve_levels, "M"_a, "h"_a, "As"_a, "bs"_a, "sqrt_weights"_a,
             "contact_rows"_a, "rcond"_a, "damping"_a, "use_svd"_a, "exact_sigma"_a,
             "try_stack"_a, "n_unactuated"_a = 6,
             "Solve one tick from unweighted rows per level, sqrt(weight) per row and the "
             "indices of the contact rows. Returns (the tuple of solve, the unweighted "
             "residuals A qdd - b of every row).")
        .def("solve", &solve, "M"_a, "h"_a, "A"_a, "b"_a, "rows"_a, "Jc"_a, "rcond"_a,
             "damping"_a, "use_svd"_a, "exact_sigma"_a, "try_stack"_a, "n_unactuated"_a = 6,
             "Solve one tick. Returns (qdd, u, tau, f, diagnostics, gauss_cost, "
             "split_residual, dynamics_residual, base_constraint_rows, tall_path, "
             "stack_considered, stack_deficient).");
}
