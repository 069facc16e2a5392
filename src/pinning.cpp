// The rows the feasible set pins at their bound (see pinning.hpp).
#include "pinning.hpp"

#include <algorithm>
#include <cmath>

#include "nnls.hpp"
#include "stage_paths.hpp"

namespace wbc_kernel {

namespace {

// Whether min(S d) > 2 kDependentTol ‖d‖ (rows._shows_apart).
bool shows_apart(const MatS& S, const VecS& d) {
    const double nd = std::sqrt(d.dot(d));
    return nd > 0.0 && (S * d).minCoeff() > 2.0 * kDependentTol * nd;
}

// A direction that shows no convex combination of the rows of S comes near zero: the trial, the
// sum of the normals, the least-norm d with S d = 1 (full row rank) (rows._apart).
std::optional<VecS> apart(const MatS& S, const std::optional<VecS>& trial) {
    if (trial && shows_apart(S, *trial)) return trial;
    VecS d = S.colwise().sum().transpose();
    if (shows_apart(S, d)) return d;
    if (S.rows() > S.cols()) return std::nullopt;
    Eigen::LLT<MatS, Eigen::Lower> llt(S * S.transpose());
    if (llt.info() != Eigen::Success) return std::nullopt;
    const VecS c = llt.solve(VecS::Ones(S.rows()));
    if (!c.allFinite()) return std::nullopt;
    d = S.transpose() * c;
    if (shows_apart(S, d)) return d;
    return std::nullopt;
}

// The rows of S (k × p, signed unit normals) that a nearly vanishing convex combination pins
// (rows.positively_dependent); `witness` receives the direction that showed them apart.
std::vector<bool> positively_dependent(const MatS& S, const std::optional<VecS>& trial,
                                       std::optional<VecS>& witness) {
    const Eigen::Index k = S.rows();
    std::vector<bool> pinned(static_cast<size_t>(k), false);
    if (k < 2) return pinned;
    witness = apart(S, trial);
    if (witness) return pinned;
    for (Eigen::Index it = 0; it < k / 2; ++it) {
        std::vector<Eigen::Index> rest;
        for (Eigen::Index i = 0; i < k; ++i) {
            if (!pinned[static_cast<size_t>(i)]) rest.push_back(i);
        }
        const auto r = static_cast<Eigen::Index>(rest.size());
        if (r < 2) break;
        MatS Sr(r, S.cols());
        for (Eigen::Index j = 0; j < r; ++j) Sr.row(j) = S.row(rest[static_cast<size_t>(j)]);
        MatS A(S.cols() + 1, r);
        A.topRows(S.cols()) = Sr.transpose();
        A.bottomRows(1).setOnes();
        VecS b = VecS::Zero(A.rows());
        b(b.size() - 1) = 1.0;
        VecS u;
        if (!nnls(A, b, static_cast<int>(50 * r), u)) break;
        const double total = u.sum();
        if (!(total > 0.0)) break;
        u /= total;
        const VecS v = Sr.transpose() * u;
        const double resid = std::max(v.norm(), kResidualRoundOff);
        std::vector<Eigen::Index> hit;
        for (Eigen::Index j = 0; j < r; ++j) {
            if (u(j) > 0.0 && resid < kDependentTol * u(j)) hit.push_back(rest[static_cast<size_t>(j)]);
        }
        if (hit.size() < 2) {
            if (it == 0 && shows_apart(S, v)) witness = v;
            break;
        }
        for (Eigen::Index i : hit) pinned[static_cast<size_t>(i)] = true;
    }
    return pinned;
}

}  // namespace

PinSearch pin_search(const MatS& CZ, const VecS& cx, const VecS& ln, const VecS& un,
                     const std::vector<bool>& frozen, const std::optional<VecS>& trial) {
    const Eigen::Index m = CZ.rows(), p = CZ.cols();
    PinSearch out;
    // the tight rows: the upper ones first, then the lower ones (their normals negated)
    std::vector<Eigen::Index> idx;
    std::vector<double> sign;
    for (int pass = 0; pass < 2; ++pass) {
        for (Eigen::Index i = 0; i < m; ++i) {
            if (!frozen.empty() && frozen[static_cast<size_t>(i)]) continue;
            const bool tight = pass == 0 ? (un(i) - cx(i)) <= kTightMargin
                                         : (cx(i) - ln(i)) <= kTightMargin;
            if (!tight) continue;
            idx.push_back(i);
            sign.push_back(pass == 0 ? 1.0 : -1.0);
        }
    }
    if (idx.size() < 2) return out;
    std::vector<Eigen::Index> keep;
    std::vector<double> nrm;
    for (size_t j = 0; j < idx.size(); ++j) {
        const double n = CZ.row(idx[j]).norm();
        if (n > kConstantRow) {
            keep.push_back(static_cast<Eigen::Index>(j));
            nrm.push_back(n);
        }
    }
    if (keep.size() < 2) return out;
    MatS S(static_cast<Eigen::Index>(keep.size()), p);
    for (size_t j = 0; j < keep.size(); ++j) {
        const size_t t = static_cast<size_t>(keep[j]);
        S.row(static_cast<Eigen::Index>(j)) = (sign[t] * CZ.row(idx[t])) / nrm[j];
    }
    const std::vector<bool> pinned = positively_dependent(S, trial, out.witness);
    bool any = false;
    std::vector<std::int8_t> rows(static_cast<size_t>(m), 0);
    for (size_t j = 0; j < keep.size(); ++j) {
        if (!pinned[j]) continue;
        rows[static_cast<size_t>(idx[static_cast<size_t>(keep[j])])] = 1;
        any = true;
    }
    if (any) out.rows = std::move(rows);
    return out;
}

}  // namespace wbc_kernel
