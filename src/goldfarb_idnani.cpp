// wbc._goldfarb_idnani: one capped Goldfarb–Idnani dual active-set solve of a QP stage,
//   minimise ½ yᵀ H y + gᵀ y  subject to  lower ≤ C y ≤ upper,
// by eiquadprog's EiquadprogFast (the solver TSID uses), with H ≻ 0 (the caller regularizes).
//
// A module of its own, built for the compiler's default target: eiquadprog's shared library is
// built that way, and its Eigen objects (the solver's buffers, the solution vector it resizes)
// cross the library boundary, so both sides must agree on Eigen's alignment. The main kernel,
// built for x86-64-v3, aligns to 32 bytes; this module and eiquadprog align to 16.
#include <eiquadprog/eiquadprog-fast.hpp>
#include <nanobind/eigen/dense.h>
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/string.h>

#include <cmath>
#include <string>
#include <vector>

#include "binding_checks.hpp"

namespace nb = nanobind;
using namespace nb::literals;

namespace {

using Eigen::Index;
using Eigen::MatrixXd;
using Eigen::VectorXd;
using wbc_bindings::raise_error;
using MatR = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using Array = nb::ndarray<const double, nb::c_contig, nb::device::cpu>;

Eigen::Map<const MatR> matrix(const char* what, const Array& a, Index rows, Index cols) {
    const bool ok = a.ndim() == 2 && static_cast<Index>(a.shape(0)) == rows &&
                    (cols < 0 || static_cast<Index>(a.shape(1)) == cols);
    if (!ok) {
        nb::list got;
        for (size_t i = 0; i < a.ndim(); ++i) got.append(a.shape(i));
        nb::object want = cols < 0 ? nb::make_tuple(rows, "n") : nb::make_tuple(rows, cols);
        raise_error("ShapeError", nb::make_tuple(what, want, nb::tuple(got)));
    }
    return {a.data(), rows, static_cast<Index>(a.shape(1))};
}

Eigen::Map<const VectorXd> vector(const char* what, const Array& a, Index rows) {
    if (a.ndim() != 1 || static_cast<Index>(a.shape(0)) != rows) {
        nb::list got;
        for (size_t i = 0; i < a.ndim(); ++i) got.append(a.shape(i));
        raise_error("ShapeError", nb::make_tuple(what, nb::make_tuple(rows), nb::tuple(got)));
    }
    return {a.data(), rows};
}

template <class Derived>
void require_finite(const char* what, const Eigen::MatrixBase<Derived>& x) {
    if (x.allFinite()) return;
    nb::list bad;
    for (Index i = 0; i < x.rows(); ++i) {
        for (Index j = 0; j < x.cols(); ++j) {
            if (!std::isfinite(x(i, j))) bad.append(i * x.cols() + j);
        }
    }
    raise_error("NonFiniteError", nb::make_tuple(what, bad));
}

// The stage's rows in eiquadprog's form, CE y + ce0 = 0 and CI y + ci0 ≥ 0: a row whose bounds
// coincide is an equality, each finite bound of the others one inequality (the lower ones
// first). `eq`, `lower` and `upper` say which row of C each of them came from.
struct OneSided {
    std::vector<Index> eq, lower, upper;
    MatrixXd CE, CI;
    VectorXd ce0, ci0;
};

OneSided one_sided(const Eigen::Map<const MatR>& C, const Eigen::Map<const VectorXd>& lo,
                   const Eigen::Map<const VectorXd>& hi) {
    OneSided f;
    for (Index i = 0; i < C.rows(); ++i) {
        if (std::isnan(lo(i)) || std::isnan(hi(i)) || lo(i) > hi(i)) {
            raise_error("InvalidParameterError",
                        nb::make_tuple("row " + std::to_string(i) + ": bounds [" +
                                       std::to_string(lo(i)) + ", " + std::to_string(hi(i)) +
                                       "] are not an interval"));
        }
        if (lo(i) == hi(i)) {
            f.eq.push_back(i);
            continue;
        }
        if (std::isfinite(lo(i))) f.lower.push_back(i);
        if (std::isfinite(hi(i))) f.upper.push_back(i);
    }
    const auto ne = static_cast<Index>(f.eq.size());
    const auto nl = static_cast<Index>(f.lower.size());
    const Index ni = nl + static_cast<Index>(f.upper.size());
    f.CE.resize(ne, C.cols());
    f.CI.resize(ni, C.cols());
    f.ce0.resize(ne);
    f.ci0.resize(ni);
    for (Index j = 0; j < ne; ++j) {
        f.CE.row(j) = C.row(f.eq[j]);
        f.ce0(j) = -lo(f.eq[j]);
    }
    for (Index j = 0; j < nl; ++j) {
        f.CI.row(j) = C.row(f.lower[j]);
        f.ci0(j) = -lo(f.lower[j]);
    }
    for (Index j = nl; j < ni; ++j) {
        f.CI.row(j) = -C.row(f.upper[j - nl]);
        f.ci0(j) = hi(f.upper[j - nl]);
    }
    return f;
}

// One multiplier per row of C from eiquadprog's (u ≥ 0 with H y + g = CEᵀ u_E + CIᵀ u_I on
// its active set): positive at an upper bound, negative at a lower one.
VectorXd row_multipliers(const eiquadprog::solvers::EiquadprogFast& qp, const OneSided& f,
                         Index m) {
    VectorXd z = VectorXd::Zero(m);
    const Eigen::VectorXi& active = qp.getActiveSet();
    const VectorXd& u = qp.getLagrangeMultipliers();
    const auto nl = static_cast<Index>(f.lower.size());
    for (Index k = 0; k < static_cast<Index>(qp.getActiveSetSize()); ++k) {
        const int idx = active(k);
        if (idx < 0) {
            z(f.eq[static_cast<size_t>(-idx - 1)]) -= u(k);
        } else if (idx < nl) {
            z(f.lower[static_cast<size_t>(idx)]) -= u(k);
        } else {
            z(f.upper[static_cast<size_t>(idx - nl)]) += u(k);
        }
    }
    return z;
}

// One solve; returns (status, y, z, iterations). status is eiquadprog's: 0 optimal,
// 1 infeasible, 2 unbounded, 3 iteration limit reached, 4 redundant equalities. z holds one
// multiplier per row of C, positive where the upper bound binds, negative at the lower one, so
// that H y + g + Cᵀ z = 0 at an optimum.
nb::tuple solve(const Array& H_in, const Array& g_in, const Array& C_in, const Array& lo_in,
                const Array& hi_in, double regularization, int max_iter) {
    const Index n = g_in.ndim() == 1 ? static_cast<Index>(g_in.shape(0)) : -1;
    if (n < 0) raise_error("ShapeError", nb::make_tuple("g", nb::make_tuple("n"), nb::tuple()));
    const auto H = matrix("H", H_in, n, n);
    const auto g = vector("g", g_in, n);
    const Index m = C_in.ndim() == 2 ? static_cast<Index>(C_in.shape(0)) : -1;
    const auto C = matrix("C", C_in, m, n);
    const auto lo = vector("lower", lo_in, m);
    const auto hi = vector("upper", hi_in, m);
    require_finite("H", H);
    require_finite("g", g);
    require_finite("C", C);
    if (!(std::isfinite(regularization) && regularization >= 0.0)) {
        raise_error("InvalidParameterError",
                    nb::make_tuple("regularization must be finite and >= 0, got " +
                                   std::to_string(regularization)));
    }
    if (max_iter < 1) {
        raise_error("InvalidParameterError",
                    nb::make_tuple("max_iter must be >= 1, got " + std::to_string(max_iter)));
    }
    const OneSided f = one_sided(C, lo, hi);
    MatrixXd Hr = H;
    const double scale = n > 0 ? H.cwiseAbs().maxCoeff() : 0.0;
    Hr.diagonal().array() += regularization * std::max(scale, 1e-300);
    const VectorXd gv = g;
    VectorXd y = VectorXd::Zero(n);
    eiquadprog::solvers::EiquadprogFast qp;
    qp.reset(static_cast<size_t>(n), f.eq.size(), f.lower.size() + f.upper.size());
    qp.setMaxIter(max_iter);
    int status;
    {
        nb::gil_scoped_release release;
        status = static_cast<int>(qp.solve_quadprog(Hr, gv, f.CE, f.ce0, f.CI, f.ci0, y));
    }
    return nb::make_tuple(status, y, row_multipliers(qp, f, m), qp.getIteratios());
}

}  // namespace

NB_MODULE(_goldfarb_idnani, m) {
    m.doc() = "One capped Goldfarb–Idnani dual active-set solve (eiquadprog) of a QP stage.";
    m.def("solve", &solve, "H"_a, "g"_a, "C"_a, "lower"_a, "upper"_a, "regularization"_a,
          "max_iter"_a,
          "solve(H, g, C, lower, upper, regularization, max_iter) -> (status, y, z, iterations)"
          "\n\nOne solve of ½ yᵀ(H + ε I)y + gᵀy, lower ≤ C y ≤ upper, ε = regularization × "
          "max|H_ij|, capped at max_iter active-set changes. status: 0 optimal, 1 infeasible, "
          "2 unbounded, 3 iteration limit, 4 redundant equalities. z: one multiplier per row, "
          "positive at an upper bound (H y + g + Cᵀ z = 0 at an optimum).");
}
