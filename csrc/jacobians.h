// The right Jacobians of SO(3), SE(2), SE(3) and their inverses (docs/theory.md eqs. 12, 13, 17, 18, 21a,
// 23), and so3.to_quaternion (eq. 40), per element in lie.h's style. Each mirrors the Python function it
// names formula by formula (same coefficients, same thresholds), so the backends agree to rounding
// (tests/test_nn_ops.py). Their backward passes are the forward formulas evaluated on jets (jet.h): the
// exact derivative of the same branch-free code, with no second formula to keep in step.
//
// Layouts: so3 [ωx, ωy, ωz] → 3×3; se2 [ρx, ρy, θ] → 3×3; se3 [ρ, φ] → 6×6; rotations 3×3 → [w, x, y, z];
// row-major. The op table (the element ops of torchlie/_elementwise.py) is at the end.
#pragma once

#include "jet.h"
#include "lie.h"
#include "rotation.h"

namespace torchlie {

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

TORCHLIE_JET_BACKWARD(so3_jac_right, 3, 9)
TORCHLIE_JET_BACKWARD(so3_jac_right_inv, 3, 9)
TORCHLIE_JET_BACKWARD(se2_jac_right, 3, 9)
TORCHLIE_JET_BACKWARD(se2_jac_right_inv, 3, 9)
TORCHLIE_JET_BACKWARD(se3_jac_right, 6, 36)
TORCHLIE_JET_BACKWARD(se3_jac_right_inv, 6, 36)
TORCHLIE_JET_BACKWARD(so3_to_quaternion, 9, 4)

// ------------------------------------------------------------------------------------------------
// Op table (torchlie/_elementwise.py; the non-finite rule as for the rotation ops)
// ------------------------------------------------------------------------------------------------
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
TORCHLIE_EOP1(So3ToQuaternionOp, so3_to_quaternion, 9, 4)
TORCHLIE_EOP2(So3ToQuaternionBackwardOp, so3_to_quaternion_backward, 4, 9, 9, nonfinite<9>(b))

}  // namespace torchlie
