// The per-element maths of the rotation ops of torchlie.nn and so3.from_quaternion, forward and first-order
// backward, in lie.h's style (a scalar type T: float, double or simd.h's float pack; branch-free).
//
// The Python references, which these mirror formula by formula, are torchlie/nn.py (_angle_forward,
// _angle_backward, _sixd_forward, _chordal_forward) and torchlie/so3.py (_from_quaternion_forward); their
// backward passes are the closed forms below, checked against autograd of the Python formulas
// (tests/test_nn_ops.py). Layouts: a rotation is 3×3 row-major; a 6D input is [a1, a2]; a quaternion is
// [w, x, y, z]. An op with two matrix inputs has a backward whose output stacks the two gradients,
// (2, 3, 3) per batch element; a loss (symmetric in its inputs) also has <op>_backward_first, the first alone.
#pragma once

#include <limits>

#include "lie.h"

namespace torchlie {

// ------------------------------------------------------------------------------------------------
// The rotation angle θ ∈ [0, π] of a rotation M (nn._angle_forward): atan2(|v|/2, (tr M − 1)/2), v =
// skew3_dual(M), as in the SO(3) log (docs/theory.md eqs. 9, 50); of R1ᵀ·R2 from the product M = R1ᵀR2 (27
// products, as many as tr(R1ᵀR2) = Σ R1∘R2 and skew3_dual(R1ᵀR2) = Σ_k R2[k, :] × R1[k, :] without it), which
// the gradient needs too (so3_relative_angle_value_and_first)
// ------------------------------------------------------------------------------------------------
template <typename T>
C10_HOST_DEVICE inline T angle_of(const T* v, T tr) {
  return atan2_(T(0.5) * sqrt_(norm2(v)), T(0.5) * (tr - T(1)));
}

template <typename T>
C10_HOST_DEVICE inline void so3_angle(const T* R, T* out) {
  T v[3];
  skew3_dual(R, v);
  out[0] = angle_of(v, R[0] + R[4] + R[8]);
}

template <typename T>
C10_HOST_DEVICE inline void so3_relative_angle(const T* R1, const T* R2, T* out) {
  T M[9];
  tmatmul3(R1, 3, R2, 3, M);
  so3_angle(M, out);
}

// The unit axis n = log(M)/θ of a rotation (nn._unit_axis), 0 at θ = 0, without θ, as n = scale·col: the log's
// two branches (so3_log_rs) up to their positive factors, col = v away from π and the column of the symmetric
// part near π; scale = ±1/|col| (the sign from v near π), 0 where col = 0. Returns scale, col in ``col``.
template <typename T>
C10_HOST_DEVICE inline T so3_unit_axis_parts(const T* M, T* col) {
  const T* r0 = M;
  const T* r1 = M + 3;
  const T* r2 = M + 6;
  const T v[3] = {r2[1] - r1[2], r0[2] - r2[0], r1[0] - r0[1]};
  const T c = T(0.5) * (r0[0] + r1[1] + r2[2] - T(1));
  const auto near_pi = c < T(Threshold<typename Real<T>::type>::pi_cos);
  so3_pi_column(r0, r1, r2, c, col);
  for (int i = 0; i < 3; ++i) col[i] = select(near_pi, col[i], v[i]);
  const T norm = sqrt_(norm2(col));
  const auto zero = norm == T(0);
  const T dot = col[0] * v[0] + col[1] * v[1] + col[2] * v[2];
  return select(zero, T(0), select(near_pi & (dot < T(0)), T(-1), T(1)) / select(zero, T(1), norm));
}

// The cotangent of θ at M (nn._angle_backward, docs/theory.md eq. 51): M̄ = M·hat(ḡ·n/2), n the unit axis (from
// the symmetric part near π, eq. 11), 0 at θ = 0 (the subgradient). As (ḡ·scale/2)·(M·hat(col)), n = scale·col:
// the 18 products of M·hat(col) need not wait for the square root and the division of scale, and on the CPU's
// packs they overlap them (so3_angle_backward at 10⁵ elements: ~19 % less time in float32, ~7 % in float64)
template <typename T>
C10_HOST_DEVICE inline void angle_cotangent(T g, const T* M, T* GM) {
  T col[3];
  const T scale = so3_unit_axis_parts(M, col);
  mul_hat3(M, col, GM);
  const T s = T(0.5) * g * scale;
  for (int i = 0; i < 9; ++i) GM[i] = s * GM[i];
}

template <typename T>
C10_HOST_DEVICE inline void so3_angle_backward(const T* g, const T* R, T* GR) {
  angle_cotangent(g[0], R, GR);
}

// R̄ for the cotangent g, then θ (so3_angle_value_and_grad with g = 1: out = [R̄, θ]): the forward's value and the
// backward's entries for the same g, bit for bit
template <typename T>
C10_HOST_DEVICE inline void so3_angle_value_and_grad(const T* g, const T* R, T* out) {
  angle_cotangent(g[0], R, out);
  so3_angle(R, out + 9);
}

// θ(R1ᵀR2): with M̄ the cotangent at M = R1ᵀR2, R̄1 = R2·M̄ᵀ and R̄2 = R1·M̄ (out: R̄1 then R̄2)
template <typename T>
C10_HOST_DEVICE inline void relative_angle_cotangent(T g, const T* R1, const T* R2, T* GM) {
  T M[9];
  tmatmul3(R1, 3, R2, 3, M);
  angle_cotangent(g, M, GM);
}

template <typename T>
C10_HOST_DEVICE inline void relative_angle_first(const T* R2, const T* GM, T* out) {
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      out[3 * i + j] = R2[3 * i] * GM[3 * j] + R2[3 * i + 1] * GM[3 * j + 1] + R2[3 * i + 2] * GM[3 * j + 2];
}

// R̄1 = R2·M̄ᵀ, then R̄2 = R1·M̄ (out: 18 entries)
template <typename T>
C10_HOST_DEVICE inline void relative_angle_both(const T* R1, const T* R2, const T* GM, T* out) {
  relative_angle_first(R2, GM, out);
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      out[9 + 3 * i + j] = R1[3 * i] * GM[j] + R1[3 * i + 1] * GM[3 + j] + R1[3 * i + 2] * GM[6 + j];
}

template <typename T>
C10_HOST_DEVICE inline void so3_relative_angle_backward(const T* g, const T* R1, const T* R2, T* out) {
  T GM[9];
  relative_angle_cotangent(g[0], R1, R2, GM);
  relative_angle_both(R1, R2, GM, out);
}

// R̄1 alone (so3_relative_angle_backward_first; R̄2 is the same op with R1 and R2 swapped, θ being symmetric)
template <typename T>
C10_HOST_DEVICE inline void so3_relative_angle_backward_first(const T* g, const T* R1, const T* R2, T* out) {
  T GM[9];
  relative_angle_cotangent(g[0], R1, R2, GM);
  relative_angle_first(R2, GM, out);
}

// R̄1 for the cotangent g, then θ (a loss's <op>_reduce_and_grad: out = [R̄1, θ]), M = R1ᵀR2 formed once
template <typename T>
C10_HOST_DEVICE inline void so3_relative_angle_value_and_first(const T* g, const T* R1, const T* R2, T* out) {
  T M[9], GM[9];
  tmatmul3(R1, 3, R2, 3, M);
  angle_cotangent(g[0], M, GM);
  relative_angle_first(R2, GM, out);
  so3_angle(M, out + 9);
}

// R̄1 and R̄2 for the cotangent g, then θ (a loss's <op>_reduce_and_grads: out = [R̄1, R̄2, θ]), M formed once: the
// stacked backward's entries bit for bit, and the forward's value
template <typename T>
C10_HOST_DEVICE inline void so3_relative_angle_value_and_grads(const T* g, const T* R1, const T* R2, T* out) {
  T M[9], GM[9];
  tmatmul3(R1, 3, R2, 3, M);
  angle_cotangent(g[0], M, GM);
  relative_angle_both(R1, R2, GM, out);
  so3_angle(M, out + 18);
}

// ------------------------------------------------------------------------------------------------
// The 6D representation (nn._sixd_forward): b1 = a1/max(|a1|, ε), b2 = u/max(|u|, ε) with u = a2 − (b1·a2)·b1,
// the columns of R are b1, b2, b1 × b2; ε is the dtype's smallest normal number.
// ------------------------------------------------------------------------------------------------
template <typename T>
C10_HOST_DEVICE inline T tiny_of() {
  return T(std::numeric_limits<typename Real<T>::type>::min());
}

// b = a/max(|a|, ε); returns max(|a|, ε)
template <typename T>
C10_HOST_DEVICE inline T normalize3(const T* a, T* b) {
  const T n = sqrt_(norm2(a));
  const T d = select(n > tiny_of<T>(), n, tiny_of<T>());
  for (int i = 0; i < 3; ++i) b[i] = a[i] / d;
  return d;
}

// the cotangent of a = b·d through b = a/max(|a|, ε): (ḃ − b(b·ḃ))/|a| where |a| > ε, ḃ/ε where clamped
template <typename T>
C10_HOST_DEVICE inline void normalize3_backward(const T* a, const T* b, T d, const T* gb, T* ga) {
  const T p = select(sqrt_(norm2(a)) > tiny_of<T>(), dot3(b, gb), T(0));
  for (int i = 0; i < 3; ++i) ga[i] = (gb[i] - b[i] * p) / d;
}

template <typename T>
C10_HOST_DEVICE inline void sixd_frame(const T* x, T* b1, T* u, T* b2, T* d1, T* d2) {
  *d1 = normalize3(x, b1);
  const T p = dot3(b1, x + 3);
  for (int i = 0; i < 3; ++i) u[i] = x[3 + i] - p * b1[i];
  *d2 = normalize3(u, b2);
}

template <typename T>
C10_HOST_DEVICE inline void so3_from_sixd(const T* x, T* R) {
  T b1[3], u[3], b2[3], b3[3], d1, d2;
  sixd_frame(x, b1, u, b2, &d1, &d2);
  cross(b1, b2, b3);
  for (int i = 0; i < 3; ++i) {
    R[3 * i] = b1[i];
    R[3 * i + 1] = b2[i];
    R[3 * i + 2] = b3[i];
  }
}

template <typename T>
C10_HOST_DEVICE inline void so3_from_sixd_backward(const T* G, const T* x, T* gx) {
  T b1[3], u[3], b2[3], d1, d2, c[3];
  sixd_frame(x, b1, u, b2, &d1, &d2);
  T g1[3], g2[3], g3[3];
  for (int i = 0; i < 3; ++i) {
    g1[i] = G[3 * i];
    g2[i] = G[3 * i + 1];
    g3[i] = G[3 * i + 2];
  }
  // b3 = b1 × b2: ⟨ḡ3, b1 × b2⟩ = ⟨b1, b2 × ḡ3⟩ = ⟨b2, ḡ3 × b1⟩
  cross(b2, g3, c);
  for (int i = 0; i < 3; ++i) g1[i] = g1[i] + c[i];
  cross(g3, b1, c);
  for (int i = 0; i < 3; ++i) g2[i] = g2[i] + c[i];
  T gu[3];
  normalize3_backward(u, b2, d2, g2, gu);
  // u = a2 − (b1·a2)·b1: ā2 = ū − b1(b1·ū), b̄1 −= (b1·a2)·ū + (b1·ū)·a2
  const T* a2 = x + 3;
  const T p = dot3(b1, a2), q = dot3(b1, gu);
  for (int i = 0; i < 3; ++i) {
    gx[3 + i] = gu[i] - b1[i] * q;
    g1[i] = g1[i] - p * gu[i] - q * a2[i];
  }
  normalize3_backward(x, b1, d1, g1, gx);
}

// ------------------------------------------------------------------------------------------------
// Quaternion [w, x, y, z] → rotation (so3._from_quaternion_forward, docs/theory.md eq. 40a), normalised
// first: q/max(|q|, ε) (0 ↦ the identity)
// ------------------------------------------------------------------------------------------------
template <typename T>
C10_HOST_DEVICE inline T normalize4(const T* q, T* x) {
  const T n = sqrt_(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
  const T d = select(n > tiny_of<T>(), n, tiny_of<T>());
  for (int i = 0; i < 4; ++i) x[i] = q[i] / d;
  return d;
}

template <typename T>
C10_HOST_DEVICE inline void so3_from_quaternion(const T* q, T* R) {
  T x[4];
  normalize4(q, x);
  const T w = x[0], a = x[1], b = x[2], c = x[3];
  R[0] = T(1) - T(2) * (b * b + c * c); R[1] = T(2) * (a * b - w * c); R[2] = T(2) * (a * c + w * b);
  R[3] = T(2) * (a * b + w * c); R[4] = T(1) - T(2) * (a * a + c * c); R[5] = T(2) * (b * c - w * a);
  R[6] = T(2) * (a * c - w * b); R[7] = T(2) * (b * c + w * a); R[8] = T(1) - T(2) * (a * a + b * b);
}

template <typename T>
C10_HOST_DEVICE inline void so3_from_quaternion_backward(const T* G, const T* q, T* gq) {
  T x[4];
  const T d = normalize4(q, x);
  const T w = x[0], a = x[1], b = x[2], c = x[3];
  // ∂⟨Ḡ, R⟩/∂x of the quadratic form above
  T gx[4];
  gx[0] = T(2) * (-c * G[1] + b * G[2] + c * G[3] - a * G[5] - b * G[6] + a * G[7]);
  gx[1] = T(2) * (b * G[1] + c * G[2] + b * G[3] - T(2) * a * G[4] - w * G[5] + c * G[6] + w * G[7] - T(2) * a * G[8]);
  gx[2] = T(2) * (-T(2) * b * G[0] + a * G[1] + w * G[2] + a * G[3] + c * G[5] - w * G[6] + c * G[7] - T(2) * b * G[8]);
  gx[3] = T(2) * (-T(2) * c * G[0] - w * G[1] + a * G[2] + w * G[3] - T(2) * c * G[4] + b * G[5] + a * G[6] + b * G[7]);
  const T n = sqrt_(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
  const T p = select(n > tiny_of<T>(), x[0] * gx[0] + x[1] * gx[1] + x[2] * gx[2] + x[3] * gx[3], T(0));
  for (int i = 0; i < 4; ++i) gq[i] = (gx[i] - x[i] * p) / d;
}

// ------------------------------------------------------------------------------------------------
// Symmetric 4×4 eigenproblems: the quaternion of a 10-D symmetric matrix (nn.SO3FromSymmetricMatrix: the
// eigenvector of the smallest eigenvalue) and the nearest rotation of a 3×3 M (so3.project: the eigenvector
// of the largest eigenvalue of Horn's K(M), with qᵀK(M)q = tr(R(q)ᵀM) for unit q, docs/theory.md eq. 49).
// Cyclic Jacobi with a fixed number of sweeps (branch-free: a rotation whose off-diagonal entry is 0 is the
// identity); its convergence is quadratic, and these sweep counts leave off-diagonal entries at rounding for
// every input (tests/test_nn_ops.py compares eigenvectors with torch.linalg.eigh's).
// ------------------------------------------------------------------------------------------------
template <typename T>
C10_HOST_DEVICE constexpr int jacobi_sweeps() {
  return sizeof(typename Real<T>::type) == sizeof(double) ? 8 : 6;
}

template <typename T>
C10_HOST_DEVICE inline void jacobi_rotate(T* A, T* V, int p, int q) {
  const T apq = A[4 * p + q];
  const auto zero = apq == T(0);
  const T theta = (A[5 * q] - A[5 * p]) / (T(2) * select(zero, T(1), apq));
  const auto neg = theta < T(0);
  const T at = select(neg, -theta, theta);
  // t = tan φ, the root of t² + 2θt − 1 = 0 of smaller modulus; θ² = ∞ gives t = 0 (a negligible rotation)
  const T t = select(zero, T(0), select(neg, T(-1), T(1)) / (at + sqrt_(theta * theta + T(1))));
  const T c = T(1) / sqrt_(t * t + T(1)), s = t * c;
  A[5 * p] = A[5 * p] - t * apq;
  A[5 * q] = A[5 * q] + t * apq;
  A[4 * p + q] = T(0);
  A[4 * q + p] = T(0);
  for (int r = 0; r < 4; ++r) {
    if (r != p && r != q) {
      const T arp = A[4 * r + p], arq = A[4 * r + q];
      A[4 * r + p] = A[4 * p + r] = c * arp - s * arq;
      A[4 * r + q] = A[4 * q + r] = s * arp + c * arq;
    }
    const T vrp = V[4 * r + p], vrq = V[4 * r + q];
    V[4 * r + p] = c * vrp - s * vrq;
    V[4 * r + q] = s * vrp + c * vrq;
  }
}

// A (symmetric, row-major) → its eigenvalues lam and the eigenvectors as the columns of V
template <typename T>
C10_HOST_DEVICE inline void eigh4(const T* A_in, T* lam, T* V) {
  T A[16];
  for (int k = 0; k < 16; ++k) {
    A[k] = A_in[k];
    V[k] = T(k % 5 == 0 ? 1 : 0);
  }
  // a rolled loop: unrolled, the sweeps multiply the code (and the build time) of four kernels by eight
#if defined(__CUDACC__)
#pragma unroll 1
#elif defined(__GNUC__)
#pragma GCC unroll 1
#endif
  for (int sweep = 0; sweep < jacobi_sweeps<T>(); ++sweep) {
    jacobi_rotate(A, V, 0, 1);
    jacobi_rotate(A, V, 0, 2);
    jacobi_rotate(A, V, 0, 3);
    jacobi_rotate(A, V, 1, 2);
    jacobi_rotate(A, V, 1, 3);
    jacobi_rotate(A, V, 2, 3);
  }
  for (int k = 0; k < 4; ++k) lam[k] = A[5 * k];
}

// which[k] = 1 for the eigenvalue picked (the smallest if lowest, else the largest; the first of equals), else 0
template <typename T>
C10_HOST_DEVICE inline void pick4(const T* lam, bool lowest, T* which) {
  T best = lam[0];
  T idx = T(0);
  for (int k = 1; k < 4; ++k) {
    const auto better = lowest ? lam[k] < best : lam[k] > best;
    best = select(better, lam[k], best);
    idx = select(better, T(k), idx);
  }
  for (int k = 0; k < 4; ++k) which[k] = select(idx == T(k), T(1), T(0));
}

// the picked eigenvector q (column of V) and eigenvalue
template <typename T>
C10_HOST_DEVICE inline T picked4(const T* lam, const T* V, const T* which, T* q) {
  T l = T(0);
  for (int i = 0; i < 4; ++i) q[i] = T(0);
  for (int k = 0; k < 4; ++k) {
    l = l + which[k] * lam[k];
    for (int i = 0; i < 4; ++i) q[i] = q[i] + which[k] * V[4 * i + k];
  }
  return l;
}

// the 10 entries [A00, A01, A02, A03, A11, A12, A13, A22, A23, A33] → A (nn._SYMMETRIC_ENTRIES)
template <typename T>
C10_HOST_DEVICE inline void symmetric4(const T* x, T* A) {
  const int idx[16] = {0, 1, 2, 3, 1, 4, 5, 6, 2, 5, 7, 8, 3, 6, 8, 9};
  for (int k = 0; k < 16; ++k) A[k] = x[idx[k]];
}

// the eigenpairs of A and the eigenvector q of its smallest (lowest) or largest eigenvalue, which is returned
template <typename T>
C10_HOST_DEVICE inline T extreme_eigenvector4(const T* A, bool lowest, T* lam, T* V, T* which, T* q) {
  eigh4(A, lam, V);
  pick4(lam, lowest, which);
  return picked4(lam, V, which, q);
}

template <typename T>
C10_HOST_DEVICE inline void so3_from_symmetric(const T* x, T* R) {
  T A[16], lam[4], V[16], which[4], q[4];
  symmetric4(x, A);
  extreme_eigenvector4(A, true, lam, V, which, q);
  so3_from_quaternion(q, R);
}

// q̄ from R̄ (so3_from_quaternion_backward), then, for the smallest eigenvalue λ₁ (nn._min_eigvec_backward):
// Ā = −sym((A − λ₁I)⁺·q̄·qᵀ), (A − λ₁I)⁺ = Σ_{k≠1} v_k·v_kᵀ/max(λ_k − λ₁, √ε·max(1, max|λ|)); x̄ sums the two
// entries of A that each off-diagonal x fills
template <typename T>
C10_HOST_DEVICE inline void so3_from_symmetric_backward(const T* G, const T* x, T* gx) {
  T A[16], lam[4], V[16], which[4], q[4], gq[4];
  symmetric4(x, A);
  const T l1 = extreme_eigenvector4(A, true, lam, V, which, q);
  so3_from_quaternion_backward(G, q, gq);
  T scale = T(1);
  for (int k = 0; k < 4; ++k) {
    const T a = select(lam[k] < T(0), -lam[k], lam[k]);
    scale = select(a > scale, a, scale);
  }
  const T floor = T(sqrt_(T(std::numeric_limits<typename Real<T>::type>::epsilon()))) * scale;
  T y[4] = {T(0), T(0), T(0), T(0)};
  for (int k = 0; k < 4; ++k) {
    const T gap = lam[k] - l1;
    const T w = (T(1) - which[k]) / select(gap > floor, gap, floor);
    T p = T(0);
    for (int i = 0; i < 4; ++i) p = p + V[4 * i + k] * gq[i];
    for (int i = 0; i < 4; ++i) y[i] = y[i] + w * p * V[4 * i + k];
  }
  const int rows[10] = {0, 0, 0, 0, 1, 1, 1, 2, 2, 3}, cols[10] = {0, 1, 2, 3, 1, 2, 3, 2, 3, 3};
  for (int e = 0; e < 10; ++e) {
    const int i = rows[e], j = cols[e];
    const T sym = T(-0.5) * (y[i] * q[j] + q[i] * y[j]);
    gx[e] = i == j ? sym : T(2) * sym;
  }
}

// Horn's K(M) (4×4 symmetric; its eigenvector of the largest eigenvalue is the quaternion of the nearest rotation)
template <typename T>
C10_HOST_DEVICE inline void horn4(const T* M, T* K) {
  const T m00 = M[0], m01 = M[1], m02 = M[2], m10 = M[3], m11 = M[4], m12 = M[5], m20 = M[6], m21 = M[7], m22 = M[8];
  const T k[16] = {m00 + m11 + m22, m21 - m12, m02 - m20, m10 - m01,
                   m21 - m12, m00 - m11 - m22, m01 + m10, m02 + m20,
                   m02 - m20, m01 + m10, m11 - m00 - m22, m12 + m21,
                   m10 - m01, m02 + m20, m12 + m21, m22 - m00 - m11};
  for (int i = 0; i < 16; ++i) K[i] = k[i];
}

template <typename T>
C10_HOST_DEVICE inline void so3_project(const T* M, T* R) {
  T K[16], lam[4], V[16], which[4], q[4];
  horn4(M, K);
  extreme_eigenvector4(K, false, lam, V, which, q);
  so3_from_quaternion(q, R);
}

// the polar factor's derivative (so3._project_backward): M̄ = R·hat(y), y = (tr S·I − S)⁻¹·skew3_dual(RᵀḠ) with
// S = sym(RᵀM), solved by the adjugate (a singular system gives ±Inf or NaN, as the reference's NaN)
template <typename T>
C10_HOST_DEVICE inline void so3_project_backward(const T* G, const T* M, T* GM) {
  T R[9], S[9], RG[9], b[3];
  so3_project(M, R);
  tmatmul3(R, 3, M, 3, S);
  tmatmul3(R, 3, G, 3, RG);
  skew3_dual(RG, b);
  const T tr = S[0] + S[4] + S[8];
  T A[9];
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) A[3 * i + j] = (i == j ? tr : T(0)) - T(0.5) * (S[3 * i + j] + S[3 * j + i]);
  T adj[9];
  adj[0] = A[4] * A[8] - A[5] * A[7]; adj[1] = A[2] * A[7] - A[1] * A[8]; adj[2] = A[1] * A[5] - A[2] * A[4];
  adj[3] = A[5] * A[6] - A[3] * A[8]; adj[4] = A[0] * A[8] - A[2] * A[6]; adj[5] = A[2] * A[3] - A[0] * A[5];
  adj[6] = A[3] * A[7] - A[4] * A[6]; adj[7] = A[1] * A[6] - A[0] * A[7]; adj[8] = A[0] * A[4] - A[1] * A[3];
  const T det = A[0] * adj[0] + A[1] * adj[3] + A[2] * adj[6];
  T y[3];
  for (int i = 0; i < 3; ++i) y[i] = (adj[3 * i] * b[0] + adj[3 * i + 1] * b[1] + adj[3 * i + 2] * b[2]) / det;
  mul_hat3(R, y, GM);
}

// ------------------------------------------------------------------------------------------------
// The chordal distance ‖R1 − R2‖²_F (nn._chordal_forward) and its gradients ±2ḡ(R1 − R2)
// ------------------------------------------------------------------------------------------------
template <typename T>
C10_HOST_DEVICE inline void so3_chordal(const T* R1, const T* R2, T* out) {
  T s = T(0);
  for (int k = 0; k < 9; ++k) s = s + (R1[k] - R2[k]) * (R1[k] - R2[k]);
  out[0] = s;
}

template <typename T>
C10_HOST_DEVICE inline void so3_chordal_backward_first(const T* g, const T* R1, const T* R2, T* out) {
  const T g2 = T(2) * g[0];
  for (int k = 0; k < 9; ++k) out[k] = g2 * (R1[k] - R2[k]);
}

// 2ḡ(R1 − R2), then ‖R1 − R2‖²_F (out = [R̄1, value])
template <typename T>
C10_HOST_DEVICE inline void so3_chordal_value_and_first(const T* g, const T* R1, const T* R2, T* out) {
  so3_chordal_backward_first(g, R1, R2, out);
  so3_chordal(R1, R2, out + 9);
}

template <typename T>
C10_HOST_DEVICE inline void so3_chordal_backward(const T* g, const T* R1, const T* R2, T* out) {
  so3_chordal_backward_first(g, R1, R2, out);
  for (int k = 0; k < 9; ++k) out[9 + k] = -out[k];
}

// 2ḡ(R1 − R2), its negative, then ‖R1 − R2‖²_F (out = [R̄1, R̄2, value])
template <typename T>
C10_HOST_DEVICE inline void so3_chordal_value_and_grads(const T* g, const T* R1, const T* R2, T* out) {
  so3_chordal_backward(g, R1, R2, out);
  so3_chordal(R1, R2, out + 18);
}

// ------------------------------------------------------------------------------------------------
// Op table (the Python side: torchlie/_elementwise.py). Forward ops mark their output with the
// non-finite marker of every input entry; backward ops mark every gradient entry with that of every
// input entry but the incoming gradient (README.md, "Non-finite input").
// ------------------------------------------------------------------------------------------------
#define TORCHLIE_EOP1(NAME, FN, K0, KOUT)                                       \
  struct NAME {                                                                 \
    static constexpr int nin = 1, k0 = K0, k1 = 0, k2 = 0, kout = KOUT;         \
    template <typename T>                                                       \
    C10_HOST_DEVICE static void apply(const T* a, const T*, const T*, T* out) { \
      FN(a, out);                                                               \
      mark<KOUT>(out, nonfinite<K0>(a));                                        \
    }                                                                           \
  };
#define TORCHLIE_EOP2(NAME, FN, K0, K1, KOUT, MARKED)                            \
  struct NAME {                                                                  \
    static constexpr int nin = 2, k0 = K0, k1 = K1, k2 = 0, kout = KOUT;         \
    template <typename T>                                                        \
    C10_HOST_DEVICE static void apply(const T* a, const T* b, const T*, T* out) { \
      FN(a, b, out);                                                             \
      mark<KOUT>(out, MARKED);                                                   \
    }                                                                            \
  };
#define TORCHLIE_EOP3(NAME, FN, K0, K1, K2, KOUT)                                  \
  struct NAME {                                                                    \
    static constexpr int nin = 3, k0 = K0, k1 = K1, k2 = K2, kout = KOUT;          \
    template <typename T>                                                          \
    C10_HOST_DEVICE static void apply(const T* a, const T* b, const T* c, T* out) { \
      FN(a, b, c, out);                                                            \
      mark<KOUT>(out, nonfinite<K1>(b) + nonfinite<K2>(c));                       \
    }                                                                              \
  };

// A loss's <op>_reduce_and_grad (GRADS 1) and <op>_reduce_and_grads (GRADS 2) kernels: FN writes the gradients of
// the first GRADS inputs for the cotangent g (K entries each, one output each), then the element's value (the last
// output), in one pass over the two K-entry inputs; all marked as the loss and its backward ops mark theirs
#define TORCHLIE_EOP_VALUE_AND_GRADS(NAME, FN, K, GRADS)                                                 \
  struct NAME {                                                                                          \
    static constexpr int nin = 3, k0 = 1, k1 = K, k2 = K, kfirst = K, ksecond = GRADS == 2 ? K : 1,      \
                         kout = GRADS * K + 1;                                                           \
    template <typename T>                                                                                \
    C10_HOST_DEVICE static void apply(const T* g, const T* a, const T* b, T* out) {                      \
      FN(g, a, b, out);                                                                                  \
      mark<GRADS * K + 1>(out, nonfinite<K>(a) + nonfinite<K>(b));                                       \
    }                                                                                                    \
  };

// An op of one input and one value per element, its <op>_value_and_grad kernel: FN writes the K-entry gradient of
// the value for the cotangent g, then the value, in one pass over the input; marked as the op and its backward mark
// theirs
#define TORCHLIE_EOP_VALUE_AND_GRAD(NAME, FN, K)                                 \
  struct NAME {                                                                 \
    static constexpr int nin = 2, k0 = 1, k1 = K, k2 = 0, kfirst = K, ksecond = 1, kout = K + 1; \
    template <typename T>                                                       \
    C10_HOST_DEVICE static void apply(const T* g, const T* a, const T*, T* out) { \
      FN(g, a, out);                                                            \
      mark<K + 1>(out, nonfinite<K>(a));                                        \
    }                                                                           \
  };

TORCHLIE_EOP1(So3AngleOp, so3_angle, 9, 1)
TORCHLIE_EOP_VALUE_AND_GRAD(So3AngleValueAndGradOp, so3_angle_value_and_grad, 9)
TORCHLIE_EOP2(So3AngleBackwardOp, so3_angle_backward, 1, 9, 9, nonfinite<9>(b))
TORCHLIE_EOP2(So3RelativeAngleOp, so3_relative_angle, 9, 9, 1, nonfinite<9>(a) + nonfinite<9>(b))
TORCHLIE_EOP3(So3RelativeAngleBackwardOp, so3_relative_angle_backward, 1, 9, 9, 18)
TORCHLIE_EOP3(So3RelativeAngleBackwardFirstOp, so3_relative_angle_backward_first, 1, 9, 9, 9)
TORCHLIE_EOP_VALUE_AND_GRADS(So3RelativeAngleValueAndFirstOp, so3_relative_angle_value_and_first, 9, 1)
TORCHLIE_EOP_VALUE_AND_GRADS(So3RelativeAngleValueAndGradsOp, so3_relative_angle_value_and_grads, 9, 2)
TORCHLIE_EOP1(So3FromSixdOp, so3_from_sixd, 6, 9)
TORCHLIE_EOP2(So3FromSixdBackwardOp, so3_from_sixd_backward, 9, 6, 6, nonfinite<6>(b))
TORCHLIE_EOP1(So3FromQuaternionOp, so3_from_quaternion, 4, 9)
TORCHLIE_EOP2(So3FromQuaternionBackwardOp, so3_from_quaternion_backward, 9, 4, 4, nonfinite<4>(b))
TORCHLIE_EOP1(So3FromSymmetricOp, so3_from_symmetric, 10, 9)
TORCHLIE_EOP2(So3FromSymmetricBackwardOp, so3_from_symmetric_backward, 9, 10, 10, nonfinite<10>(b))
TORCHLIE_EOP1(So3ProjectOp, so3_project, 9, 9)
TORCHLIE_EOP2(So3ProjectBackwardOp, so3_project_backward, 9, 9, 9, nonfinite<9>(b))
TORCHLIE_EOP2(So3ChordalOp, so3_chordal, 9, 9, 1, nonfinite<9>(a) + nonfinite<9>(b))
TORCHLIE_EOP3(So3ChordalBackwardOp, so3_chordal_backward, 1, 9, 9, 18)
TORCHLIE_EOP3(So3ChordalBackwardFirstOp, so3_chordal_backward_first, 1, 9, 9, 9)
TORCHLIE_EOP_VALUE_AND_GRADS(So3ChordalValueAndFirstOp, so3_chordal_value_and_first, 9, 1)
TORCHLIE_EOP_VALUE_AND_GRADS(So3ChordalValueAndGradsOp, so3_chordal_value_and_grads, 9, 2)

}  // namespace torchlie
