// torchlie C++ backend: the per-element maths of exp, log and their first-order backward passes for
// SO(2), SO(3), SE(2), SE(3) (Sim(3): sim3.h, included before the op table), written once as inline
// functions of a scalar type T usable from a CPU loop and from a CUDA kernel (C10_HOST_DEVICE). T is
// float or double, or on the CPU a SIMD pack of floats (simd.h) that carries 8 batch elements at once,
// so the code is branch-free: both sides of every branch are computed and the lanes chosen with
// select(), as the Python backend does with torch.where.
//
// The Python backend (torchlie/so2.py … se3.py and torchlie/_common.py) is the readable reference: every
// function here names the Python function it mirrors, and uses the same formulas, the same thresholds and
// the same Taylor coefficients (both generated into constants.h from torchlie/_common.py), so the two
// backends agree to rounding (tests/test_cpp.py: 1e-12 in float64).
//
// Layouts (row-major, one batch element): so2 tangent [θ]; so3 [ωx, ωy, ωz]; se2 [ρx, ρy, θ];
// se3 [ρ, φ]; sim3 [ρ, φ, σ]. Matrices 2×2, 3×3, 3×3 and 4×4 homogeneous, row-major.
#pragma once

#include <c10/macros/Macros.h>
#include <math.h>

#include "constants.h"

namespace torchlie {

// ------------------------------------------------------------------------------------------------
// float/double overloads of the libm functions, callable on host and device
// ------------------------------------------------------------------------------------------------
C10_HOST_DEVICE inline float sin_(float x) { return sinf(x); }
C10_HOST_DEVICE inline double sin_(double x) { return sin(x); }
C10_HOST_DEVICE inline float cos_(float x) { return cosf(x); }
C10_HOST_DEVICE inline double cos_(double x) { return cos(x); }
// sin and cos of one argument, in one evaluation where the type has a joint one (simd.h's packs, jet.h's jets)
C10_HOST_DEVICE inline void sincos_(float x, float* s, float* c) {
  *s = sinf(x);
  *c = cosf(x);
}
C10_HOST_DEVICE inline void sincos_(double x, double* s, double* c) {
  *s = sin(x);
  *c = cos(x);
}
C10_HOST_DEVICE inline float sqrt_(float x) { return sqrtf(x); }
C10_HOST_DEVICE inline double sqrt_(double x) { return sqrt(x); }
C10_HOST_DEVICE inline float atan2_(float y, float x) { return atan2f(y, x); }
C10_HOST_DEVICE inline double atan2_(double y, double x) { return atan2(y, x); }

// select(m, a, b) = m ? a : b, per lane for SIMD packs (simd.h overloads it)
template <typename T>
C10_HOST_DEVICE inline T select(bool m, T a, T b) { return m ? a : b; }

// whether any lane of a mask is set (a scalar's bool: itself; simd.h has the packs')
C10_HOST_DEVICE inline bool any_lane(bool m) { return m; }

// ------------------------------------------------------------------------------------------------
// Coefficient functions of s = θ² (torchlie/_common.py: Coefficients, _ClosedForms; docs/theory.md eq. 4):
//   A = sin θ/θ, B = (1 − cos θ)/θ², C = (θ − sin θ)/θ³, D = (1 − (θ/2)cot(θ/2))/θ²,
//   E = (θ² + 2cos θ − 2)/(2θ⁴), F = (2θ − 3sin θ + θcos θ)/(2θ⁵).
// Below Threshold<T>::small the Taylor series (constants.h), above it the closed forms written in
// sin(θ/2) and cos(θ/2), which have no cancellation (B = 2 sin²(θ/2)/θ², sin θ = 2 sin(θ/2)cos(θ/2)).
// ------------------------------------------------------------------------------------------------
template <typename T>
struct Coefs {
  using Mask = decltype(T(0) < T(0));
  T s;
  Mask small;
  T sc, theta, sh, ch;  // s, θ, sin(θ/2), cos(θ/2) of the closed forms: at s, or at 2·small where unused

  C10_HOST_DEVICE explicit Coefs(T s_) : s(s_), small(s_ < T(Threshold<typename Real<T>::type>::small)) {
    sc = select(small, T(2 * Threshold<typename Real<T>::type>::small), s);  // "safe where"
    theta = sqrt_(sc);
    sincos_(T(0.5) * theta, &sh, &ch);
  }
  C10_HOST_DEVICE T a() const { return T(2) * sh * ch / theta; }  // closed-form A: sin θ = 2 sh ch
  C10_HOST_DEVICE T b() const {                                   // closed-form B = 2 sin²(θ/2)/θ²
    const T r = sh / theta;
    return T(2) * r * r;
  }
  C10_HOST_DEVICE T c() const { return (T(1) - a()) / sc; }
  C10_HOST_DEVICE T A() const { return select(small, series_A(s), a()); }
  C10_HOST_DEVICE T B() const { return select(small, series_B(s), b()); }
  C10_HOST_DEVICE T C() const { return select(small, series_C(s), c()); }
  C10_HOST_DEVICE T D() const { return select(small, series_D(s), (T(1) - T(0.5) * theta * ch / sh) / sc); }
  C10_HOST_DEVICE T E() const { return select(small, series_E(s), (T(0.5) - b()) / sc); }
  C10_HOST_DEVICE T F() const { return select(small, series_F(s), (T(3) * c() - b()) / (T(2) * sc)); }
};

// ------------------------------------------------------------------------------------------------
// Small vector and matrix helpers (row-major)
// ------------------------------------------------------------------------------------------------
template <typename T>
C10_HOST_DEVICE inline void cross(const T* a, const T* b, T* out) {
  T x = a[1] * b[2] - a[2] * b[1];
  T y = a[2] * b[0] - a[0] * b[2];
  T z = a[0] * b[1] - a[1] * b[0];
  out[0] = x;
  out[1] = y;
  out[2] = z;
}

// M·hat(u) for a 3×3 row-major M: row i is M[i, :] × u (18 products, where a product with hat(u)'s zeros has 27)
template <typename T>
C10_HOST_DEVICE inline void mul_hat3(const T* M, const T* u, T* out) {
  for (int i = 0; i < 3; ++i) cross(M + 3 * i, u, out + 3 * i);
}

// out = v + b·(w × v) + c·(w × (w × v)), i.e. (I + b·ŵ + c·ŵ²)·v: every SO(3) Jacobian (transposed or not)
template <typename T>
C10_HOST_DEVICE inline void jac_apply(const T* w, T b, T c, const T* v, T* out) {
  T wv[3], wwv[3];
  cross(w, v, wv);
  cross(w, wv, wwv);
  for (int i = 0; i < 3; ++i) out[i] = v[i] + b * wv[i] + c * wwv[i];
}

template <typename T>
C10_HOST_DEVICE inline void hat3(const T* v, T* M) {
  M[0] = T(0);  M[1] = -v[2]; M[2] = v[1];
  M[3] = v[2];  M[4] = T(0);  M[5] = -v[0];
  M[6] = -v[1]; M[7] = v[0];  M[8] = T(0);
}

template <typename T>
C10_HOST_DEVICE inline void matmul3(const T* X, const T* Y, T* out) {
  T tmp[9];
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) tmp[3 * i + j] = X[3 * i] * Y[j] + X[3 * i + 1] * Y[3 + j] + X[3 * i + 2] * Y[6 + j];
  for (int k = 0; k < 9; ++k) out[k] = tmp[k];
}

// M·v and Mᵀ·v for a 3×3 row-major M
template <typename T>
C10_HOST_DEVICE inline void mv3(const T* M, const T* v, T* out) {
  for (int i = 0; i < 3; ++i) out[i] = M[3 * i] * v[0] + M[3 * i + 1] * v[1] + M[3 * i + 2] * v[2];
}

template <typename T>
C10_HOST_DEVICE inline void tmv3(const T* M, const T* v, T* out) {
  for (int i = 0; i < 3; ++i) out[i] = M[i] * v[0] + M[3 + i] * v[1] + M[6 + i] * v[2];
}

// Rᵀ·G for 3×3 blocks with row strides rs (R) and gs (G): R and G may be blocks of 4×4 matrices
template <typename T>
C10_HOST_DEVICE inline void tmatmul3(const T* R, int rs, const T* G, int gs, T* out) {
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) out[3 * i + j] = R[i] * G[j] + R[rs + i] * G[gs + j] + R[2 * rs + i] * G[2 * gs + j];
}

// skew3_dual(M) = vee(M − Mᵀ) (torchlie/_common.py: skew3_dual)
template <typename T>
C10_HOST_DEVICE inline void skew3_dual(const T* M, T* v) {
  v[0] = M[7] - M[5];
  v[1] = M[2] - M[6];
  v[2] = M[3] - M[1];
}

// ------------------------------------------------------------------------------------------------
// SO(2) (torchlie/so2.py)
// ------------------------------------------------------------------------------------------------
template <typename T>
C10_HOST_DEVICE inline void so2_exp(const T* th, T* R) {
  T c, s;
  sincos_(th[0], &s, &c);
  R[0] = c; R[1] = -s;
  R[2] = s; R[3] = c;
}

template <typename T>
C10_HOST_DEVICE inline void so2_log(const T* R, T* th) {
  th[0] = atan2_(R[2] - R[1], R[0] + R[3]);
}

// θ̄ = (RᵀḠ)₁₀ − (RᵀḠ)₀₁
template <typename T>
C10_HOST_DEVICE inline void so2_exp_backward(const T* G, const T* th, T* gth) {
  T c, s;
  sincos_(th[0], &s, &c);
  T m10 = -s * G[0] + c * G[2], m01 = c * G[1] + s * G[3];
  gth[0] = m10 - m01;
}

// R̄ = R·[[0, −a], [a, 0]], a = ḡ/2 (log_cotangent with Jr⁻¹ = 1)
template <typename T>
C10_HOST_DEVICE inline void so2_log_backward(const T* g, const T* R, const T* /*th*/, T* GR) {
  T a = T(0.5) * g[0];
  GR[0] = R[1] * a; GR[1] = -R[0] * a;
  GR[2] = R[3] * a; GR[3] = -R[2] * a;
}

// ------------------------------------------------------------------------------------------------
// SO(3) (torchlie/so3.py)
// ------------------------------------------------------------------------------------------------
// Rodrigues: R = cos θ·I + A·ω^ + B·ωωᵀ with cos θ = 1 − B·θ² (so3._exp_impl); rs = row stride of R
// k = Coefs(|ω|²), computed once by callers that also need other coefficients of the same angle
template <typename T>
C10_HOST_DEVICE inline void so3_exp_rs(const T* w, const Coefs<T>& k, T* R, int rs) {
  T s = k.s;
  T A = k.A(), B = k.B();
  T c = T(1) - B * s;
  T Bx = B * w[0], By = B * w[1], Bz = B * w[2];
  T Ax = A * w[0], Ay = A * w[1], Az = A * w[2];
  R[0] = c + Bx * w[0];          R[1] = Bx * w[1] - Az;        R[2] = Bx * w[2] + Ay;
  R[rs] = By * w[0] + Az;        R[rs + 1] = c + By * w[1];    R[rs + 2] = By * w[2] - Ax;
  R[2 * rs] = Bz * w[0] - Ay;    R[2 * rs + 1] = Bz * w[1] + Ax; R[2 * rs + 2] = c + Bz * w[2];
}

template <typename T>
C10_HOST_DEVICE inline T norm2(const T* v) { return v[0] * v[0] + v[1] * v[1] + v[2] * v[2]; }

template <typename T>
C10_HOST_DEVICE inline void so3_exp(const T* w, T* R) { so3_exp_rs(w, Coefs<T>(norm2(w)), R, 3); }

// The column of S = (R + Rᵀ)/2 − cos θ·I with the largest diagonal (torch.argmax: the first of equals), rows r0,
// r1, r2 of R: (1 − cos θ)·n_k·n, the axis near π (so3._log_impl, docs/theory.md eq. 11)
template <typename T>
C10_HOST_DEVICE inline void so3_pi_column(const T* r0, const T* r1, const T* r2, T c, T* col) {
  const T d[3] = {r0[0] - c, r1[1] - c, r2[2] - c};
  const auto k1 = d[1] > d[0];
  const auto k2 = d[2] > select(k1, d[1], d[0]);
  const T* rows[3] = {r0, r1, r2};
  for (int i = 0; i < 3; ++i) {
    const T s0 = i == 0 ? d[0] : T(0.5) * (rows[i][0] + r0[i]);
    const T s1 = i == 1 ? d[1] : T(0.5) * (rows[i][1] + r1[i]);
    const T s2 = i == 2 ? d[2] : T(0.5) * (rows[i][2] + r2[i]);
    col[i] = select(k2, s2, select(k1, s1, s0));
  }
}

// Principal logarithm (so3._log_impl): θ = atan2(|v|/2, (tr R − 1)/2), v = skew3_dual(R); ω = v/(2A) away
// from π; near π (cos θ < pi_cos) the axis from the largest column of (R + Rᵀ)/2 − cos θ·I, signed by v.
template <typename T>
C10_HOST_DEVICE inline void so3_log_rs(const T* R, int rs, T* w) {
  const T* r0 = R;
  const T* r1 = R + rs;
  const T* r2 = R + 2 * rs;
  const T v[3] = {r2[1] - r1[2], r0[2] - r2[0], r1[0] - r0[1]};
  const T c = T(0.5) * (r0[0] + r1[1] + r2[2] - T(1));
  const T sn = T(0.5) * sqrt_(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
  const T theta = atan2_(sn, c);
  const auto near_pi = c < T(Threshold<typename Real<T>::type>::pi_cos);
  // generic branch (NaN input lands here, as in Python); A is evaluated at 0 where it is not used
  const T A = Coefs<T>(select(near_pi, T(0), theta * theta)).A();
  // near-π branch: the column of the symmetric part, normalised, signed by v
  T col[3];
  so3_pi_column(r0, r1, r2, c, col);
  const T norm = select(near_pi, sqrt_(col[0] * col[0] + col[1] * col[1] + col[2] * col[2]), T(1));
  T dot = T(0);
  for (int i = 0; i < 3; ++i) dot = dot + (col[i] / norm) * v[i];
  const T scale = select(dot < T(0), -theta, theta) / norm;
  for (int i = 0; i < 3; ++i) w[i] = select(near_pi, scale * col[i], v[i] / (T(2) * A));
}

template <typename T>
C10_HOST_DEVICE inline void so3_log(const T* R, T* w) { so3_log_rs(R, 3, w); }

// ω̄ = Jr(ω)ᵀ·skew3_dual(RᵀḠ), Jr(ω)ᵀ = I + B·ω^ + C·ω^² (exp_log_functions: exp_backward), with R = exp(ω)
// and ω's coefficients at hand
template <typename T>
C10_HOST_DEVICE inline void so3_exp_backward_at(const T* G, const T* w, const T* R, const Coefs<T>& k, T* gw) {
  T M[9], u[3];
  tmatmul3(R, 3, G, 3, M);
  skew3_dual(M, u);
  jac_apply(w, k.B(), k.C(), u, gw);
}

template <typename T>
C10_HOST_DEVICE inline void so3_exp_backward(const T* G, const T* w, T* gw) {
  T R[9];
  Coefs<T> k(norm2(w));
  so3_exp_rs(w, k, R, 3);
  so3_exp_backward_at(G, w, R, k, gw);
}

// R̄ = R·hat(u/2), u = Jr(ω)⁻ᵀ·ḡ, Jr(ω)⁻ᵀ = I − ½ω^ + D·ω^² (exp_log_functions: log_backward)
template <typename T>
C10_HOST_DEVICE inline void so3_log_backward(const T* g, const T* R, const T* w, T* GR) {
  T u[3], H[9];
  Coefs<T> k(norm2(w));
  jac_apply(w, T(-0.5), k.D(), g, u);
  for (int i = 0; i < 3; ++i) u[i] = T(0.5) * u[i];
  hat3(u, H);
  matmul3(R, H, GR);
}

// ------------------------------------------------------------------------------------------------
// SE(2) (torchlie/se2.py). Jr and Jr⁻¹ are [[p, q, ρx·u + ρy·v], [−q, p, −ρx·v + ρy·u], [0, 0, 1]]:
//   Jr:   p = A, q = θB, u = θC, v = −B;     Jr⁻¹: p = 1 − θ²D, q = −θ/2, u = θ(B/2 − pC), v = pB + θ²C/2
// ------------------------------------------------------------------------------------------------
template <typename T>
C10_HOST_DEVICE inline void se2_exp(const T* xi, T* X) {
  T th = xi[2];
  Coefs<T> k(th * th);
  T A = k.A(), tB = th * k.B();
  T c, s;
  sincos_(th, &s, &c);
  X[0] = c; X[1] = -s; X[2] = A * xi[0] - tB * xi[1];
  X[3] = s; X[4] = c;  X[5] = tB * xi[0] + A * xi[1];
  X[6] = T(0); X[7] = T(0); X[8] = T(1);
}

template <typename T>
C10_HOST_DEVICE inline void se2_log(const T* X, T* xi) {
  T th = atan2_(X[3] - X[1], X[0] + X[4]);
  T P = T(1) - th * th * Coefs<T>(th * th).D();
  T h = T(0.5) * th;
  xi[0] = P * X[2] + h * X[5];
  xi[1] = -h * X[2] + P * X[5];
  xi[2] = th;
}

// out = Jᵀ·d for J of the form above
template <typename T>
C10_HOST_DEVICE inline void se2_jac_t_apply(const T* xi, T p, T q, T u, T v, const T* d, T* out) {
  T x = xi[0], y = xi[1];
  out[0] = p * d[0] - q * d[1];
  out[1] = q * d[0] + p * d[1];
  out[2] = (x * u + y * v) * d[0] + (-x * v + y * u) * d[1] + d[2];
}

template <typename T>
C10_HOST_DEVICE inline void se2_exp_backward(const T* G, const T* xi, T* gxi) {
  T th = xi[2];
  T c, s;
  sincos_(th, &s, &c);
  // d = dual(TᵀḠ) = [(RᵀḠ_t)₀, (RᵀḠ_t)₁, (RᵀḠ_R)₁₀ − (RᵀḠ_R)₀₁]
  T d[3];
  d[0] = c * G[2] + s * G[5];
  d[1] = -s * G[2] + c * G[5];
  T m10 = -s * G[0] + c * G[3], m01 = c * G[1] + s * G[4];
  d[2] = m10 - m01;
  Coefs<T> k(th * th);
  T B = k.B();
  se2_jac_t_apply(xi, k.A(), th * B, th * k.C(), -B, d, gxi);
}

template <typename T>
C10_HOST_DEVICE inline void se2_log_backward(const T* g, const T* X, const T* xi, T* GX) {
  T th = xi[2];
  Coefs<T> k(th * th);
  T B = k.B(), C = k.C();
  T P = T(1) - th * th * k.D();
  T u[3];
  se2_jac_t_apply(xi, P, T(-0.5) * th, th * (T(0.5) * B - P * C), P * B + T(0.5) * th * th * C, g, u);
  // log_cotangent: [[R·[[0, −a], [a, 0]], R·u_ρ], [0, 0, 0]], a = u_θ/2
  T a = T(0.5) * u[2];
  GX[0] = X[1] * a; GX[1] = -X[0] * a; GX[2] = X[0] * u[0] + X[1] * u[1];
  GX[3] = X[4] * a; GX[4] = -X[3] * a; GX[5] = X[3] * u[0] + X[4] * u[1];
  GX[6] = T(0); GX[7] = T(0); GX[8] = T(0);
}

// ------------------------------------------------------------------------------------------------
// SE(3) (torchlie/se3.py)
// ------------------------------------------------------------------------------------------------
// Q(ρ, φ), the upper-right block of Jl(ξ) (se3._Q_TERMS, Barfoot & Furgale 2014, eq. 102):
//   ½ρ^ + C(φ^ρ^ + ρ^φ^ + φ^ρ^φ^) + E(φ^φ^ρ^ + ρ^φ^φ^ − 3φ^ρ^φ^) + F(φ^ρ^φ^φ^ + φ^φ^ρ^φ^)
// The products of P = φ^ and R = ρ^ that Q and its backward (csrc/group_ops.h: se3_Q_backward) use
template <typename T>
struct Se3QProducts {
  T P[9], R[9], PR[9], RP[9], PRP[9], PPR[9], RPP[9];
  C10_HOST_DEVICE Se3QProducts(const T* rho, const T* phi) {
    hat3(phi, P);
    hat3(rho, R);
    matmul3(P, R, PR);
    matmul3(R, P, RP);
    matmul3(PR, P, PRP);
    matmul3(P, PR, PPR);
    matmul3(RP, P, RPP);
  }
};

template <typename T>
C10_HOST_DEVICE inline void se3_Q(const T* rho, const T* phi, T C, T E, T F, T* Q) {
  const Se3QProducts<T> m(rho, phi);
  T PRPP[9], PPRP[9];
  matmul3(m.PRP, m.P, PRPP);
  matmul3(m.P, m.PRP, PPRP);
  for (int k = 0; k < 9; ++k)
    Q[k] = T(0.5) * m.R[k] + C * (m.PR[k] + m.RP[k] + m.PRP[k]) + E * (m.PPR[k] + m.RPP[k] - T(3) * m.PRP[k]) +
           F * (PRPP[k] + PPRP[k]);
}

// T = [[exp(φ), Jl(φ)·ρ], [0, 1]], Jl(φ)·ρ = ρ + B·φ×ρ + C·φ×(φ×ρ) (se3._exp_impl)
template <typename T>
C10_HOST_DEVICE inline void se3_exp(const T* xi, T* X) {
  const T* rho = xi;
  const T* phi = xi + 3;
  Coefs<T> k(norm2(phi));
  so3_exp_rs(phi, k, X, 4);
  T t[3];
  jac_apply(phi, k.B(), k.C(), rho, t);
  X[3] = t[0]; X[7] = t[1]; X[11] = t[2];
  X[12] = T(0); X[13] = T(0); X[14] = T(0); X[15] = T(1);
}

// φ = log(R), ρ = Jl(φ)⁻¹·t = t − ½φ×t + D·φ×(φ×t) (se3._log_impl)
template <typename T>
C10_HOST_DEVICE inline void se3_log(const T* X, T* xi) {
  T* phi = xi + 3;
  so3_log_rs(X, 4, phi);
  Coefs<T> k(norm2(phi));
  T t[3] = {X[3], X[7], X[11]};
  jac_apply(phi, T(-0.5), k.D(), t, xi);
}

// ξ̄ = Jr(ξ)ᵀ·dual(TᵀḠ), Jr(ξ) = [[Jr(φ), Q(−ρ, −φ)], [0, Jr(φ)]]
template <typename T>
C10_HOST_DEVICE inline void se3_exp_backward(const T* G, const T* xi, T* gxi) {
  const T* rho = xi;
  const T* phi = xi + 3;
  T R[9], M[9], d_rho[3], d_phi[3];
  Coefs<T> k(norm2(phi));
  so3_exp_rs(phi, k, R, 3);
  for (int i = 0; i < 3; ++i) d_rho[i] = R[i] * G[3] + R[3 + i] * G[7] + R[6 + i] * G[11];  // Rᵀ·Ḡ_t
  tmatmul3(R, 3, G, 4, M);                                                                 // Rᵀ·Ḡ_R
  skew3_dual(M, d_phi);
  T B = k.B(), C = k.C();
  jac_apply(phi, B, C, d_rho, gxi);  // Jr(φ)ᵀ·d_ρ
  T Q[9], mrho[3] = {-rho[0], -rho[1], -rho[2]}, mphi[3] = {-phi[0], -phi[1], -phi[2]};
  se3_Q(mrho, mphi, C, k.E(), k.F(), Q);
  T jd[3];
  jac_apply(phi, B, C, d_phi, jd);  // Jr(φ)ᵀ·d_φ
  for (int i = 0; i < 3; ++i) gxi[3 + i] = jd[i] + Q[i] * d_rho[0] + Q[3 + i] * d_rho[1] + Q[6 + i] * d_rho[2];
}

// T̄ = [[R·hat(u_φ/2), R·u_ρ], [0, 0]] with u = Jr(ξ)⁻ᵀ·ḡ; Jr(ξ)⁻¹ = [[Ji, −Ji·Q·Ji], [0, Ji]],
// Ji = Jr(φ)⁻¹, Q = Q(−ρ, −φ): u_ρ = Jiᵀ·ḡ_ρ, u_φ = Jiᵀ·(ḡ_φ − Qᵀ·u_ρ)
template <typename T>
C10_HOST_DEVICE inline void se3_log_backward(const T* g, const T* X, const T* xi, T* GX) {
  const T* rho = xi;
  const T* phi = xi + 3;
  Coefs<T> k(norm2(phi));
  T D = k.D();
  T u_rho[3], u_phi[3], Q[9], e[3];
  jac_apply(phi, T(-0.5), D, g, u_rho);
  T mrho[3] = {-rho[0], -rho[1], -rho[2]}, mphi[3] = {-phi[0], -phi[1], -phi[2]};
  se3_Q(mrho, mphi, k.C(), k.E(), k.F(), Q);
  for (int i = 0; i < 3; ++i) e[i] = g[3 + i] - (Q[i] * u_rho[0] + Q[3 + i] * u_rho[1] + Q[6 + i] * u_rho[2]);
  jac_apply(phi, T(-0.5), D, e, u_phi);
  T a[3] = {T(0.5) * u_phi[0], T(0.5) * u_phi[1], T(0.5) * u_phi[2]};
  T H[9];
  hat3(a, H);
  for (int i = 0; i < 3; ++i) {
    const T* r = X + 4 * i;  // row i of R
    for (int j = 0; j < 3; ++j) GX[4 * i + j] = r[0] * H[j] + r[1] * H[3 + j] + r[2] * H[6 + j];
    GX[4 * i + 3] = r[0] * u_rho[0] + r[1] * u_rho[1] + r[2] * u_rho[2];
  }
  GX[12] = T(0); GX[13] = T(0); GX[14] = T(0); GX[15] = T(0);
}

// ------------------------------------------------------------------------------------------------
// Non-finite input (README.md, "Non-finite input"; the Python backend: _common.nonfinite):
// a batch element with a NaN or ±Inf in the entries an op reads gets NaN in every output entry.
// x − x is 0 for a finite x and NaN for NaN or ±Inf (no -ffast-math: the compiler keeps it).
// ------------------------------------------------------------------------------------------------
template <int K, typename T>
C10_HOST_DEVICE inline T nonfinite(const T* x) {
  T p = x[0] - x[0];
  for (int k = 1; k < K; ++k) p = p + (x[k] - x[k]);
  return p;
}

// out·(1 + p): out itself where p = 0 (a −0 stays −0, which out + 0 would make +0), NaN where p is NaN
template <int K, typename T>
C10_HOST_DEVICE inline void mark(T* out, T p) {
  const T m = T(1) + p;
  for (int k = 0; k < K; ++k) out[k] = out[k] * m;
}

}  // namespace torchlie

#include "sim3.h"  // Sim(3), on the helpers above (before the op table, which expands its row)

namespace torchlie {

// ------------------------------------------------------------------------------------------------
// Op table: each op is apply(inputs…, output) on one batch element, with its per-element sizes.
// The device drivers (cpu.cpp, cuda.cu) loop over the batch and call Op::apply.
// READ: how many leading entries of the group input (x of exp, X of log) the maps read: all of a
// tangent or a rotation; the top rows of a homogeneous matrix (its last row is constant). exp and log
// mark every output entry with the non-finite marker of those entries; their backward passes every
// entry of the gradient the forward read (the gradient of an unread last row stays 0).
// ------------------------------------------------------------------------------------------------
#define TORCHLIE_OP1(NAME, FN, K0, KOUT, READ)                                            \
  struct NAME {                                                                           \
    static constexpr int nin = 1, k0 = K0, k1 = 0, k2 = 0, kout = KOUT;                   \
    template <typename T>                                                                 \
    C10_HOST_DEVICE static void apply(const T* a, const T*, const T*, T* out) {           \
      FN(a, out);                                                                         \
      mark<KOUT>(out, nonfinite<READ>(a));                                              \
    }                                                                                     \
  };
#define TORCHLIE_OP2(NAME, FN, K0, K1, KOUT)                                                 \
  struct NAME {                                                                              \
    static constexpr int nin = 2, k0 = K0, k1 = K1, k2 = 0, kout = KOUT;                     \
    template <typename T>                                                                    \
    C10_HOST_DEVICE static void apply(const T* a, const T* b, const T*, T* out) {            \
      FN(a, b, out);                                                                         \
      mark<KOUT>(out, nonfinite<K1>(b));                                                   \
    }                                                                                        \
  };
#define TORCHLIE_OP3(NAME, FN, K0, K1, K2, KOUT, READ)                                              \
  struct NAME {                                                                                     \
    static constexpr int nin = 3, k0 = K0, k1 = K1, k2 = K2, kout = KOUT;                           \
    template <typename T>                                                                           \
    C10_HOST_DEVICE static void apply(const T* a, const T* b, const T* c, T* out) {                 \
      FN(a, b, c, out);                                                                             \
      mark<READ>(out, nonfinite<READ>(b));                                                        \
    }                                                                                               \
  };

// the four ops of each group (csrc/constants.h: TORCHLIE_GROUPS, the sizes from torchlie/_group.py)
#define TORCHLIE_GROUP_OPS(grp, Grp, DOF, N, READ, ...)                                    \
  TORCHLIE_OP1(Grp##Exp, grp##_exp, DOF, N * N, DOF)                                        \
  TORCHLIE_OP1(Grp##Log, grp##_log, N * N, DOF, READ)                                       \
  TORCHLIE_OP2(Grp##ExpBackward, grp##_exp_backward, N * N, DOF, DOF)                       \
  TORCHLIE_OP3(Grp##LogBackward, grp##_log_backward, DOF, N * N, DOF, N * N, READ)
TORCHLIE_GROUPS(TORCHLIE_GROUP_OPS, _)

}  // namespace torchlie
