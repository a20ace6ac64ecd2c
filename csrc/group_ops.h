// The group functions beyond exp and log, per element in lie.h's style: the right Jacobians of SO(2), SO(3),
// SE(2), SE(3) and Sim(3), their inverses and adjoints (docs/theory.md eqs. 12, 13, 17, 18, 21a, 23, 24, 27, 28),
// so3.to_quaternion (eq. 40), and the group product, action, inverse and minus of every group with the generic
// product (eq. 33). Each mirrors the Python function it names formula by formula (same coefficients, same
// thresholds), so the backends agree to rounding (tests/test_nn_ops.py). The backward passes of the Jacobians and
// of to_quaternion are their forward formulas evaluated on jets (jet.h), as are the adjoints': the exact
// derivative of the same branch-free code, with no second formula to keep in step; those of the products are the
// closed forms below.
//
// Layouts: so3 [ωx, ωy, ωz] → 3×3; se2 [ρx, ρy, θ] → 3×3; se3 [ρ, φ] → 6×6; sim3 [ρ, φ, σ] → 7×7; rotations
// 3×3 → [w, x, y, z]; group elements N×N; row-major. The op table (the element ops of torchlie/_elementwise.py)
// is at the end.
#pragma once

#include "jet.h"
#include "lie.h"
#include "rotation.h"

namespace torchlie {

// ------------------------------------------------------------------------------------------------
// SO(2) (so2._ones_jac): Jr = Jr⁻¹ = 1 (abelian); its adjoint below
// ------------------------------------------------------------------------------------------------
template <typename T>
C10_HOST_DEVICE inline void so2_jac_right(const T*, T* J) {
  J[0] = T(1);
}

template <typename T>
C10_HOST_DEVICE inline void so2_jac_right_inv(const T* th, T* J) {
  so2_jac_right(th, J);
}

// ------------------------------------------------------------------------------------------------
// SO(3) (so3._jacobian_function): J = I + a·ω^ + b·ω^², with (a, b) = (−B, C) for Jr (eq. 12) and (½, D)
// for Jr⁻¹ (eq. 13)
// ------------------------------------------------------------------------------------------------
template <typename T>
C10_HOST_DEVICE inline void so3_jacobian_form(const T* w, T a, T b, T* J, int rs) {
  T H[9], H2[9];
  hat3(w, H);
  matmul3(H, H, H2);
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) J[rs * i + j] = T(i == j ? 1 : 0) + a * H[3 * i + j] + b * H2[3 * i + j];
}

template <typename T>
C10_HOST_DEVICE inline void so3_jac_right(const T* w, T* J) {
  const Coefs<T> k(norm2(w));
  so3_jacobian_form(w, -k.B(), k.C(), J, 3);
}

template <typename T>
C10_HOST_DEVICE inline void so3_jac_right_inv(const T* w, T* J) {
  so3_jacobian_form(w, T(0.5), Coefs<T>(norm2(w)).D(), J, 3);
}

// ------------------------------------------------------------------------------------------------
// SE(2) (se2._jr_form, _jr_inv_form, _assemble): J = [[p, q, ρx·u + ρy·v], [−q, p, −ρx·v + ρy·u], [0, 0, 1]]
//   Jr:   p = A, q = θB, u = θC, v = −B (eq. 17);   Jr⁻¹: p = 1 − θ²D, q = −θ/2, u = θ(B/2 − p·C), v = p·B + θ²C/2
// ------------------------------------------------------------------------------------------------
template <typename T>
C10_HOST_DEVICE inline void se2_jacobian_form(const T* xi, T p, T q, T u, T v, T* J) {
  const T x = xi[0], y = xi[1];
  J[0] = p;    J[1] = q;    J[2] = x * u + y * v;
  J[3] = -q;   J[4] = p;    J[5] = -x * v + y * u;
  J[6] = T(0); J[7] = T(0); J[8] = T(1);
}

template <typename T>
C10_HOST_DEVICE inline void se2_jac_right(const T* xi, T* J) {
  const T th = xi[2];
  const Coefs<T> k(th * th);
  const T B = k.B();
  se2_jacobian_form(xi, k.A(), th * B, th * k.C(), -B, J);
}

template <typename T>
C10_HOST_DEVICE inline void se2_jac_right_inv(const T* xi, T* J) {
  const T th = xi[2];
  const T s = th * th;
  const Coefs<T> k(s);
  const T B = k.B(), C = k.C();
  const T P = T(1) - s * k.D();
  se2_jacobian_form(xi, P, T(-0.5) * th, th * (T(0.5) * B - P * C), P * B + T(0.5) * s * C, J);
}

// ------------------------------------------------------------------------------------------------
// SE(3) (se3._jac_right, _jac_right_inv): Jr(ξ) = [[Jr(φ), Q(−ρ, −φ)], [0, Jr(φ)]] (eq. 21a) and
// Jr(ξ)⁻¹ = [[Ji, −Ji·Q(−ρ, −φ)·Ji], [0, Ji]] with Ji = Jr(φ)⁻¹ (eq. 23); Q is lie.h's se3_Q (eq. 22)
// ------------------------------------------------------------------------------------------------
template <typename T>
C10_HOST_DEVICE inline void se3_jacobian_blocks(const T* diag, const T* upper, T* J) {
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) {
      J[6 * i + j] = diag[3 * i + j];
      J[6 * i + 3 + j] = upper[3 * i + j];
      J[6 * (i + 3) + j] = T(0);
      J[6 * (i + 3) + 3 + j] = diag[3 * i + j];
    }
}

template <typename T>
C10_HOST_DEVICE inline void se3_q_at_minus(const T* xi, const Coefs<T>& k, T* Q) {
  const T mrho[3] = {-xi[0], -xi[1], -xi[2]}, mphi[3] = {-xi[3], -xi[4], -xi[5]};
  se3_Q(mrho, mphi, k.C(), k.E(), k.F(), Q);
}

template <typename T>
C10_HOST_DEVICE inline void se3_jac_right(const T* xi, T* J) {
  const T* phi = xi + 3;
  const Coefs<T> k(norm2(phi));
  T Jr[9], Q[9];
  so3_jacobian_form(phi, -k.B(), k.C(), Jr, 3);
  se3_q_at_minus(xi, k, Q);
  se3_jacobian_blocks(Jr, Q, J);
}

template <typename T>
C10_HOST_DEVICE inline void se3_jac_right_inv(const T* xi, T* J) {
  const T* phi = xi + 3;
  const Coefs<T> k(norm2(phi));
  T Ji[9], Q[9], JiQ[9], upper[9];
  so3_jacobian_form(phi, T(0.5), k.D(), Ji, 3);
  se3_q_at_minus(xi, k, Q);
  matmul3(Ji, Q, JiQ);
  matmul3(JiQ, Ji, upper);
  for (int i = 0; i < 9; ++i) upper[i] = -upper[i];
  se3_jacobian_blocks(Ji, upper, J);
}

// ------------------------------------------------------------------------------------------------
// Sim(3) (sim3._jac_parts, _jac_right, _jac_right_inv; docs/theory.md eq. 27), with sim3.h's W and its
// derivatives: Jr(ξ) = [[e^{−σ}Rᵀ·[W, ∂(Wρ)/∂φ, (∂W/∂σ)·ρ]], [0, Jr(φ), 0], [0, 0, 1]] and
// Jr(ξ)⁻¹ = [[e^σ·W⁻¹R, −W⁻¹·∂(Wρ)/∂φ·Jr(φ)⁻¹, −W⁻¹·(∂W/∂σ)·ρ], [0, Jr(φ)⁻¹, 0], [0, 0, 1]]
// ------------------------------------------------------------------------------------------------
// a·I + b·φ^ + c·φ^² (sim3._w_matrix)
template <typename T>
C10_HOST_DEVICE inline void sim3_w_matrix(T a, T b, T c, const T* phi, T* W) {
  T H[9], H2[9];
  hat3(phi, H);
  matmul3(H, H, H2);
  for (int i = 0; i < 9; ++i) W[i] = b * H[i] + c * H2[i];
  W[0] = W[0] + a;
  W[4] = W[4] + a;
  W[8] = W[8] + a;
}

// ∂(Wρ)/∂φ = −b·ρ^ + c·((φ·ρ)I + φρᵀ − 2ρφᵀ) + 2·(b_s·φ×ρ + c_s·φ×(φ×ρ))·φᵀ (3×3) and
// (∂W/∂σ)·ρ = a'·ρ + b_σ·φ×ρ + c_σ·φ×(φ×ρ) (sim3._jac_parts: d_phi, d_sigma)
template <typename T>
C10_HOST_DEVICE inline void sim3_w_derivatives(const T* rho, const T* phi, const Sim3W<T>& w, T* d_phi, T* d_sigma) {
  T pr[3], ppr[3], H[9];
  cross(phi, rho, pr);
  cross(phi, pr, ppr);
  hat3(rho, H);
  const T phi_rho = dot3(phi, rho);
  for (int i = 0; i < 3; ++i) {
    const T radial = T(2) * (w.b_s * pr[i] + w.c_s * ppr[i]);
    for (int j = 0; j < 3; ++j)
      d_phi[3 * i + j] = -w.b * H[3 * i + j] +
                         w.c * ((i == j ? phi_rho : T(0)) + phi[i] * rho[j] - T(2) * rho[i] * phi[j]) + radial * phi[j];
    d_sigma[i] = w.da * rho[i] + w.b_sigma * pr[i] + w.c_sigma * ppr[i];
  }
}

// [[top (3×7)], [0, J_phi, 0], [0, 0, 1]] (sim3._assemble; the op applies the non-finite rule)
template <typename T>
C10_HOST_DEVICE inline void sim3_jacobian_assemble(const T* top, const T* J_phi, T* J) {
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 7; ++j) {
      J[7 * i + j] = top[7 * i + j];
      J[7 * (3 + i) + j] = j >= 3 && j < 6 ? J_phi[3 * i + j - 3] : T(0);
    }
  for (int j = 0; j < 7; ++j) J[42 + j] = T(j == 6 ? 1 : 0);
}

template <typename T>
C10_HOST_DEVICE inline void sim3_jac_right(const T* xi, T* J) {
  const T* rho = xi;
  const T* phi = xi + 3;
  const Coefs<T> k(norm2(phi));
  const Sim3W<T> w(xi[6], k, true);
  T R[9], W[9], d_phi[9], d_sigma[3], top[21], J_phi[9];
  so3_exp_rs(phi, k, R, 3);
  sim3_w_matrix(w.a, w.b, w.c, phi, W);
  sim3_w_derivatives(rho, phi, w, d_phi, d_sigma);
  const T inv = exp_(-xi[6]);
  for (int i = 0; i < 3; ++i) {  // e^{−σ}Rᵀ·[W, ∂(Wρ)/∂φ, (∂W/∂σ)·ρ]
    const T r[3] = {inv * R[i], inv * R[3 + i], inv * R[6 + i]};  // row i of e^{−σ}Rᵀ
    for (int j = 0; j < 3; ++j) {
      top[7 * i + j] = r[0] * W[j] + r[1] * W[3 + j] + r[2] * W[6 + j];
      top[7 * i + 3 + j] = r[0] * d_phi[j] + r[1] * d_phi[3 + j] + r[2] * d_phi[6 + j];
    }
    top[7 * i + 6] = dot3(r, d_sigma);
  }
  so3_jacobian_form(phi, -k.B(), k.C(), J_phi, 3);
  sim3_jacobian_assemble(top, J_phi, J);
}

template <typename T>
C10_HOST_DEVICE inline void sim3_jac_right_inv(const T* xi, T* J) {
  const T* rho = xi;
  const T* phi = xi + 3;
  const T s = norm2(phi);
  const Coefs<T> k(s);
  const Sim3W<T> w(xi[6], k, true);
  const Sim3WInv<T> wi(w, s);
  T R[9], Wi[9], d_phi[9], d_sigma[3], Ji[9], WiR[9], WiD[9], WiDJi[9], top[21];
  so3_exp_rs(phi, k, R, 3);
  sim3_w_matrix(wi.alpha, wi.beta, wi.gamma, phi, Wi);
  sim3_w_derivatives(rho, phi, w, d_phi, d_sigma);
  so3_jacobian_form(phi, T(0.5), k.D(), Ji, 3);
  matmul3(Wi, R, WiR);
  matmul3(Wi, d_phi, WiD);
  matmul3(WiD, Ji, WiDJi);
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) {
      top[7 * i + j] = w.E * WiR[3 * i + j];
      top[7 * i + 3 + j] = -WiDJi[3 * i + j];
    }
    top[7 * i + 6] = -dot3(Wi + 3 * i, d_sigma);
  }
  sim3_jacobian_assemble(top, Ji, J);
}

// ------------------------------------------------------------------------------------------------
// The adjoint (docs/theory.md eq. 24; so3: Ad(R) = R; se2._adjoint; se3._adjoint) of an element's top rows
// ------------------------------------------------------------------------------------------------
template <typename T>
C10_HOST_DEVICE inline void so2_adjoint(const T*, T* J) {
  J[0] = T(1);
}

template <typename T>
C10_HOST_DEVICE inline void so3_adjoint(const T* R, T* J) {
  for (int i = 0; i < 9; ++i) J[i] = R[i];
}

// [[R, (ty, −tx)ᵀ], [0, 1]]
template <typename T>
C10_HOST_DEVICE inline void se2_adjoint(const T* X, T* J) {
  J[0] = X[0]; J[1] = X[1]; J[2] = X[5];
  J[3] = X[3]; J[4] = X[4]; J[5] = -X[2];
  J[6] = T(0); J[7] = T(0); J[8] = T(1);
}

// [[R, t^·R], [0, R]] in the [ρ, φ] order
template <typename T>
C10_HOST_DEVICE inline void se3_adjoint(const T* X, T* J) {
  const T R[9] = {X[0], X[1], X[2], X[4], X[5], X[6], X[8], X[9], X[10]};
  const T t[3] = {X[3], X[7], X[11]};
  T H[9], HR[9];
  hat3(t, H);
  matmul3(H, R, HR);
  se3_jacobian_blocks(R, HR, J);
}

// [[s·R, t^·R, −t], [0, R, 0], [0, 0, 1]] in the [ρ, φ, σ] order, R = M/s for the block M = s·R, s² = ‖M‖²_F/3
// (sim3._adjoint)
template <typename T>
C10_HOST_DEVICE inline void sim3_adjoint(const T* X, T* J) {
  const T M[9] = {X[0], X[1], X[2], X[4], X[5], X[6], X[8], X[9], X[10]};
  const T t[3] = {X[3], X[7], X[11]};
  T s2 = T(0);
  for (int i = 0; i < 9; ++i) s2 = s2 + M[i] * M[i];
  const T scale = sqrt_(s2 / T(3));
  T R[9], H[9], HR[9], top[21];
  for (int i = 0; i < 9; ++i) R[i] = M[i] / scale;
  hat3(t, H);
  matmul3(H, R, HR);
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) {
      top[7 * i + j] = M[3 * i + j];
      top[7 * i + 3 + j] = HR[3 * i + j];
    }
    top[7 * i + 6] = -t[i];
  }
  sim3_jacobian_assemble(top, R, J);
}

// The adjoint ops: N×N elements of which the first READ entries are read, DOF×DOF out; the backward pass on
// jets over the entries read (the gradient of an unread last row stays 0)
#define TORCHLIE_ADJOINT_OPS(Name, FN, N, READ, DOF)                                   \
  struct Name##AdjointOp {                                                            \
    static constexpr int nin = 1, k0 = N * N, k1 = 0, k2 = 0, kout = DOF * DOF;       \
    template <typename T>                                                             \
    C10_HOST_DEVICE static void apply(const T* a, const T*, const T*, T* out) {       \
      FN(a, out);                                                                     \
      mark<kout>(out, nonfinite<READ>(a));                                            \
    }                                                                                 \
  };                                                                                  \
  struct Name##AdjointBackwardOp {                                                    \
    static constexpr int nin = 2, k0 = DOF * DOF, k1 = N * N, k2 = 0, kout = N * N;   \
    template <typename T>                                                             \
    C10_HOST_DEVICE static void apply(const T* g, const T* a, const T*, T* out) {     \
      Jet<T, READ> xj[READ], yj[DOF * DOF];                                           \
      jet_seed<READ>(a, xj);                                                          \
      FN(xj, yj);                                                                     \
      jet_pullback<READ, DOF * DOF>(g, yj, out);                                      \
      for (int i = READ; i < N * N; ++i) out[i] = T(0);                               \
      mark<READ>(out, nonfinite<READ>(a));                                            \
    }                                                                                 \
  };
TORCHLIE_ADJOINT_OPS(So2, so2_adjoint, 2, 4, 1)
TORCHLIE_ADJOINT_OPS(So3, so3_adjoint, 3, 9, 3)
TORCHLIE_ADJOINT_OPS(Se2, se2_adjoint, 3, 6, 3)
TORCHLIE_ADJOINT_OPS(Se3, se3_adjoint, 4, 12, 6)
TORCHLIE_ADJOINT_OPS(Sim3, sim3_adjoint, 4, 12, 7)

// ------------------------------------------------------------------------------------------------
// Rotation → quaternion [w, x, y, z], w ≥ 0 (so3.to_quaternion: Shepperd's method, branch-free, eq. 40): of the
// four candidates the one whose pivot t_k (4w², 4x², 4y², 4z²) is largest (the first of equals, as argmax),
// scaled by 0.5/√max(t_k, ¼), then negated if its w < 0
// ------------------------------------------------------------------------------------------------
template <typename T>
C10_HOST_DEVICE inline void so3_to_quaternion(const T* R, T* q) {
  const T r00 = R[0], r01 = R[1], r02 = R[2], r10 = R[3], r11 = R[4], r12 = R[5], r20 = R[6], r21 = R[7], r22 = R[8];
  const T t[4] = {T(1) + r00 + r11 + r22, T(1) + r00 - r11 - r22, T(1) - r00 + r11 - r22, T(1) - r00 - r11 + r22};
  const T cand[4][4] = {{t[0], r21 - r12, r02 - r20, r10 - r01},
                        {r21 - r12, t[1], r01 + r10, r02 + r20},
                        {r02 - r20, r01 + r10, t[2], r12 + r21},
                        {r10 - r01, r02 + r20, r12 + r21, t[3]}};
  T best = t[0];
  T c[4] = {cand[0][0], cand[0][1], cand[0][2], cand[0][3]};
  for (int k = 1; k < 4; ++k) {
    const auto better = t[k] > best;
    best = select(better, t[k], best);
    for (int i = 0; i < 4; ++i) c[i] = select(better, cand[k][i], c[i]);
  }
  // clamp_min(¼): the pivot is ≥ 1 on the group; at t = ¼ exactly the gradient passes, as torch.clamp_min's
  const T pivot = select(best < T(0.25), T(0.25), best);
  const T scale = T(0.5) / sqrt_(pivot);
  // the sign as a factor: GCC 12's -O3 (-ftree-loop-distribution) miscompiled select(flip, −q_i, q_i) in this
  // loop on double jets (every output got the derivative of the last)
  const T sign = select(c[0] * scale < T(0), T(-1), T(1)) * scale;
  for (int i = 0; i < 4; ++i) q[i] = c[i] * sign;
}

// ------------------------------------------------------------------------------------------------
// The group product, inverse and minus (torchlie/_group.py: rotation_group's matmul and transpose,
// _common.rigid_compose and rigid_inverse, Group._minus) of N×N matrices. SO(n) (Affine false): every
// entry. SE(n) and Sim(3)'s product (Affine true): homogeneous [[A, t], [0, 1]], of which they read the top
// N − 1 rows and write [[A1·A2, A1·t2 + t1], [0, 1]] and [[Aᵀ, −Aᵀt], [0, 1]] (A a rotation; Sim(3)'s inverse
// is Sim3Inverse below). The backward passes: X̄ = Ḡ·Yᵀ and Ȳ = Xᵀ·Ḡ over the entries read, and the transpose;
// the gradient of an unread last row stays 0.
// ------------------------------------------------------------------------------------------------
template <int N, bool Affine>
struct MatrixLayout {
  static constexpr int rows = Affine ? N - 1 : N;  // the rows read and written
  static constexpr int read = rows * N;           // the entries read: the leading ones, row-major
};

template <int N, bool Affine, typename T>
C10_HOST_DEVICE inline void compose_matrices(const T* X, const T* Y, T* Z) {
  constexpr int rows = MatrixLayout<N, Affine>::rows;
  for (int i = 0; i < rows; ++i)
    for (int j = 0; j < N; ++j) {
      T s = X[N * i] * Y[j];
      for (int k = 1; k < rows; ++k) s = s + X[N * i + k] * Y[N * k + j];
      Z[N * i + j] = (Affine && j == N - 1) ? s + X[N * i + N - 1] : s;
    }
  if (Affine)
    for (int j = 0; j < N; ++j) Z[N * (N - 1) + j] = T(j == N - 1 ? 1 : 0);
}

// out: X̄ (N×N), then Ȳ (N×N)
template <int N, bool Affine, typename T>
C10_HOST_DEVICE inline void compose_matrices_backward(const T* G, const T* X, const T* Y, T* out) {
  constexpr int rows = MatrixLayout<N, Affine>::rows;
  T* GX = out;
  T* GY = out + N * N;
  for (int i = 0; i < N * N; ++i) {
    GX[i] = T(0);
    GY[i] = T(0);
  }
  for (int i = 0; i < rows; ++i) {
    for (int k = 0; k < rows; ++k) {  // X̄_ik = Σ_j Ḡ_ij·Y_kj
      T s = G[N * i] * Y[N * k];
      for (int j = 1; j < N; ++j) s = s + G[N * i + j] * Y[N * k + j];
      GX[N * i + k] = s;
    }
    if (Affine) GX[N * i + N - 1] = G[N * i + N - 1];
  }
  for (int k = 0; k < rows; ++k)
    for (int j = 0; j < N; ++j) {  // Ȳ_kj = Σ_i X_ik·Ḡ_ij
      T s = X[k] * G[j];
      for (int i = 1; i < rows; ++i) s = s + X[N * i + k] * G[N * i + j];
      GY[N * k + j] = s;
    }
}

template <int N, bool Affine, typename T>
C10_HOST_DEVICE inline void inverse_matrix(const T* X, T* Z) {
  constexpr int n = MatrixLayout<N, Affine>::rows;
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) Z[N * i + j] = X[N * j + i];
  if (Affine) {
    for (int i = 0; i < n; ++i) {  // −Aᵀt
      T s = X[i] * X[N - 1];
      for (int k = 1; k < n; ++k) s = s + X[N * k + i] * X[N * k + N - 1];
      Z[N * i + N - 1] = -s;
    }
    for (int j = 0; j < N; ++j) Z[N * (N - 1) + j] = T(j == N - 1 ? 1 : 0);
  }
}

// [[Aᵀ, −Aᵀt]]: Ā = Ḡ_Aᵀ − t·ḡᵀ, t̄ = −A·ḡ (ḡ the gradient of the last column)
template <int N, bool Affine, typename T>
C10_HOST_DEVICE inline void inverse_matrix_backward(const T* G, const T* X, T* GX) {
  constexpr int n = MatrixLayout<N, Affine>::rows;
  for (int i = 0; i < N * N; ++i) GX[i] = T(0);
  for (int k = 0; k < n; ++k)
    for (int i = 0; i < n; ++i) GX[N * k + i] = Affine ? G[N * i + k] - X[N * k + N - 1] * G[N * i + N - 1] : G[N * i + k];
  if (Affine)
    for (int k = 0; k < n; ++k) {
      T s = X[N * k] * G[N - 1];
      for (int i = 1; i < n; ++i) s = s + X[N * k + i] * G[N * i + N - 1];
      GX[N * k + N - 1] = -s;
    }
}

// The action on points (rotation_group's mv, _common.rigid_act): y = A·p (+ t), p of the D = rows entries;
// backward Ā_ik = ḡ_i·p_k, t̄ = ḡ, p̄ = Aᵀ·ḡ (out: X̄ (N×N), then p̄ (D))
template <int N, bool Affine, typename T>
C10_HOST_DEVICE inline void act_matrix(const T* X, const T* p, T* y) {
  constexpr int n = MatrixLayout<N, Affine>::rows;
  for (int i = 0; i < n; ++i) {
    T s = X[N * i] * p[0];
    for (int k = 1; k < n; ++k) s = s + X[N * i + k] * p[k];
    y[i] = Affine ? s + X[N * i + N - 1] : s;
  }
}

template <int N, bool Affine, typename T>
C10_HOST_DEVICE inline void act_matrix_backward(const T* g, const T* X, const T* p, T* out) {
  constexpr int n = MatrixLayout<N, Affine>::rows;
  T* GX = out;
  T* gp = out + N * N;
  for (int i = 0; i < N * N; ++i) GX[i] = T(0);
  for (int i = 0; i < n; ++i) {
    for (int k = 0; k < n; ++k) GX[N * i + k] = g[i] * p[k];
    if (Affine) GX[N * i + N - 1] = g[i];
  }
  for (int k = 0; k < n; ++k) {
    T s = X[k] * g[0];
    for (int i = 1; i < n; ++i) s = s + X[N * i + k] * g[i];
    gp[k] = s;
  }
}

// The ops (the non-finite rule: every output entry marked by the entries read of every matrix input; every
// gradient entry read, by those of the inputs but the incoming gradient)
template <int N, bool Affine>
struct ComposeOp {
  static constexpr int nin = 2, k0 = N * N, k1 = N * N, k2 = 0, kout = N * N;
  template <typename T>
  C10_HOST_DEVICE static void apply(const T* a, const T* b, const T*, T* out) {
    constexpr int read = MatrixLayout<N, Affine>::read;
    compose_matrices<N, Affine>(a, b, out);
    mark<kout>(out, nonfinite<read>(a) + nonfinite<read>(b));
  }
};

template <int N, bool Affine>
struct ComposeBackwardOp {
  static constexpr int nin = 3, k0 = N * N, k1 = N * N, k2 = N * N, kout = 2 * N * N;
  template <typename T>
  C10_HOST_DEVICE static void apply(const T* g, const T* a, const T* b, T* out) {
    constexpr int read = MatrixLayout<N, Affine>::read;
    compose_matrices_backward<N, Affine>(g, a, b, out);
    const T p = nonfinite<read>(a) + nonfinite<read>(b);
    mark<read>(out, p);
    mark<read>(out + N * N, p);
  }
};

template <int N, bool Affine>
struct ActOp {
  static constexpr int D = MatrixLayout<N, Affine>::rows;
  static constexpr int nin = 2, k0 = N * N, k1 = D, k2 = 0, kout = D;
  template <typename T>
  C10_HOST_DEVICE static void apply(const T* a, const T* p, const T*, T* out) {
    act_matrix<N, Affine>(a, p, out);
    mark<kout>(out, nonfinite<MatrixLayout<N, Affine>::read>(a) + nonfinite<D>(p));
  }
};

template <int N, bool Affine>
struct ActBackwardOp {
  static constexpr int D = MatrixLayout<N, Affine>::rows;
  static constexpr int nin = 3, k0 = D, k1 = N * N, k2 = D, kout = N * N + D;
  template <typename T>
  C10_HOST_DEVICE static void apply(const T* g, const T* a, const T* p, T* out) {
    constexpr int read = MatrixLayout<N, Affine>::read;
    act_matrix_backward<N, Affine>(g, a, p, out);
    const T m = nonfinite<read>(a) + nonfinite<D>(p);
    mark<read>(out, m);
    mark<D>(out + N * N, m);
  }
};

// The inverses the ops below take: the transpose or the rigid inverse (above), or Sim(3)'s.
template <int N, bool Affine>
struct MatrixInverse {
  template <typename T>
  C10_HOST_DEVICE static void forward(const T* X, T* Z) { inverse_matrix<N, Affine>(X, Z); }
  template <typename T>
  C10_HOST_DEVICE static void backward(const T* G, const T* X, T* GX) { inverse_matrix_backward<N, Affine>(G, X, GX); }
};

// Sim(3) (torchlie/sim3.py: _inverse): [[M, t], [0, 1]]⁻¹ = [[M⁻¹, −M⁻¹·t], [0, 1]] with M⁻¹ = Mᵀ/s² for the
// block M = s·R, s² = ‖M‖²_F/3; the backward pass on jets seeded with the 12 entries read (the top rows).
template <typename T>
C10_HOST_DEVICE inline void sim3_inverse(const T* X, T* Z) {
  T s2 = T(0);
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) s2 = s2 + X[4 * i + j] * X[4 * i + j];
  s2 = s2 / T(3);
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) Z[4 * i + j] = X[4 * j + i] / s2;
  for (int i = 0; i < 3; ++i) Z[4 * i + 3] = -(Z[4 * i] * X[3] + Z[4 * i + 1] * X[7] + Z[4 * i + 2] * X[11]);
  for (int j = 0; j < 4; ++j) Z[12 + j] = T(j == 3 ? 1 : 0);
}

struct Sim3Inverse {
  template <typename T>
  C10_HOST_DEVICE static void forward(const T* X, T* Z) { sim3_inverse(X, Z); }
  template <typename T>
  C10_HOST_DEVICE static void backward(const T* G, const T* X, T* GX) {
    Jet<T, 12> xj[12], zj[16];  // sim3_inverse reads the top rows only
    jet_seed<12>(X, xj);
    sim3_inverse(xj, zj);
    jet_pullback<12, 16>(G, zj, GX);
    for (int i = 12; i < 16; ++i) GX[i] = T(0);
  }
};

template <int N, bool Affine, typename Inverse = MatrixInverse<N, Affine>>
struct InverseOp {
  static constexpr int nin = 1, k0 = N * N, k1 = 0, k2 = 0, kout = N * N;
  template <typename T>
  C10_HOST_DEVICE static void apply(const T* a, const T*, const T*, T* out) {
    Inverse::forward(a, out);
    mark<kout>(out, nonfinite<MatrixLayout<N, Affine>::read>(a));
  }
};

template <int N, bool Affine, typename Inverse = MatrixInverse<N, Affine>>
struct InverseBackwardOp {
  static constexpr int nin = 2, k0 = N * N, k1 = N * N, k2 = 0, kout = N * N;
  template <typename T>
  C10_HOST_DEVICE static void apply(const T* g, const T* a, const T*, T* out) {
    constexpr int read = MatrixLayout<N, Affine>::read;
    Inverse::backward(g, a, out);
    mark<read>(out, nonfinite<read>(a));
  }
};

// minus(Y, X) = log(X⁻¹·Y) with the group's log op (lie.h: Grp##Log) and, backward, its log_backward op; out:
// the tangent, and backward Ȳ then X̄ (N×N each)
template <int N, bool Affine, int DOF, typename Log, typename Inverse = MatrixInverse<N, Affine>>
struct MinusOp {
  static constexpr int nin = 2, k0 = N * N, k1 = N * N, k2 = 0, kout = DOF;
  template <typename T>
  C10_HOST_DEVICE static void apply(const T* Y, const T* X, const T*, T* out) {
    constexpr int read = MatrixLayout<N, Affine>::read;
    T Xi[N * N], M[N * N];
    Inverse::forward(X, Xi);
    compose_matrices<N, Affine>(Xi, Y, M);
    Log::template apply<T>(M, nullptr, nullptr, out);
    mark<DOF>(out, nonfinite<read>(Y) + nonfinite<read>(X));
  }
};

template <int N, bool Affine, int DOF, typename Log, typename LogBackward, typename Inverse = MatrixInverse<N, Affine>>
struct MinusBackwardOp {
  static constexpr int nin = 3, k0 = DOF, k1 = N * N, k2 = N * N, kout = 2 * N * N;
  template <typename T>
  C10_HOST_DEVICE static void apply(const T* g, const T* Y, const T* X, T* out) {
    constexpr int read = MatrixLayout<N, Affine>::read;
    T Xi[N * N], M[N * N], xi[DOF], GM[N * N], both[2 * N * N];
    Inverse::forward(X, Xi);
    compose_matrices<N, Affine>(Xi, Y, M);
    Log::template apply<T>(M, nullptr, nullptr, xi);
    LogBackward::template apply<T>(g, M, xi, GM);
    compose_matrices_backward<N, Affine>(GM, Xi, Y, both);  // the gradients of X⁻¹ and of Y
    for (int i = 0; i < N * N; ++i) out[i] = both[N * N + i];
    Inverse::backward(both, X, out + N * N);
    const T p = nonfinite<read>(Y) + nonfinite<read>(X);
    mark<read>(out, p);
    mark<read>(out + N * N, p);
  }
};

// plus(X, δ) = X·exp(δ) (torchlie/_group.py: Group._plus) with the group's exp op (lie.h: Grp##Exp) and, backward,
// the product's backward and exp_backward; out: the product, and backward X̄ (N×N) then δ̄ (DOF)
template <int N, bool Affine, int DOF, typename Exp>
struct PlusOp {
  static constexpr int nin = 2, k0 = N * N, k1 = DOF, k2 = 0, kout = N * N;
  template <typename T>
  C10_HOST_DEVICE static void apply(const T* X, const T* delta, const T*, T* out) {
    T E[N * N];
    Exp::template apply<T>(delta, nullptr, nullptr, E);
    compose_matrices<N, Affine>(X, E, out);
    mark<kout>(out, nonfinite<MatrixLayout<N, Affine>::read>(X) + nonfinite<DOF>(delta));
  }
};

template <int N, bool Affine, int DOF, typename Exp, typename ExpBackward>
struct PlusBackwardOp {
  static constexpr int nin = 3, k0 = N * N, k1 = N * N, k2 = DOF, kout = N * N + DOF;
  template <typename T>
  C10_HOST_DEVICE static void apply(const T* g, const T* X, const T* delta, T* out) {
    constexpr int read = MatrixLayout<N, Affine>::read;
    T E[N * N], both[2 * N * N];
    Exp::template apply<T>(delta, nullptr, nullptr, E);
    compose_matrices_backward<N, Affine>(g, X, E, both);  // the gradients of X and of exp(δ)
    for (int i = 0; i < N * N; ++i) out[i] = both[i];
    ExpBackward::template apply<T>(both + N * N, delta, nullptr, out + N * N);
    const T p = nonfinite<read>(X) + nonfinite<DOF>(delta);
    mark<read>(out, p);
    mark<DOF>(out + N * N, p);
  }
};

// ------------------------------------------------------------------------------------------------
// The left Jacobians Jl(ξ) = Jr(−ξ), Jl(ξ)⁻¹ = Jr(−ξ)⁻¹ (docs/theory.md eq. 2): the right ones at the negated
// tangent, in one pass (torchlie/_group.py: the element ops <g>_jac_left, <g>_jac_left_inv)
// ------------------------------------------------------------------------------------------------
#define TORCHLIE_AT_MINUS(FN, RIGHT, DOF)                                          \
  template <typename T>                                                          \
  C10_HOST_DEVICE inline void FN(const T* x, T* J) {                             \
    T m[DOF];                                                                    \
    for (int k = 0; k < DOF; ++k) m[k] = -x[k];                                  \
    RIGHT(m, J);                                                                 \
  }
#define TORCHLIE_LEFT_JACOBIANS(grp, DOF)                         \
  TORCHLIE_AT_MINUS(grp##_jac_left, grp##_jac_right, DOF)         \
  TORCHLIE_AT_MINUS(grp##_jac_left_inv, grp##_jac_right_inv, DOF)
TORCHLIE_LEFT_JACOBIANS(so2, 1)
TORCHLIE_LEFT_JACOBIANS(so3, 3)
TORCHLIE_LEFT_JACOBIANS(se2, 3)
TORCHLIE_LEFT_JACOBIANS(se3, 6)
TORCHLIE_LEFT_JACOBIANS(sim3, 7)

// ------------------------------------------------------------------------------------------------
// Backward passes: the forward formula on jets seeded with the inputs (jet.h)
// ------------------------------------------------------------------------------------------------
#define TORCHLIE_JET_BACKWARD(FN, KIN, KOUT)                                        \
  template <typename T>                                                             \
  C10_HOST_DEVICE inline void FN##_backward(const T* G, const T* x, T* gx) {        \
    Jet<T, KIN> xj[KIN], yj[KOUT];                                                   \
    jet_seed<KIN>(x, xj);                                                            \
    FN(xj, yj);                                                                      \
    jet_pullback<KIN, KOUT>(G, yj, gx);                                              \
  }

TORCHLIE_JET_BACKWARD(so2_jac_right, 1, 1)
TORCHLIE_JET_BACKWARD(so2_jac_right_inv, 1, 1)
TORCHLIE_JET_BACKWARD(so3_jac_right, 3, 9)
TORCHLIE_JET_BACKWARD(so3_jac_right_inv, 3, 9)
TORCHLIE_JET_BACKWARD(se2_jac_right, 3, 9)
TORCHLIE_JET_BACKWARD(se2_jac_right_inv, 3, 9)
TORCHLIE_JET_BACKWARD(so2_jac_left, 1, 1)
TORCHLIE_JET_BACKWARD(so2_jac_left_inv, 1, 1)
TORCHLIE_JET_BACKWARD(so3_jac_left, 3, 9)
TORCHLIE_JET_BACKWARD(so3_jac_left_inv, 3, 9)
TORCHLIE_JET_BACKWARD(se2_jac_left, 3, 9)
TORCHLIE_JET_BACKWARD(se2_jac_left_inv, 3, 9)
TORCHLIE_JET_BACKWARD(so3_to_quaternion, 9, 4)

// SE(3)'s Jacobians by blocks: the cotangents of the blocks Jr(φ) (or Jr(φ)⁻¹) and Q(−ρ, −φ) from G's blocks in
// plain arithmetic, then Jr(φ)'s backward on jets of φ and Q's in closed form, rather than the whole 6×6 matrix,
// its zeros and its repeated block on jets of all six entries of ξ.
//
// The gradients (ga, gb) of ⟨G, Q(a, b)⟩ (lie.h's se3_Q; P = b^, R = a^, coefficients C, E, F of s = |b|²): the
// cotangent of each factor of each product, d⟨G, X₁⋯Xₙ⟩/dXᵢ = (X₁⋯Xᵢ₋₁)ᵀ·G·(Xᵢ₊₁⋯Xₙ)ᵀ, with Pᵀ = −P and Rᵀ = −R
// (so (RP)ᵀ = PR, (PRP)ᵀ = −PRP, (PPR)ᵀ = −RPP), summed into gR and gP, whose skew parts are ga = skew3_dual(gR)
// and the matrix part of gb = skew3_dual(gP); the coefficients add 2b·(C'·⟨G, ∂Q/∂C⟩ + E'·… + F'·…), their
// derivatives in s from Coefs on a jet of s
template <typename T>
C10_HOST_DEVICE inline void se3_Q_backward(const T* G, const T* a, const T* b, T* ga, T* gb) {
  Jet<T, 1> s;
  s.v = norm2(b);
  s.d[0] = T(1);
  const Coefs<Jet<T, 1>> k(s);
  const Jet<T, 1> Cj = k.C(), Ej = k.E(), Fj = k.F();
  const T C = Cj.v, E = Ej.v, F = Fj.v;
  const Se3QProducts<T> m(a, b);
  const T *P = m.P, *R = m.R, *PR = m.PR, *RP = m.RP, *PRP = m.PRP, *PPR = m.PPR, *RPP = m.RPP;
  // R's cotangent
  T PG[9], GP[9], PGP[9], PPG[9], GPP[9], PGPP[9], PPGP[9], gR[9];
  matmul3(P, G, PG);
  matmul3(G, P, GP);
  matmul3(PG, P, PGP);
  matmul3(P, PG, PPG);
  matmul3(GP, P, GPP);
  matmul3(PGP, P, PGPP);
  matmul3(P, PGP, PPGP);
  for (int i = 0; i < 9; ++i)
    gR[i] = T(0.5) * G[i] + C * (PGP[i] - PG[i] - GP[i]) + E * (PPG[i] + GPP[i] - T(3) * PGP[i]) -
            F * (PGPP[i] + PPGP[i]);
  skew3_dual(gR, ga);
  // P's cotangent
  T GR[9], RG[9], GPR[9], RPG[9], GRP[9], PGR[9], RGP[9], PRG[9], GPPR[9], RPGP[9], PRPG[9], GPRP[9], PGPR[9],
      RPPG[9], gP[9];
  matmul3(G, R, GR);
  matmul3(R, G, RG);
  matmul3(G, PR, GPR);
  matmul3(RP, G, RPG);
  matmul3(G, RP, GRP);
  matmul3(PG, R, PGR);
  matmul3(RG, P, RGP);
  matmul3(PR, G, PRG);
  matmul3(G, PPR, GPPR);
  matmul3(RPG, P, RPGP);
  matmul3(PRP, G, PRPG);
  matmul3(G, PRP, GPRP);
  matmul3(PG, PR, PGPR);
  matmul3(RPP, G, RPPG);
  for (int i = 0; i < 9; ++i)
    gP[i] = C * (GPR[i] + RPG[i] - GR[i] - RG[i]) +
            E * (GRP[i] + PGR[i] + RGP[i] + PRG[i] - T(3) * (GPR[i] + RPG[i])) -
            F * (GPPR[i] + RPGP[i] + PRPG[i] + GPRP[i] + PGPR[i] + RPPG[i]);
  skew3_dual(gP, gb);
  // the coefficients: ⟨G, PRP·P⟩ = −⟨G·P, PRP⟩ and ⟨G, P·PRP⟩ = −⟨P·G, PRP⟩
  T sC = T(0), sE = T(0), sF = T(0);
  for (int i = 0; i < 9; ++i) {
    sC = sC + G[i] * (PR[i] + RP[i] + PRP[i]);
    sE = sE + G[i] * (PPR[i] + RPP[i] - T(3) * PRP[i]);
    sF = sF - (GP[i] + PG[i]) * PRP[i];
  }
  const T ds = T(2) * (Cj.d[0] * sC + Ej.d[0] * sE + Fj.d[0] * sF);
  for (int i = 0; i < 3; ++i) gb[i] = gb[i] + ds * b[i];
}

// ⟨Gq, Q(−ρ, −φ)⟩'s gradient in ξ = [ρ, φ]
template <typename T>
C10_HOST_DEVICE inline void se3_q_at_minus_backward(const T* Gq, const T* xi, T* gx) {
  const T mrho[3] = {-xi[0], -xi[1], -xi[2]}, mphi[3] = {-xi[3], -xi[4], -xi[5]};
  T ga[3], gb[3];
  se3_Q_backward(Gq, mrho, mphi, ga, gb);
  for (int i = 0; i < 3; ++i) {
    gx[i] = -ga[i];
    gx[3 + i] = -gb[i];
  }
}

// G's blocks: Gd = G₁₁ + G₂₂ (the diagonal blocks hold one matrix), Gu = G₁₂
template <typename T>
C10_HOST_DEVICE inline void se3_jacobian_cotangents(const T* G, T* Gd, T* Gu) {
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) {
      Gd[3 * i + j] = G[6 * i + j] + G[6 * (i + 3) + 3 + j];
      Gu[3 * i + j] = G[6 * i + 3 + j];
    }
}

template <typename T>
C10_HOST_DEVICE inline void se3_jac_right_backward(const T* G, const T* xi, T* gx) {
  T Gd[9], Gq[9], g_phi[3];
  se3_jacobian_cotangents(G, Gd, Gq);
  se3_q_at_minus_backward(Gq, xi, gx);
  so3_jac_right_backward(Gd, xi + 3, g_phi);
  for (int k = 0; k < 3; ++k) gx[3 + k] = gx[3 + k] + g_phi[k];
}

// upper = −Ji·Q·Ji: its cotangent Gu gives Q the cotangent −Jiᵀ·Gu·Jiᵀ and Ji −(Gu·(Q·Ji)ᵀ + (Ji·Q)ᵀ·Gu)
template <typename T>
C10_HOST_DEVICE inline void se3_jac_right_inv_backward(const T* G, const T* xi, T* gx) {
  const T* phi = xi + 3;
  const Coefs<T> k(norm2(phi));
  T Ji[9], Q[9], JiQ[9], QJi[9], Gd[9], Gu[9], JtG[9], GdJ[9], Gq[9], g_phi[3];
  so3_jacobian_form(phi, T(0.5), k.D(), Ji, 3);
  se3_q_at_minus(xi, k, Q);
  matmul3(Ji, Q, JiQ);
  matmul3(Q, Ji, QJi);
  se3_jacobian_cotangents(G, Gd, Gu);
  tmatmul3(Ji, 3, Gu, 3, JtG);
  tmatmul3(JiQ, 3, Gu, 3, GdJ);
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) {
      T q = T(0), d = GdJ[3 * i + j];
      for (int b = 0; b < 3; ++b) {
        q = q + JtG[3 * i + b] * Ji[3 * j + b];
        d = d + Gu[3 * i + b] * QJi[3 * j + b];
      }
      Gq[3 * i + j] = -q;
      Gd[3 * i + j] = Gd[3 * i + j] - d;
    }
  se3_q_at_minus_backward(Gq, xi, gx);
  so3_jac_right_inv_backward(Gd, phi, g_phi);
  for (int k2 = 0; k2 < 3; ++k2) gx[3 + k2] = gx[3 + k2] + g_phi[k2];
}

// Jl(ξ) = Jr(−ξ): the backward of the right map at −ξ, negated
#define TORCHLIE_AT_MINUS_BACKWARD(FN, RIGHT, DOF)                                      \
  template <typename T>                                                               \
  C10_HOST_DEVICE inline void FN##_backward(const T* G, const T* x, T* gx) {           \
    T m[DOF];                                                                         \
    for (int k = 0; k < DOF; ++k) m[k] = -x[k];                                       \
    RIGHT##_backward(G, m, gx);                                                       \
    for (int k = 0; k < DOF; ++k) gx[k] = -gx[k];                                     \
  }
TORCHLIE_AT_MINUS_BACKWARD(se3_jac_left, se3_jac_right, 6)
TORCHLIE_AT_MINUS_BACKWARD(se3_jac_left_inv, se3_jac_right_inv, 6)

// ------------------------------------------------------------------------------------------------
// Sim(3)'s Jacobians' backward passes in closed form (docs/theory.md eq. 27d: the forward formulas above,
// sim3_jac_right and sim3_jac_right_inv, differentiated by hand), rather than all 49 outputs on jets of the 7
// tangent entries.
// The products with R = exp(φ), Jr(φ)^{±1} and W^{±1} pass their cotangents to their factors; R's and
// Jr(φ)^{±1}'s go through SO(3)'s backward passes; the polynomials in ρ and φ of W, ∂(Wρ)/∂φ and (∂W/∂σ)·ρ are
// differentiated below with their coefficients held; and the coefficients, which depend on σ and θ² = |φ|²
// alone, take their derivatives from Sim3W (and Sim3WInv) on jets of (σ, θ²).
// ------------------------------------------------------------------------------------------------
// The cotangents of Sim3W's coefficients (and of W⁻¹'s α, β, γ, in a, b, c)
template <typename T>
struct Sim3WBar {
  T a, b, c, da, b_s, c_s, b_sigma, c_sigma;
  C10_HOST_DEVICE Sim3WBar()
      : a(T(0)), b(T(0)), c(T(0)), da(T(0)), b_s(T(0)), c_s(T(0)), b_sigma(T(0)), c_sigma(T(0)) {}
};

// Sim3W's coefficients and their derivatives in σ (d[0]) and θ² (d[1])
template <typename T>
C10_HOST_DEVICE inline Sim3W<Jet<T, 2>> sim3_w_jets(T sigma, T s) {
  Jet<T, 2> sj(sigma), tj(s);
  sj.d[0] = T(1);
  tj.d[1] = T(1);
  return Sim3W<Jet<T, 2>>(sj, Coefs<Jet<T, 2>>(tj), true);
}

template <typename T>
C10_HOST_DEVICE inline Sim3W<T> sim3_w_values(const Sim3W<Jet<T, 2>>& j) {
  Sim3W<T> w;
  w.E = j.E.v; w.a = j.a.v; w.b = j.b.v; w.c = j.c.v;
  w.da = j.da.v; w.b_s = j.b_s.v; w.c_s = j.c_s.v; w.b_sigma = j.b_sigma.v; w.c_sigma = j.c_sigma.v;
  return w;
}

// The chain rule through coefficients of (σ, θ²) with cotangent derivative d = (Σ_k c̄_k·∂c_k/∂σ, Σ_k c̄_k·∂c_k/∂θ²):
// adds d[0] to *g_sigma and 2·d[1]·φ to g_phi
template <typename T>
C10_HOST_DEVICE inline void sim3_coefficients_chain(const T* d, const T* phi, T* g_phi, T* g_sigma) {
  *g_sigma = *g_sigma + d[0];
  for (int i = 0; i < 3; ++i) g_phi[i] = g_phi[i] + T(2) * d[1] * phi[i];
}

// ... for Sim3W's coefficients
template <typename T>
C10_HOST_DEVICE inline void sim3_w_bar_chain(const Sim3W<Jet<T, 2>>& j, const Sim3WBar<T>& wb, const T* phi,
                                             T* g_phi, T* g_sigma) {
  T d[2];
  for (int k = 0; k < 2; ++k)
    d[k] = wb.a * j.a.d[k] + wb.b * j.b.d[k] + wb.c * j.c.d[k] + wb.da * j.da.d[k] + wb.b_s * j.b_s.d[k] +
           wb.c_s * j.c_s.d[k] + wb.b_sigma * j.b_sigma.d[k] + wb.c_sigma * j.c_sigma.d[k];
  sim3_coefficients_chain(d, phi, g_phi, g_sigma);
}

// ⟨G, a·I + b·φ^ + c·φ^²⟩ (sim3_w_matrix), with φ^² = φφᵀ − θ²I: adds its gradient in φ to g_phi (a does
// not enter it) and in (a, b, c) to the cotangents *ga, *gb, *gc
template <typename T>
C10_HOST_DEVICE inline void sim3_w_matrix_backward(const T* G, const T* phi, T b, T c, T* g_phi, T* ga, T* gb,
                                                   T* gc) {
  T v[3], Gp[3], Gtp[3];
  skew3_dual(G, v);  // ⟨G, φ^⟩ = φ·v
  mv3(G, phi, Gp);
  tmv3(G, phi, Gtp);
  const T tr = G[0] + G[4] + G[8];
  *ga = *ga + tr;
  *gb = *gb + dot3(phi, v);
  *gc = *gc + dot3(phi, Gp) - norm2(phi) * tr;
  for (int i = 0; i < 3; ++i) g_phi[i] = g_phi[i] + b * v[i] + c * (Gp[i] + Gtp[i] - T(2) * tr * phi[i]);
}

// ⟨G, ∂(Wρ)/∂φ⟩ + g·((∂W/∂σ)·ρ) (sim3_w_derivatives), with pr = φ×ρ, ppr = φ×(φ×ρ) = (φ·ρ)φ − θ²ρ, u = G·φ:
//   −b·ρ·v(G) + c·((φ·ρ)·tr G + φᵀGρ − 2ρᵀGφ) + 2b_s·pr·u + 2c_s·ppr·u + a'·g·ρ + b_σ·g·pr + c_σ·g·ppr;
// adds its gradients in ρ and φ to g_rho and g_phi and in the coefficients to wb
template <typename T>
C10_HOST_DEVICE inline void sim3_w_derivatives_backward(const T* G, const T* g, const T* rho, const T* phi,
                                                        const Sim3W<T>& w, T* g_rho, T* g_phi, Sim3WBar<T>& wb) {
  T pr[3], ppr[3], v[3], u[3], Gtp[3], Gr[3], Gtr[3], Gtpr[3], Gtppr[3], ux[3], ru[3], gx[3], rg[3];
  cross(phi, rho, pr);
  cross(phi, pr, ppr);
  skew3_dual(G, v);
  mv3(G, phi, u);
  mv3(G, rho, Gr);
  tmv3(G, phi, Gtp);
  tmv3(G, rho, Gtr);
  tmv3(G, pr, Gtpr);
  tmv3(G, ppr, Gtppr);
  cross(u, phi, ux);   // ∂(pr·u)/∂ρ
  cross(rho, u, ru);   // ∂(pr·u)/∂φ with u held
  cross(g, phi, gx);   // ∂(g·pr)/∂ρ
  cross(rho, g, rg);   // ∂(g·pr)/∂φ
  const T tr = G[0] + G[4] + G[8], s = norm2(phi);
  const T phi_rho = dot3(phi, rho), phi_u = dot3(phi, u), rho_u = dot3(rho, u);
  const T g_rho_dot = dot3(g, rho), g_phi_dot = dot3(g, phi);
  wb.b = wb.b - dot3(rho, v);
  wb.c = wb.c + phi_rho * tr + dot3(phi, Gr) - T(2) * rho_u;
  wb.b_s = wb.b_s + T(2) * dot3(pr, u);
  wb.c_s = wb.c_s + T(2) * dot3(ppr, u);
  wb.da = wb.da + g_rho_dot;
  wb.b_sigma = wb.b_sigma + dot3(g, pr);
  wb.c_sigma = wb.c_sigma + dot3(g, ppr);
  const T bs2 = T(2) * w.b_s, cs2 = T(2) * w.c_s;
  for (int i = 0; i < 3; ++i) {
    g_rho[i] = g_rho[i] - w.b * v[i] + w.c * (tr * phi[i] + Gtp[i] - T(2) * u[i]) + bs2 * ux[i] +
               cs2 * (phi_u * phi[i] - s * u[i]) + w.da * g[i] + w.b_sigma * gx[i] +
               w.c_sigma * (g_phi_dot * phi[i] - s * g[i]);
    g_phi[i] = g_phi[i] + w.c * (tr * rho[i] + Gr[i] - T(2) * Gtr[i]) + bs2 * (ru[i] + Gtpr[i]) +
               cs2 * (phi_u * rho[i] + phi_rho * u[i] - T(2) * rho_u * phi[i] + Gtppr[i]) + w.b_sigma * rg[i] +
               w.c_sigma * (phi_rho * g[i] + g_phi_dot * rho[i] - T(2) * g_rho_dot * phi[i]);
  }
}

// The blocks of a 3×7 row-major top (the Jacobian's first rows): two 3×3 blocks and the last column
template <typename T>
C10_HOST_DEVICE inline void sim3_top_blocks(const T* top, T* B1, T* B2, T* b3) {
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) {
      B1[3 * i + j] = top[7 * i + j];
      B2[3 * i + j] = top[7 * i + 3 + j];
    }
    b3[i] = top[7 * i + 6];
  }
}

// The middle block of a 7×7 (the cotangent of Jr(φ)^{±1})
template <typename T>
C10_HOST_DEVICE inline void sim3_phi_block(const T* G, T* G_phi) {
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) G_phi[3 * i + j] = G[7 * (3 + i) + 3 + j];
}

// R̄ → φ̄: adds so3_exp_backward's Jr(φ)ᵀ·skew3_dual(Rᵀ·R̄) to g_phi
template <typename T>
C10_HOST_DEVICE inline void sim3_rotation_backward(const T* GR, const T* R, const T* phi, const Coefs<T>& k, T* g_phi) {
  T g[3];
  so3_exp_backward_at(GR, phi, R, k, g);
  for (int i = 0; i < 3; ++i) g_phi[i] = g_phi[i] + g[i];
}

// top = e^{−σ}Rᵀ·M with M = [W, ∂(Wρ)/∂φ, (∂W/∂σ)·ρ] (3×7): M's cotangent e^{−σ}R·Ḡ_top, R's e^{−σ}M·Ḡ_topᵀ,
// σ's −⟨Ḡ_top, top⟩; the block Jr(φ) by so3_jac_right_backward
template <typename T>
C10_HOST_DEVICE inline void sim3_jac_right_backward(const T* G, const T* xi, T* gx) {
  const T* rho = xi;
  const T* phi = xi + 3;
  const T sigma = xi[6], s = norm2(phi);
  const Coefs<T> k(s);
  const Sim3W<Jet<T, 2>> wj = sim3_w_jets(sigma, s);
  const Sim3W<T> w = sim3_w_values(wj);
  T R[9], M[21], W[9], D[9], ds[3];
  so3_exp_rs(phi, k, R, 3);
  sim3_w_matrix(w.a, w.b, w.c, phi, W);
  sim3_w_derivatives(rho, phi, w, D, ds);
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) {
      M[7 * i + j] = W[3 * i + j];
      M[7 * i + 3 + j] = D[3 * i + j];
    }
    M[7 * i + 6] = ds[i];
  }
  const T inv = exp_(-sigma);
  T GM[21], GR[9], G_phi[9];
  T f = T(0);
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 7; ++j) {
      GM[7 * i + j] = inv * (R[3 * i] * G[j] + R[3 * i + 1] * G[7 + j] + R[3 * i + 2] * G[14 + j]);
      f = f + GM[7 * i + j] * M[7 * i + j];
    }
  for (int i = 0; i < 3; ++i)
    for (int l = 0; l < 3; ++l) {
      T acc = T(0);
      for (int j = 0; j < 7; ++j) acc = acc + M[7 * i + j] * G[7 * l + j];
      GR[3 * i + l] = inv * acc;
    }
  T GW[9], GD[9], gs[3];
  sim3_top_blocks(GM, GW, GD, gs);
  sim3_phi_block(G, G_phi);
  T g_rho[3] = {T(0), T(0), T(0)}, g_phi[3], g_sigma = -f;
  so3_jac_right_backward(G_phi, phi, g_phi);
  sim3_rotation_backward(GR, R, phi, k, g_phi);
  Sim3WBar<T> wb;
  sim3_w_matrix_backward(GW, phi, w.b, w.c, g_phi, &wb.a, &wb.b, &wb.c);
  sim3_w_derivatives_backward(GD, gs, rho, phi, w, g_rho, g_phi, wb);
  sim3_w_bar_chain(wj, wb, phi, g_phi, &g_sigma);
  for (int i = 0; i < 3; ++i) {
    gx[i] = g_rho[i];
    gx[3 + i] = g_phi[i];
  }
  gx[6] = g_sigma;
}

// top = [E·W⁻¹R, −W⁻¹·D·Ji, −W⁻¹·ds] (D = ∂(Wρ)/∂φ, ds = (∂W/∂σ)·ρ, Ji = Jr(φ)⁻¹, also the middle block): the
// cotangents of W⁻¹ (E·Ḡ₁Rᵀ − Ḡ₂(D·Ji)ᵀ − ḡ₃dsᵀ), R (E·W⁻ᵀḠ₁), E (⟨Ḡ₁, W⁻¹R⟩), D (−W⁻ᵀḠ₂Jiᵀ), Ji
// (−(W⁻¹D)ᵀḠ₂ + Ḡ_φ) and ds (−W⁻ᵀḡ₃); W⁻¹'s α, β, γ from Sim3WInv on the same jets
template <typename T>
C10_HOST_DEVICE inline void sim3_jac_right_inv_backward(const T* G, const T* xi, T* gx) {
  const T* rho = xi;
  const T* phi = xi + 3;
  const T sigma = xi[6], s = norm2(phi);
  const Coefs<T> k(s);
  Jet<T, 2> tj(s);
  tj.d[1] = T(1);
  const Sim3W<Jet<T, 2>> wj = sim3_w_jets(sigma, s);
  const Sim3WInv<Jet<T, 2>> wij(wj, tj);
  const Sim3W<T> w = sim3_w_values(wj);
  const T E = w.E;
  T R[9], Wi[9], D[9], ds[3], Ji[9], WiD[9], DJi[9], G1[9], G2[9], g3[3], G_phi[9];
  so3_exp_rs(phi, k, R, 3);
  sim3_w_matrix(wij.alpha.v, wij.beta.v, wij.gamma.v, phi, Wi);
  sim3_w_derivatives(rho, phi, w, D, ds);
  so3_jacobian_form(phi, T(0.5), k.D(), Ji, 3);
  matmul3(Wi, D, WiD);
  matmul3(D, Ji, DJi);
  sim3_top_blocks(G, G1, G2, g3);
  sim3_phi_block(G, G_phi);
  T GWi[9], GR[9], GD[9], GJi[9], gds[3];
  T gE = T(0);
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) {
      T wi = T(0), r = T(0), d = T(0), ji = T(0), e = T(0);
      for (int l = 0; l < 3; ++l) {
        wi = wi + E * G1[3 * i + l] * R[3 * j + l] - G2[3 * i + l] * DJi[3 * j + l];
        r = r + Wi[3 * l + i] * G1[3 * l + j];
        d = d + Wi[3 * l + i] * G2[3 * l + j];  // (W⁻ᵀḠ₂)[i, j]; times Jiᵀ below
        ji = ji + WiD[3 * l + i] * G2[3 * l + j];
        e = e + Wi[3 * i + l] * R[3 * l + j];
      }
      GWi[3 * i + j] = wi - g3[i] * ds[j];
      GR[3 * i + j] = E * r;
      GD[3 * i + j] = d;
      GJi[3 * i + j] = G_phi[3 * i + j] - ji;
      gE = gE + G1[3 * i + j] * e;
    }
  T WtG2Jt[9];
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      WtG2Jt[3 * i + j] = -(GD[3 * i] * Ji[3 * j] + GD[3 * i + 1] * Ji[3 * j + 1] + GD[3 * i + 2] * Ji[3 * j + 2]);
  tmv3(Wi, g3, gds);
  for (int i = 0; i < 3; ++i) gds[i] = -gds[i];
  T g_rho[3] = {T(0), T(0), T(0)}, g_phi[3], g_sigma = gE * E;
  so3_jac_right_inv_backward(GJi, phi, g_phi);
  sim3_rotation_backward(GR, R, phi, k, g_phi);
  Sim3WBar<T> wb, wib;  // wib: W⁻¹'s α, β, γ in its a, b, c
  sim3_w_matrix_backward(GWi, phi, wij.beta.v, wij.gamma.v, g_phi, &wib.a, &wib.b, &wib.c);
  sim3_w_derivatives_backward(WtG2Jt, gds, rho, phi, w, g_rho, g_phi, wb);
  sim3_w_bar_chain(wj, wb, phi, g_phi, &g_sigma);
  T d[2];
  for (int k2 = 0; k2 < 2; ++k2) d[k2] = wib.a * wij.alpha.d[k2] + wib.b * wij.beta.d[k2] + wib.c * wij.gamma.d[k2];
  sim3_coefficients_chain(d, phi, g_phi, &g_sigma);
  for (int i = 0; i < 3; ++i) {
    gx[i] = g_rho[i];
    gx[3 + i] = g_phi[i];
  }
  gx[6] = g_sigma;
}
TORCHLIE_AT_MINUS_BACKWARD(sim3_jac_left, sim3_jac_right, 7)
TORCHLIE_AT_MINUS_BACKWARD(sim3_jac_left_inv, sim3_jac_right_inv, 7)

// ------------------------------------------------------------------------------------------------
// Op table (torchlie/_elementwise.py; the non-finite rule as for the rotation ops)
// ------------------------------------------------------------------------------------------------
TORCHLIE_EOP1(So2JacRightOp, so2_jac_right, 1, 1)
TORCHLIE_EOP2(So2JacRightBackwardOp, so2_jac_right_backward, 1, 1, 1, nonfinite<1>(b))
TORCHLIE_EOP1(So2JacRightInvOp, so2_jac_right_inv, 1, 1)
TORCHLIE_EOP2(So2JacRightInvBackwardOp, so2_jac_right_inv_backward, 1, 1, 1, nonfinite<1>(b))
TORCHLIE_EOP1(So3JacRightOp, so3_jac_right, 3, 9)
TORCHLIE_EOP2(So3JacRightBackwardOp, so3_jac_right_backward, 9, 3, 3, nonfinite<3>(b))
TORCHLIE_EOP1(So3JacRightInvOp, so3_jac_right_inv, 3, 9)
TORCHLIE_EOP2(So3JacRightInvBackwardOp, so3_jac_right_inv_backward, 9, 3, 3, nonfinite<3>(b))
TORCHLIE_EOP1(Se2JacRightOp, se2_jac_right, 3, 9)
TORCHLIE_EOP2(Se2JacRightBackwardOp, se2_jac_right_backward, 9, 3, 3, nonfinite<3>(b))
TORCHLIE_EOP1(Se2JacRightInvOp, se2_jac_right_inv, 3, 9)
TORCHLIE_EOP2(Se2JacRightInvBackwardOp, se2_jac_right_inv_backward, 9, 3, 3, nonfinite<3>(b))
TORCHLIE_EOP1(Se3JacRightOp, se3_jac_right, 6, 36)
TORCHLIE_EOP2(Se3JacRightBackwardOp, se3_jac_right_backward, 36, 6, 6, nonfinite<6>(b))
TORCHLIE_EOP1(Se3JacRightInvOp, se3_jac_right_inv, 6, 36)
TORCHLIE_EOP2(Se3JacRightInvBackwardOp, se3_jac_right_inv_backward, 36, 6, 6, nonfinite<6>(b))
TORCHLIE_EOP1(Sim3JacRightOp, sim3_jac_right, 7, 49)
TORCHLIE_EOP2(Sim3JacRightBackwardOp, sim3_jac_right_backward, 49, 7, 7, nonfinite<7>(b))
TORCHLIE_EOP1(Sim3JacRightInvOp, sim3_jac_right_inv, 7, 49)
TORCHLIE_EOP2(Sim3JacRightInvBackwardOp, sim3_jac_right_inv_backward, 49, 7, 7, nonfinite<7>(b))
TORCHLIE_EOP1(So2JacLeftOp, so2_jac_left, 1, 1)
TORCHLIE_EOP2(So2JacLeftBackwardOp, so2_jac_left_backward, 1, 1, 1, nonfinite<1>(b))
TORCHLIE_EOP1(So2JacLeftInvOp, so2_jac_left_inv, 1, 1)
TORCHLIE_EOP2(So2JacLeftInvBackwardOp, so2_jac_left_inv_backward, 1, 1, 1, nonfinite<1>(b))
TORCHLIE_EOP1(So3JacLeftOp, so3_jac_left, 3, 9)
TORCHLIE_EOP2(So3JacLeftBackwardOp, so3_jac_left_backward, 9, 3, 3, nonfinite<3>(b))
TORCHLIE_EOP1(So3JacLeftInvOp, so3_jac_left_inv, 3, 9)
TORCHLIE_EOP2(So3JacLeftInvBackwardOp, so3_jac_left_inv_backward, 9, 3, 3, nonfinite<3>(b))
TORCHLIE_EOP1(Se2JacLeftOp, se2_jac_left, 3, 9)
TORCHLIE_EOP2(Se2JacLeftBackwardOp, se2_jac_left_backward, 9, 3, 3, nonfinite<3>(b))
TORCHLIE_EOP1(Se2JacLeftInvOp, se2_jac_left_inv, 3, 9)
TORCHLIE_EOP2(Se2JacLeftInvBackwardOp, se2_jac_left_inv_backward, 9, 3, 3, nonfinite<3>(b))
TORCHLIE_EOP1(Se3JacLeftOp, se3_jac_left, 6, 36)
TORCHLIE_EOP2(Se3JacLeftBackwardOp, se3_jac_left_backward, 36, 6, 6, nonfinite<6>(b))
TORCHLIE_EOP1(Se3JacLeftInvOp, se3_jac_left_inv, 6, 36)
TORCHLIE_EOP2(Se3JacLeftInvBackwardOp, se3_jac_left_inv_backward, 36, 6, 6, nonfinite<6>(b))
TORCHLIE_EOP1(Sim3JacLeftOp, sim3_jac_left, 7, 49)
TORCHLIE_EOP2(Sim3JacLeftBackwardOp, sim3_jac_left_backward, 49, 7, 7, nonfinite<7>(b))
TORCHLIE_EOP1(Sim3JacLeftInvOp, sim3_jac_left_inv, 7, 49)
TORCHLIE_EOP2(Sim3JacLeftInvBackwardOp, sim3_jac_left_inv_backward, 49, 7, 7, nonfinite<7>(b))
TORCHLIE_EOP1(So3ToQuaternionOp, so3_to_quaternion, 9, 4)
TORCHLIE_EOP2(So3ToQuaternionBackwardOp, so3_to_quaternion_backward, 4, 9, 9, nonfinite<9>(b))

// the products and actions of every group: SO(2), SO(3) plain; SE(2), SE(3), Sim(3) homogeneous (Sim(3)'s
// inverse and minus take its own inverse)
#define TORCHLIE_PRODUCT_OPS(Grp, Name, N, Affine, DOF)                                         \
  using Name##ComposeOp = ComposeOp<N, Affine>;                                                 \
  using Name##ComposeBackwardOp = ComposeBackwardOp<N, Affine>;                                 \
  using Name##ActOp = ActOp<N, Affine>;                                                         \
  using Name##ActBackwardOp = ActBackwardOp<N, Affine>;                                         \
  using Name##InverseOp = InverseOp<N, Affine>;                                                 \
  using Name##InverseBackwardOp = InverseBackwardOp<N, Affine>;                                 \
  using Name##MinusOp = MinusOp<N, Affine, DOF, Grp##Log>;                                      \
  using Name##MinusBackwardOp = MinusBackwardOp<N, Affine, DOF, Grp##Log, Grp##LogBackward>;  \
  using Name##PlusOp = PlusOp<N, Affine, DOF, Grp##Exp>;                                        \
  using Name##PlusBackwardOp = PlusBackwardOp<N, Affine, DOF, Grp##Exp, Grp##ExpBackward>;
TORCHLIE_PRODUCT_OPS(SO2, So2, 2, false, 1)
TORCHLIE_PRODUCT_OPS(SO3, So3, 3, false, 3)
TORCHLIE_PRODUCT_OPS(SE2, Se2, 3, true, 3)
TORCHLIE_PRODUCT_OPS(SE3, Se3, 4, true, 6)
using Sim3ComposeOp = ComposeOp<4, true>;
using Sim3ComposeBackwardOp = ComposeBackwardOp<4, true>;
using Sim3ActOp = ActOp<4, true>;
using Sim3ActBackwardOp = ActBackwardOp<4, true>;
using Sim3InverseOp = InverseOp<4, true, Sim3Inverse>;
using Sim3InverseBackwardOp = InverseBackwardOp<4, true, Sim3Inverse>;
using Sim3MinusOp = MinusOp<4, true, 7, SIM3Log, Sim3Inverse>;
using Sim3MinusBackwardOp = MinusBackwardOp<4, true, 7, SIM3Log, SIM3LogBackward, Sim3Inverse>;
using Sim3PlusOp = PlusOp<4, true, 7, SIM3Exp>;
using Sim3PlusBackwardOp = PlusBackwardOp<4, true, 7, SIM3Exp, SIM3ExpBackward>;

// ------------------------------------------------------------------------------------------------
// Forward-mode derivatives of exp and log (the ops <g>_exp_jvp, <g>_log_jvp, which torch.func and forward-mode
// AD run: torchlie/_transforms.py). Their Python references are the Python backend's exp_jvp and log_jvp
// (torchlie/_common.py: exp_log_functions, docs/theory.md eqs. 29-32).
//   exp_jvp(x, t) = dX: exp on the jets x + t·ε (csrc/jet.h: JvpOp), the derivative of the same branch-free
//   formula (one pass).
//   log_jvp(X, ξ, dX) = dξ = J·dX, where J is the Jacobian whose transpose log_backward applies: row k of J
//   is log_backward(e_k, X, ξ), so the jvp is the exact adjoint of the backward pass (DOF passes of it). It
//   reads the READ entries of dX that log reads (not the constant last row of a homogeneous matrix).
// ------------------------------------------------------------------------------------------------
template <typename LogBackward, int DOF, int NN, int READ>
struct LogJvpOp {
  static constexpr int nin = 3, k0 = NN, k1 = DOF, k2 = NN, kout = DOF;
  template <typename T>
  C10_HOST_DEVICE static void apply(const T* X, const T* xi, const T* dX, T* dxi) {
    T e[DOF], row[NN];
    for (int k = 0; k < DOF; ++k) e[k] = T(0);
    for (int k = 0; k < DOF; ++k) {
      e[k] = T(1);
      LogBackward::template apply<T>(e, X, xi, row);
      e[k] = T(0);
      T s = row[0] * dX[0];
      for (int j = 1; j < READ; ++j) s = s + row[j] * dX[j];
      dxi[k] = s;
    }
  }
};

#define TORCHLIE_JVP_OPS(grp, Grp, DOF, N, READ, ...) \
  using Grp##ExpJvp = JvpOp<Grp##Exp>;                \
  using Grp##LogJvp = LogJvpOp<Grp##LogBackward, DOF, N * N, READ>;
TORCHLIE_GROUPS(TORCHLIE_JVP_OPS, _)

}  // namespace torchlie
