// Lawson–Hanson non-negative least squares (see nnls.hpp).
#include "nnls.hpp"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <vector>

namespace wbc_kernel {

namespace {

using Mat = Eigen::MatrixXd;
using Vec = Eigen::VectorXd;

// Reflector I − τ v vᵀ (v₀ = 1, the rest overwrites x) with (alpha; x) ↦ (β; 0), β ≥ 0
// (LAPACK dlarfgp, without the rescaling of tiny norms). Returns β.
double reflector(double alpha, Eigen::Ref<Vec> x, double& tau) {
    const double xnorm = x.size() ? x.norm() : 0.0;
    if (xnorm == 0.0) {
        tau = alpha >= 0.0 ? 0.0 : 2.0;
        return std::abs(alpha);
    }
    double beta = std::copysign(std::hypot(alpha, xnorm), alpha);
    const double sum = alpha + beta;
    double scale;
    if (beta < 0.0) {
        beta = -beta;
        tau = -sum / beta;
        scale = sum;
    } else {
        const double a = xnorm * (xnorm / sum);
        tau = a / beta;
        scale = -a;
    }
    x /= scale;
    return beta;
}

// c := (I − τ v vᵀ) c, v = (1; tail) (LAPACK dlarf on one column).
void apply_reflector(const Eigen::Ref<const Vec>& tail, double tau, Eigen::Ref<Vec> c) {
    if (tau == 0.0) return;
    const double s = tau * (c(0) + tail.dot(c.tail(tail.size())));
    c(0) -= s;
    c.tail(tail.size()) -= s * tail;
}

// Givens rotation (c, s) with r = c f + s g ≥ 0 and −s f + c g = 0 (LAPACK dlartgp).
void givens(double f, double g, double& c, double& s, double& r) {
    if (g == 0.0) {
        c = f >= 0.0 ? 1.0 : -1.0;
        s = 0.0;
        r = std::abs(f);
    } else if (f == 0.0) {
        c = 0.0;
        s = g >= 0.0 ? 1.0 : -1.0;
        r = std::abs(g);
    } else {
        r = std::hypot(f, g);
        c = f / r;
        s = g / r;
    }
}

struct State {
    Mat a;
    Vec b, x, w, zz;
    std::vector<int> idx;
    int m, n, indz = 0;
};

// zz[0:indz] := R⁻¹ zz[0:indz] on the passive columns (back substitution as scipy orders it).
void back_substitute(State& s) {
    int jj = 0;
    for (int k = 0; k < s.indz; ++k) {
        const int ip = s.indz - 1 - k;
        if (k != 0) {
            for (int i = 0; i <= ip; ++i) s.zz(i) -= s.a(i, jj) * s.zz(ip + 1);
        }
        jj = s.idx[ip];
        s.zz(ip) /= s.a(ip, jj);
    }
}

// The next column to enter the passive set (its position in idx), or −1 when none may
// (dual entries all ≤ 0: x is optimal). On success zz holds the transformed b and pivot, tau
// the column's reflector.
int select_column(State& s, double& pivot, double& tau) {
    for (;;) {
        double wmax = 0.0;
        int izmax = -1;
        for (int k = s.indz; k < s.n; ++k) {
            const int j = s.idx[k];
            if (s.w(j) > wmax) {
                wmax = s.w(j);
                izmax = k;
            }
        }
        if (izmax < 0) return -1;
        const int j = s.idx[izmax];
        const int rest = s.m - s.indz;
        pivot = reflector(s.a(s.indz, j), s.a.col(j).segment(s.indz + 1, rest - 1), tau);
        const double unorm = s.indz > 0 ? s.a.col(j).head(s.indz).norm() : 0.0;
        const double spacing = unorm > 0.0 ? std::nextafter(unorm, 2.0 * unorm) - unorm : 0.0;
        if (std::abs(pivot) > 100.0 * spacing) {
            s.zz = s.b;
            apply_reflector(s.a.col(j).segment(s.indz + 1, rest - 1), tau,
                            s.zz.segment(s.indz, rest));
            if (s.zz(s.indz) / pivot > 0.0) return izmax;
        }
        s.w(j) = 0.0;  // rejected (dependent, or a non-positive trial value)
    }
}

// Move column idx[iz] into the passive set (position indz) and triangularize it.
void enter(State& s, int iz, double pivot, double tau) {
    const int j = s.idx[iz];
    s.b = s.zz;
    s.idx[iz] = s.idx[s.indz];
    s.idx[s.indz] = j;
    ++s.indz;
    const int rest = s.m - s.indz + 1;
    const auto tail = s.a.col(j).segment(s.indz, rest - 1);
    for (int k = s.indz; k < s.n; ++k) {
        const int jj = s.idx[k];
        apply_reflector(tail, tau, s.a.col(jj).segment(s.indz - 1, rest));
    }
    s.a(s.indz - 1, j) = pivot;
    if (s.indz < s.m) s.a.col(j).tail(s.m - s.indz).setZero();
    s.w(j) = 0.0;
}

// Remove passive position jj (and then every passive entry no longer positive), restoring the
// triangular form by Givens rotations.
void leave(State& s, int jj) {
    int i = s.idx[jj];
    for (;;) {
        s.x(i) = 0.0;
        if (jj != s.indz - 1) {
            for (int j = jj + 1; j < s.indz; ++j) {
                const int ii = s.idx[j];
                s.idx[j - 1] = ii;
                double c, sn, r;
                givens(s.a(j - 1, ii), s.a(j, ii), c, sn, r);
                s.a(j - 1, ii) = r;
                s.a(j, ii) = 0.0;
                for (int k = 0; k < s.n; ++k) {
                    if (k == ii) continue;
                    const double t = s.a(j - 1, k);
                    s.a(j - 1, k) = c * t + sn * s.a(j, k);
                    s.a(j, k) = -sn * t + c * s.a(j, k);
                }
                const double t = s.b(j - 1);
                s.b(j - 1) = c * t + sn * s.b(j);
                s.b(j) = -sn * t + c * s.b(j);
            }
        }
        --s.indz;
        s.idx[s.indz] = i;
        if (s.indz == 0) return;
        for (jj = 0; jj < s.indz; ++jj) {
            i = s.idx[jj];
            if (s.x(i) <= 0.0) break;
        }
        if (jj == s.indz) return;  // every remaining passive entry is positive
    }
}

// The inner loop: interpolate towards the passive least-squares solution zz until it is
// feasible. False when the iteration bound is reached.
bool inner(State& s, int& iteration, int maxiter) {
    for (;;) {
        if (++iteration >= maxiter) return false;
        double alpha = 2.0;
        int jj = 0;
        for (int ip = 0; ip < s.indz; ++ip) {
            const int k = s.idx[ip];
            if (s.zz(ip) <= 0.0) {
                const double t = -s.x(k) / (s.zz(ip) - s.x(k));
                if (alpha > t) {
                    alpha = t;
                    jj = ip;
                }
            }
        }
        if (alpha == 2.0) return true;
        for (int ip = 0; ip < s.indz; ++ip) {
            const int k = s.idx[ip];
            s.x(k) += alpha * (s.zz(ip) - s.x(k));
        }
        leave(s, jj);
        s.zz = s.b;
        back_substitute(s);
    }
}

}  // namespace

bool nnls(Mat A, Vec b, int maxiter, Vec& x) {
    State s{std::move(A), std::move(b), Vec(), Vec(), Vec(), {}, 0, 0};
    s.m = static_cast<int>(s.a.rows());
    s.n = static_cast<int>(s.a.cols());
    x.setZero(s.n);
    if (s.m <= 0 || s.n <= 0) return true;
    s.x.setZero(s.n);
    s.w.setZero(s.n);
    s.zz.setZero(s.m);
    s.idx.resize(s.n);
    std::iota(s.idx.begin(), s.idx.end(), 0);
    int iteration = 0;
    while (s.indz < std::min(s.m, s.n)) {
        for (int i = s.indz; i < s.n; ++i) {
            const int j = s.idx[i];
            s.w(j) = s.a.col(j).tail(s.m - s.indz).dot(s.b.tail(s.m - s.indz));
        }
        double pivot = 0.0, tau = 0.0;
        const int iz = select_column(s, pivot, tau);
        if (iz < 0) break;
        enter(s, iz, pivot, tau);
        back_substitute(s);
        if (!inner(s, iteration, maxiter)) {
            x.setZero(s.n);
            return false;
        }
        for (int k = 0; k < s.indz; ++k) s.x(s.idx[k]) = s.zz(k);
    }
    x = s.x;
    return true;
}

}  // namespace wbc_kernel
