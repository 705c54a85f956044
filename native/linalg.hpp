// exodyn native backend: small fixed-size linear algebra in the shape of the NumPy calls.

#pragma once

#include "types.hpp"

#include <Eigen/LU>

#include <cmath>
#include <utility>

namespace exodyn {

// ---------------------------------------------------------------------------------------------
// Small linear algebra in the shape of the NumPy calls (np.linalg.solve / inv: LU with partial
// pivoting, as LAPACK's dgesv).
// ---------------------------------------------------------------------------------------------
// Written out for the fixed 2x2 and 3x3 sizes (Eigen's PartialPivLU is generic code, about
// twice as slow here): row pivoting on the first entry of largest magnitude (LAPACK's idamax),
// L unit lower, the trailing update a_ij -= l_ik u_kj, substitutions in dgetrs's column order.
// Like dgesv and Eigen, no singularity check (the inverse kinematics rejects a singular J
// before any solve).
template <int N>
struct SmallLU {
  Eigen::Matrix<double, N, N> a;
  std::array<int, N> perm{};  // row i of P A is row perm[i] of A

  explicit SmallLU(const Eigen::Matrix<double, N, N> &A) : a(A) {
    for (int i = 0; i < N; ++i) perm[static_cast<size_t>(i)] = i;
    for (int k = 0; k < N; ++k) {
      int p = k;
      double best = std::fabs(a(k, k));
      for (int i = k + 1; i < N; ++i) {
        const double v = std::fabs(a(i, k));
        if (v > best) {
          best = v;
          p = i;
        }
      }
      if (p != k) {
        a.row(k).swap(a.row(p));
        std::swap(perm[static_cast<size_t>(k)], perm[static_cast<size_t>(p)]);
      }
      const double pivot = a(k, k);
      for (int i = k + 1; i < N; ++i) {
        a(i, k) /= pivot;
        for (int j = k + 1; j < N; ++j) a(i, j) -= a(i, k) * a(k, j);
      }
    }
  }

  Eigen::Matrix<double, N, 1> solve(const Eigen::Matrix<double, N, 1> &b) const {
    Eigen::Matrix<double, N, 1> x;
    for (int i = 0; i < N; ++i) x[i] = b[perm[static_cast<size_t>(i)]];
    for (int j = 0; j < N; ++j)
      for (int i = j + 1; i < N; ++i) x[i] -= a(i, j) * x[j];
    for (int j = N - 1; j >= 0; --j) {
      x[j] /= a(j, j);
      for (int i = 0; i < j; ++i) x[i] -= a(i, j) * x[j];
    }
    return x;
  }
};

template <int N>
Eigen::Matrix<double, N, 1> lu_solve(const Eigen::Matrix<double, N, N> &A,
                                     const Eigen::Matrix<double, N, 1> &b) {
  return SmallLU<N>(A).solve(b);
}
// np.linalg.inv of a 3x3: Eigen's fixed-size inverse (cofactors over the determinant), an
// order of magnitude cheaper than an LU inverse; it differs from LAPACK's by ulps (cond(J) is
// small on the leg's workspace).
inline Mat3 inv3(const Mat3 &A) { return A.inverse(); }

}  // namespace exodyn
