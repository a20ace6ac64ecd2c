// Kinematics of a tree of joints (torchlie/kinematics.py): forward kinematics of every frame, its backward
// pass, and a frame's geometric Jacobian, per batch element, as inline functions of the scalar type T
// (float or double) callable from a CPU loop and from a CUDA kernel. The Python functions they mirror, in
// torchlie/kinematics.py, are the reference (same formulas, same order of operations: tests/test_kinematics_cpp.py
// checks 1e-12 in float64); docs/theory.md eqs. 52–54 derive them.
//
// A chain of F frames and n joints is described by constants built once from the robot model:
//   tree   (3F ints): for frame f, [parent (−1 for a root; parents come before their children),
//                      joint (index into q, −1 for a fixed frame), type (kFixed, kRevolute, kPrismatic)];
//   terms  (3, F, 3, 4): the top rows of L0_f, L1_f, L2_f with S_f·exp(ξ_j·q_j) = L0_f + a·L1_f + b·L2_f,
//                      a = sin q, b = 1 − cos q for a revolute joint, a = q, b = 0 for a prismatic one;
//   screws (n, 6): joint j's unit screw [ρ, ω] in its frame's coordinates.
// Matrices are row-major 4×4 homogeneous transforms (16 entries); twists are [v, ω].
#pragma once

#include <c10/macros/Macros.h>
#include <stdint.h>

#include "lie.h"

namespace torchlie {
namespace kin {

enum : int64_t { kFixed = 0, kRevolute = 1, kPrismatic = 2 };
enum : int64_t { kSpace = 0, kBody = 1, kPk = 2 };  // the layouts of a geometric Jacobian

// World transforms of frames 0 … count − 1 (count ≤ F): out (count, 4, 4), docs/theory.md eq. 52. Mirrors
// _fk_forward.
template <typename T>
C10_HOST_DEVICE inline void fk_frames(const T* q, const T* terms, const int64_t* tree, int64_t F, int64_t count,
                                      T* out) {
  for (int64_t f = 0; f < count; ++f) {
    const int64_t parent = tree[3 * f], j = tree[3 * f + 1], type = tree[3 * f + 2];
    T a = T(0), b = T(0);
    if (type == kRevolute) {
      T c;
      sincos_(q[j], &a, &c);
      b = T(1) - c;
    } else if (type == kPrismatic) {
      a = q[j];
    }
    const T* L0 = terms + 12 * f;
    const T* L1 = L0 + 12 * F;
    const T* L2 = L1 + 12 * F;
    T L[12];
    for (int k = 0; k < 12; ++k) L[k] = L0[k] + a * L1[k] + b * L2[k];
    T* W = out + 16 * f;
    if (parent < 0) {
      for (int k = 0; k < 12; ++k) W[k] = L[k];
    } else {  // [[P], [0 0 0 1]]·[[L], [0 0 0 1]], as _compose34
      const T* P = out + 16 * parent;
      for (int i = 0; i < 3; ++i) {
        for (int k = 0; k < 4; ++k) {
          T s = P[4 * i] * L[k] + P[4 * i + 1] * L[4 + k] + P[4 * i + 2] * L[8 + k];
          W[4 * i + k] = k == 3 ? s + P[4 * i + 3] : s;
        }
      }
    }
    W[12] = T(0);
    W[13] = T(0);
    W[14] = T(0);
    W[15] = T(1);
  }
}

// The world twist Ad(T_f)·ξ_j of joint j at its frame's world transform Tf: [R·ρ + t × (R·ω), R·ω].
template <typename T>
C10_HOST_DEVICE inline void spatial_screw(const T* Tf, const T* screw, T* x) {
  for (int i = 0; i < 3; ++i) {
    x[3 + i] = Tf[4 * i] * screw[3] + Tf[4 * i + 1] * screw[4] + Tf[4 * i + 2] * screw[5];
    x[i] = Tf[4 * i] * screw[0] + Tf[4 * i + 1] * screw[1] + Tf[4 * i + 2] * screw[2];
  }
  const T t0 = Tf[3], t1 = Tf[7], t2 = Tf[11];
  x[0] += t1 * x[5] - t2 * x[4];
  x[1] += t2 * x[3] - t0 * x[5];
  x[2] += t0 * x[4] - t1 * x[3];
}

// q̄ (n) from Ḡ (F, 4, 4) and the world transforms Tw (F, 4, 4); work holds 6F scalars (docs/theory.md
// eq. 53). Mirrors _fk_vjp: dT_f/dq_j = hat(ξˢ_j)·T_f for every joint j above f, so q̄_j = ξˢ_j · Σ_{g below j}
// dual(Ḡ_g·T_gᵀ), summed in one pass up the tree (dual(M) = [M₀₃, M₁₃, M₂₃, M₂₁ − M₁₂, M₀₂ − M₂₀, M₁₀ − M₀₁]).
template <typename T>
C10_HOST_DEVICE inline void fk_backward_element(const T* G, const T* Tw, const T* screws, const int64_t* tree,
                                                int64_t F, int64_t n, T* work, T* grad_q) {
  for (int64_t f = 0; f < F; ++f) {
    const T* g = G + 16 * f;
    const T* t = Tw + 16 * f;
    T M[9];
    for (int i = 0; i < 3; ++i)
      for (int l = 0; l < 3; ++l)
        M[3 * i + l] = g[4 * i] * t[4 * l] + g[4 * i + 1] * t[4 * l + 1] + g[4 * i + 2] * t[4 * l + 2] +
                       g[4 * i + 3] * t[4 * l + 3];
    T* w = work + 6 * f;
    w[0] = g[3];
    w[1] = g[7];
    w[2] = g[11];
    w[3] = M[7] - M[5];
    w[4] = M[2] - M[6];
    w[5] = M[3] - M[1];
  }
  for (int64_t f = F - 1; f > 0; --f) {
    const int64_t parent = tree[3 * f];
    if (parent >= 0)
      for (int k = 0; k < 6; ++k) work[6 * parent + k] += work[6 * f + k];
  }
  for (int64_t j = 0; j < n; ++j) grad_q[j] = T(0);
  for (int64_t f = 0; f < F; ++f) {
    const int64_t j = tree[3 * f + 1];
    if (j < 0) continue;
    T x[6];
    spatial_screw(Tw + 16 * f, screws + 6 * j, x);
    const T* w = work + 6 * f;
    grad_q[j] += x[0] * w[0] + x[1] * w[1] + x[2] * w[2] + x[3] * w[3] + x[4] * w[4] + x[5] * w[5];
  }
}

// The geometric Jacobian (6, n) of frame `frame` at q, in the layout `kind`; work holds 16·(frame + 1)
// scalars (the world transforms of frames 0 … frame); docs/theory.md eq. 54. Mirrors _frame_jacobian: column j is
// Ad(T_f)·ξ_j for the frame f that joint j drives when f is `frame` or one of its ancestors, else 0; "body"
// maps every column by Ad(T⁻¹) of the frame, "pk" replaces v by v − p × ω (the velocity of its origin).
// (Rᵀ·(t × ω) and (Rᵀ·t) × (Rᵀ·ω) agree only for an exact rotation; a model parsed in float32 is not one
// to 1e-8, so the body layout keeps the Python function's form.)
template <typename T>
C10_HOST_DEVICE inline void fk_jacobian_element(const T* q, const T* terms, const T* screws, const int64_t* tree,
                                                int64_t F, int64_t n, int64_t frame, int64_t kind, T* work, T* J) {
  fk_frames(q, terms, tree, F, frame + 1, work);
  for (int64_t k = 0; k < 6 * n; ++k) J[k] = T(0);
  for (int64_t f = frame; f >= 0; f = tree[3 * f]) {
    const int64_t j = tree[3 * f + 1];
    if (j < 0) continue;
    T x[6];
    spatial_screw(work + 16 * f, screws + 6 * j, x);
    for (int r = 0; r < 6; ++r) J[r * n + j] = x[r];
  }
  if (kind == kSpace) return;
  const T* Tf = work + 16 * frame;
  const T t0 = Tf[3], t1 = Tf[7], t2 = Tf[11];
  T u[3];  // Rᵀ·t (body: the columns of Ad(T⁻¹), as se3.adjoint(se3.inverse(T)) forms them)
  for (int r = 0; r < 3; ++r) u[r] = Tf[r] * t0 + Tf[4 + r] * t1 + Tf[8 + r] * t2;
  for (int64_t j = 0; j < n; ++j) {
    const T w0 = J[3 * n + j], w1 = J[4 * n + j], w2 = J[5 * n + j];
    if (kind == kPk) {  // v − t × ω
      J[j] -= t1 * w2 - t2 * w1;
      J[n + j] -= t2 * w0 - t0 * w2;
      J[2 * n + j] -= t0 * w1 - t1 * w0;
      continue;
    }
    const T v0 = J[j], v1 = J[n + j], v2 = J[2 * n + j];
    T b[3];  // body: Rᵀ·ω, then Rᵀ·v − (Rᵀ·t) × (Rᵀ·ω)
    for (int r = 0; r < 3; ++r) b[r] = Tf[r] * w0 + Tf[4 + r] * w1 + Tf[8 + r] * w2;
    for (int r = 0; r < 3; ++r) {
      const T cross = u[(r + 1) % 3] * b[(r + 2) % 3] - u[(r + 2) % 3] * b[(r + 1) % 3];
      J[r * n + j] = Tf[r] * v0 + Tf[4 + r] * v1 + Tf[8 + r] * v2 - cross;
      J[(3 + r) * n + j] = b[r];
    }
  }
}

// One Levenberg–Marquardt term of inverse kinematics for frame `frame` (docs/theory.md eq. 55): the weighted
// world pose error e = [w_p·(p* − p), w_r·log(R*·Rᵀ)] (6) against the target pose Tt (4, 4), its Jacobian
// Je = −[w_p·J_v; w_r·Jr⁻¹(log(R*·Rᵀ))·J_ω] from the pk-layout Jacobian, and the normal equations' terms
// H = JeᵀJe (n, n) and g = Jeᵀe (n); work holds 16·(frame + 1) + 6n scalars. Mirrors _ik_terms.
template <typename T>
C10_HOST_DEVICE inline void ik_terms_element(const T* q, const T* terms, const T* screws, const int64_t* tree, int64_t F,
                                             int64_t n, int64_t frame, const T* Tt, T w_pos, T w_rot, T* work, T* e, T* H,
                                             T* g) {
  T* J = work + 16 * (frame + 1);
  fk_jacobian_element(q, terms, screws, tree, F, n, frame, kPk, work, J);
  const T* Tf = work + 16 * frame;
  T Rerr[9];  // R*·Rᵀ
  for (int i = 0; i < 3; ++i)
    for (int k = 0; k < 3; ++k)
      Rerr[3 * i + k] = Tt[4 * i] * Tf[4 * k] + Tt[4 * i + 1] * Tf[4 * k + 1] + Tt[4 * i + 2] * Tf[4 * k + 2];
  T r[3];
  so3_log(Rerr, r);
  for (int i = 0; i < 3; ++i) {
    e[i] = w_pos * (Tt[4 * i + 3] - Tf[4 * i + 3]);
    e[3 + i] = w_rot * r[i];
  }
  const Coefs<T> k(norm2(r));
  const T D = k.D();
  for (int64_t j = 0; j < n; ++j) {  // the columns of Je, in place: −w_p·v, −w_r·Jr⁻¹(r)·ω
    const T w[3] = {J[3 * n + j], J[4 * n + j], J[5 * n + j]};
    T u[3];
    jac_apply(r, T(-0.5), D, w, u);
    for (int i = 0; i < 3; ++i) {
      J[i * n + j] = -w_pos * J[i * n + j];
      J[(3 + i) * n + j] = -w_rot * u[i];
    }
  }
  for (int64_t a = 0; a < n; ++a) {
    T ga = T(0);
    for (int i = 0; i < 6; ++i) ga += J[i * n + a] * e[i];
    g[a] = ga;
    for (int64_t b = a; b < n; ++b) {
      T h = T(0);
      for (int i = 0; i < 6; ++i) h += J[i * n + a] * J[i * n + b];
      H[a * n + b] = h;
      H[b * n + a] = h;
    }
  }
}

}  // namespace kin
}  // namespace torchlie
