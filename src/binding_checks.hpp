// Checks shared by the Python bindings (module.cpp, ects_module.cpp): a wbc.errors exception
// raised from C++, strided float64 views checked against their expected shape, index lists
// checked against their range. Header-only: each binding file includes it.
#pragma once

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>

#include <cstdint>
#include <string>
#include <vector>

#include "standard_rows.hpp"

namespace wbc_bindings {

namespace nb = nanobind;

using AnyArray = nb::ndarray<const double, nb::device::cpu>;
using IndexArray = nb::ndarray<const std::int64_t, nb::ndim<1>, nb::device::cpu>;

// Raise wbc.errors.<cls>(*args) in Python.
[[noreturn]] inline void raise_error(const char* cls, const nb::tuple& args) {
    nb::object type = nb::module_::import_("wbc.errors").attr(cls);
    nb::object exc = type(*args);
    PyErr_SetObject(type.ptr(), exc.ptr());
    throw nb::python_error();
}

// A view of a (rows × cols) or, with cols = 0, a (rows,) float64 array of any strides;
// ShapeError naming `what` otherwise.
inline wbc_kernel::View as_view(const char* what, const AnyArray& a, long rows, long cols) {
    const bool matrix = cols > 0;
    const long got_rows = a.ndim() >= 1 ? static_cast<long>(a.shape(0)) : -1;
    const long got_cols = a.ndim() == 2 ? static_cast<long>(a.shape(1)) : -1;
    if (a.ndim() != (matrix ? 2u : 1u) || got_rows != rows || (matrix && got_cols != cols)) {
        nb::tuple expected = matrix ? nb::make_tuple(rows, cols) : nb::make_tuple(rows);
        nb::list got;
        for (size_t i = 0; i < a.ndim(); ++i) got.append(a.shape(i));
        raise_error("ShapeError", nb::make_tuple(what, expected, nb::tuple(got)));
    }
    wbc_kernel::View v;
    v.data = a.data();
    v.rows = rows;
    v.cols = matrix ? cols : 1;
    v.row_stride = a.stride(0);
    v.col_stride = matrix ? a.stride(1) : 0;
    return v;
}

// Indices in 0..bound−1 (and increasing, if asked), else InvalidParameterError naming `what`.
inline std::vector<Eigen::Index> index_list(const char* what, const IndexArray& idx, long bound,
                                            bool increasing) {
    std::vector<Eigen::Index> out;
    for (size_t i = 0; i < idx.shape(0); ++i) {
        const std::int64_t k = idx.data()[i * idx.stride(0)];
        const bool order = !increasing || out.empty() || k > out.back();
        if (k < 0 || k >= bound || !order) {
            raise_error("InvalidParameterError",
                        nb::make_tuple(std::string(what) + " entry " + std::to_string(k) +
                                       " at " + std::to_string(i) + " is outside 0.." +
                                       std::to_string(bound - 1) +
                                       (increasing ? " or not increasing" : "")));
        }
        out.push_back(static_cast<Eigen::Index>(k));
    }
    return out;
}

}  // namespace wbc_bindings
