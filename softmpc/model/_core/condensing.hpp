// The condensing of NonlinearMPC's multiple-shooting QP (softmpc/controllers/nonlinear_mpc/
// sqp.py, RtiSolver.iterate, eq. (N6) of docs/control.md): the affine maps Δx_k = c_k + E_k ΔU
// of the linearised dynamics Δx_{k+1} = F_x,k Δx_k + F_u,k Δu_k + d_k, Δx_0 = c_0, stacked as
// M_k = [c_k | E_k] (nx x (1 + N nu)). E_k is zero from block k on, so only the first 1 + k nu
// columns are multiplied. The NumPy recursion in sqp.py is its reference.
#pragma once

#include <Eigen/Dense>

namespace softmpc::core {

using RowMajorMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using StridedMap = Eigen::Map<RowMajorMatrix, 0, Eigen::OuterStride<>>;
using ConstStridedMap = Eigen::Map<const RowMajorMatrix, 0, Eigen::OuterStride<>>;

// M (N + 1 blocks of nx x (1 + N nu), row-major, zeroed by the caller) from F_x (N blocks of
// nx x nx), F_u (N blocks of nx x nu), the gaps d (N x nx) and c_0 (nx), all row-major.
inline void condense(int N, int nx, int nu, const double* fx, const double* fu,
                     const double* gaps, const double* c0, double* M) {
  const int width = 1 + N * nu;
  const Eigen::Index block = static_cast<Eigen::Index>(nx) * width;
  for (int i = 0; i < nx; ++i) M[i * width] = c0[i];
  for (int k = 0; k < N; ++k) {
    const int used = 1 + k * nu;  // the nonzero columns of M_k
    ConstStridedMap previous(M + k * block, nx, used, Eigen::OuterStride<>(width));
    StridedMap next(M + (k + 1) * block, nx, used, Eigen::OuterStride<>(width));
    Eigen::Map<const RowMajorMatrix> Fx(fx + static_cast<Eigen::Index>(k) * nx * nx, nx, nx);
    next.noalias() = Fx * previous;
    for (int i = 0; i < nx; ++i) {
      M[(k + 1) * block + i * width] += gaps[k * nx + i];
      for (int j = 0; j < nu; ++j)
        M[(k + 1) * block + i * width + used + j] = fu[(static_cast<Eigen::Index>(k) * nx + i) * nu + j];
    }
  }
}

}  // namespace softmpc::core
