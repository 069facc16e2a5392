// The certified optimum of one QP stage in one call (see certified.hpp).
#include "certified.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "degenerate.hpp"
#include "primal.hpp"

namespace wbc_kernel {

namespace {

using Side = std::vector<std::int8_t>;
constexpr double kInf = std::numeric_limits<double>::infinity();

// Largest violation of the rows at y (0 when there are none).
double violation(const Stage& s, const VecS& y) {
    if (s.C.rows() == 0) return 0.0;
    const VecS cy = s.C * y;
    return std::max({0.0, (s.lo - cy).maxCoeff(), (cy - s.hi).maxCoeff()});
}

// The point as given, when its certificate passes (zero multipliers when z is null): the last
// resort when every correction failed (active_set._as_given).
bool as_given(StageWorkspace& ws, const Stage& s, const VecS& y, const VecS* z, StagePoint& out) {
    const Eigen::Index m = s.C.rows();
    const VecS zz = z != nullptr ? *z : VecS::Zero(m);
    if (!(y.allFinite() && zz.allFinite())) return false;
    const KKTResiduals cert = ws.certify(s.H, s.g, s.C, s.lo, s.hi, y, zz);
    if (!passed(cert)) return false;
    Side side(m, 0);
    for (Eigen::Index i = 0; i < m; ++i) side[i] = zz(i) > 0.0 ? 1 : (zz(i) < 0.0 ? -1 : 0);
    out = StagePoint{y, zz, std::move(side), cert, 0};
    return true;
}

// The fallbacks when no guessed set certifies: a degenerate vertex resolved, primal active-set
// steps (both from a feasible y), the point as given (active_set._after_corrections).
bool after_corrections(StageWorkspace& ws, const Stage& s, const VecS& y, const VecS* z,
                       const Deadline& deadline, StagePoint& out) {
    if (violation(s, y) <= kPrimalTol) {
        if (resolve_degenerate_vertex(ws, s, y, deadline, out)) return true;
        const int steps = 3 * static_cast<int>(s.C.rows()) + 20;
        if (primal_active_set(ws, s, y, steps, deadline, out)) return true;
    }
    return as_given(ws, s, y, z, out);
}

// The corrections (from a point or a start set) or their fallbacks, then the tightening
// (active_set._tightened).
bool tightened(StageWorkspace& ws, const Stage& s, const VecS& y, const VecS* z,
               int max_corrections, const Deadline& deadline, const Side* start,
               StagePoint& out, bool fallbacks = true) {
    if (!y.allFinite()) return false;
    VecS visited;
    if (guessed_set_corrections(ws, s, y, z, max_corrections, deadline, out, start, &visited)) {
        tighten(ws, s, out, deadline);
        return true;
    }
    if (!fallbacks) return false;
    VecS y1 = y, z1;
    const VecS* zp = z;
    if (start != nullptr) {  // the fallbacks start from the start set's KKT point
        ws.kkt_point(s.H, s.g, s.C, s.lo, s.hi, start->data(), y, y1, z1);
        if (!y1.allFinite()) return false;
        zp = &z1;
    }
    if (visited.size() && violation(s, y1) > kPrimalTol) {
        // not feasible: the feasible point of least objective the corrections solved
        y1 = std::move(visited);
        zp = nullptr;
    }
    if (!after_corrections(ws, s, y1, zp, deadline, out)) return false;
    tighten(ws, s, out, deadline);
    return true;
}

// f(y0) − f(y1) from the step, less the round-off the stage's data can make of it
// (flat._gain).
double gain(const Stage& s, const VecS& y0, const VecS& y1) {
    const VecS d = y1 - y0;
    const VecS Hm = s.H * (0.5 * (y0 + y1));
    const double noise = kNoise * d.norm() * std::max(s.g.norm(), Hm.norm());
    return -d.dot(s.g + Hm) - noise;
}

// Whether a held row's multiplier has the wrong sign by more than kTight of
// max(‖z‖∞, ‖g‖∞), rows whose bounds coincide aside (flat._wrong_signed).
bool wrong_signed(const Stage& s, const StagePoint& p) {
    const double scale = std::max(inf_norm(p.z), inf_norm(s.g));
    for (Eigen::Index i = 0; i < p.z.size(); ++i) {
        if (!(s.hi(i) - s.lo(i) > 0.0)) continue;
        const double wrong = p.side[i] > 0 ? -p.z(i) : (p.side[i] < 0 ? p.z(i) : 0.0);
        if (wrong > kTight * scale) return true;
    }
    return false;
}

// The held rows whose multiplier pushes them from their bound, and those whose bounds
// coincide (flat._pushing).
std::vector<bool> pushing(const Stage& s, const StagePoint& p) {
    std::vector<bool> held(p.side.size(), false);
    for (size_t i = 0; i < held.size(); ++i) {
        const auto k = static_cast<Eigen::Index>(i);
        const double z = p.z(k);
        const bool fixed = s.hi(k) - s.lo(k) <= 0.0;
        held[i] = (p.side[i] > 0 && z > 0.0) || (p.side[i] < 0 && z < 0.0) ||
                  (p.side[i] != 0 && fixed);
    }
    return held;
}

// Steepest descent at y within the flat directions of the face keeping the rows `held` fixed;
// false when the slope along them is zero (flat.flat_direction).
bool flat_direction(const Stage& s, const std::vector<bool>& held, const VecS& y, VecS& d) {
    const Eigen::Index n = y.size();
    const auto k = static_cast<Eigen::Index>(std::count(held.begin(), held.end(), true));
    MatS N;
    if (k > 0) {
        MatS Ch(k, n);
        for (Eigen::Index i = 0, j = 0; i < s.C.rows(); ++i) {
            if (held[static_cast<size_t>(i)]) Ch.row(j++) = s.C.row(i);
        }
        N = null_space(Ch, kKktRcond * std::max(Ch.cwiseAbs().maxCoeff(), 1e-300));
    } else {
        N = MatS::Identity(n, n);
    }
    if (N.cols() == 0) return false;
    const MatS P = N.transpose() * s.H * N;
    Eigen::SelfAdjointEigenSolver<MatS> eig(P);
    const double flat = kKktRcond * (s.H.size() ? s.H.cwiseAbs().maxCoeff() : 0.0);
    const VecS& lam = eig.eigenvalues();
    Eigen::Index f = 0;
    for (Eigen::Index i = 0; i < lam.size(); ++i) f += lam(i) <= flat;
    if (f == 0) return false;
    MatS F(n, f);
    for (Eigen::Index i = 0, j = 0; i < lam.size(); ++i) {
        if (lam(i) <= flat) F.col(j++) = N * eig.eigenvectors().col(i);
    }
    d = -(F * (F.transpose() * (s.H * y + s.g)));
    return inf_norm(d) > 0.0;
}

struct Block {
    double t = kInf;
    Eigen::Index row = -1;
    double room = kInf;
};

// The longest step along d that keeps the free rows within their bounds, the row that blocks
// it and that row's room to its bound (flat._ratio).
Block ratio(const Stage& s, const VecS& y, const VecS& d, const std::vector<bool>& held) {
    const VecS cd = s.C * d, cy = s.C * y;
    const double tiny = 1e-14 * std::max(1.0, inf_norm(d));
    Block b;
    for (Eigen::Index i = 0; i < s.C.rows(); ++i) {
        if (held[static_cast<size_t>(i)]) continue;
        double room;
        if (cd(i) > tiny) {
            room = std::max(s.hi(i) - cy(i), 0.0);
        } else if (cd(i) < -tiny) {
            room = std::max(cy(i) - s.lo(i), 0.0);
        } else {
            continue;
        }
        const double t = room / std::abs(cd(i));
        if (t < b.t) b = Block{t, i, room};  // the first row of the smallest step
    }
    if (!std::isfinite(b.t)) return Block{};
    return b;
}

// The point reached from `p` along the flat directions of its face; false when no such step
// gains more than round-off (flat._descent_point).
bool descent_point(const Stage& s, const StagePoint& p, VecS& yn) {
    const VecS& y = p.y;
    std::vector<bool> held = pushing(s, p);
    VecS d;
    for (int k = 0; k < kMaxBlocks; ++k) {
        if (!flat_direction(s, held, y, d)) return false;
        const double slope = (s.H * y + s.g).dot(d);
        const double curv = d.dot(s.H * d);
        const double reach = curv > 0.0 ? -slope / curv : kInf;
        const Block b = ratio(s, y, d, held);
        if (b.row >= 0 && b.room <= kPrimalTol) {
            held[static_cast<size_t>(b.row)] = true;  // blocks at once: within the smaller face
            continue;
        }
        const double t = std::min(b.t, reach);
        if (!std::isfinite(t)) return false;  // unbounded: not a stage of the cascade
        yn = y + t * d;
        return gain(s, y, yn) > kGain;
    }
    return false;
}

}  // namespace

void descend_flat_face(StageWorkspace& ws, const Stage& s, int max_corrections,
                       const Deadline& deadline, StagePoint& point) {
    // a lower bound of the certificate's cost scale (λ_max(H) ≤ the row-sum norm of H)
    const double rows = s.H.size() ? s.H.cwiseAbs().rowwise().sum().maxCoeff() : 0.0;
    const double start = 0.5 * s.g.dot(s.g) / std::max(rows, 1e-300);
    for (int k = 0; k < kMaxDescents; ++k) {
        const double f0 = objective(s, point.y);
        const bool flat_gap = point.cert.gap * std::max({1.0, std::abs(f0), start}) > kAbsGap;
        if (!(flat_gap || wrong_signed(s, point))) return;
        if (deadline.expired()) return;
        VecS yn;
        if (!descent_point(s, point, yn)) return;
        StagePoint next;
        if (!tightened(ws, s, yn, nullptr, max_corrections, deadline, nullptr, next)) return;
        if (gain(s, point.y, next.y) <= kGain) return;
        point = std::move(next);
    }
}

bool certified_optimum(StageWorkspace& ws, const Stage& s, const VecS& y, const VecS* z,
                       int max_corrections, const Deadline& deadline, const Side* start,
                       StagePoint& out, bool fallbacks) {
    if (!tightened(ws, s, y, z, max_corrections, deadline, start, out, fallbacks)) return false;
    descend_flat_face(ws, s, max_corrections, deadline, out);
    return true;
}

}  // namespace wbc_kernel
