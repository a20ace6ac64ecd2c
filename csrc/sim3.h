// Sim(3) (torchlie/sim3.py): the per-element maths of exp, log and their first-order backward passes, in
// lie.h's style: inline functions of a scalar type T (float, double, or on the CPU simd.h's SIMD packs
// FloatPack and DoublePack), branch-free (both sides of every select are computed, and both are finite: the "safe where").
// lie.h includes this file before its op table, which makes the four ops of the TORCHLIE_GROUPS row of
// sim3 (constants.h) and applies the non-finite rule; it uses lie.h's helpers (Coefs, cross, so3_*).
//
// Layouts: tangent [ρ, φ, σ] (7); element [[e^σ·R, t], [0, 1]], 4×4 row-major, of which the maps read the
// top three rows. Every function names the Python function it mirrors and uses its formulas, thresholds
// (Sim3Threshold) and series coefficients (sim3_series_*), both generated into constants.h from
// torchlie/sim3.py's tables, so the two backends agree to rounding (tests/test_cpp.py).
#pragma once

namespace torchlie {

// float/double overloads of the libm functions Sim(3) adds, callable on host and device (simd.h has the packs')
C10_HOST_DEVICE inline float exp_(float x) { return expf(x); }
C10_HOST_DEVICE inline double exp_(double x) { return exp(x); }
C10_HOST_DEVICE inline float expm1_(float x) { return expm1f(x); }
C10_HOST_DEVICE inline double expm1_(double x) { return expm1(x); }
C10_HOST_DEVICE inline float log_(float x) { return logf(x); }
C10_HOST_DEVICE inline double log_(double x) { return log(x); }

template <typename T>
C10_HOST_DEVICE inline T dot3(const T* a, const T* b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

// dA/ds and dB/ds (torchlie/_common.py Coefficients.dA, dB): the Taylor series below the switch, else the
// closed forms ½(C − B) and (A − 2B)/(2s) of _ClosedForms, at Coefs' substitute s where the series is used
template <typename T>
C10_HOST_DEVICE inline T coefs_dA(const Coefs<T>& k) {
  return select(k.small, series_dA(k.s), T(0.5) * (k.c() - k.b()));
}

template <typename T>
C10_HOST_DEVICE inline T coefs_dB(const Coefs<T>& k) {
  return select(k.small, series_dB(k.s), (k.a() - T(2) * k.b()) / (T(2) * k.sc));
}

// ------------------------------------------------------------------------------------------------
// W(φ, σ) = a·I + b·φ^ + c·φ^², the translation part of exp (sim3._w_coefs; docs/theory.md eq. 25), and
// with `derivatives` the partial derivatives the Jacobians need: a' = da/dσ, b_s = ∂b/∂θ², c_s, b_σ = ∂b/∂σ,
// c_σ. With A, B (and A', B') of Coefs, E = e^σ, ζ = σ² + θ², the closed forms
//     a = expm1(σ)/σ,   b = (σ·E·A − expm1(σ) + E·B·θ²)/ζ,   c = (σ·E·B + a − E·A)/ζ,
//     a' = (E − a)/σ,   b_s = (E·(σ·A' + B + θ²·B') − b)/ζ,   c_s = (E·(σ·B' − A') − c)/ζ,
//     b_σ = (E·((1 + σ)·A − cos θ) − 2σ·b)/ζ,   c_σ = (E·((1 + σ)·B − A) + a' − 2σ·c)/ζ,
// and below ζ = small (a, a': σ² = small) the double series in σ and θ² (constants.h, sim3_series_*).
// ------------------------------------------------------------------------------------------------
template <typename T>
struct Sim3W {
  T E;        // e^σ
  T a, b, c;  // W = a·I + b·φ^ + c·φ^²
  T da, b_s, c_s, b_sigma, c_sigma;  // with `derivatives` only

  Sim3W() = default;
  C10_HOST_DEVICE Sim3W(T sigma, const Coefs<T>& k, bool derivatives = false) {
    const T small = T(Sim3Threshold<typename Real<T>::type>::small);
    const T s = k.s, sigma2 = sigma * sigma, zeta = sigma2 + s;
    const auto near = zeta < small;          // b, c and their derivatives: the double series
    const auto near_sigma = sigma2 < small;  // a and a': the series in σ
    // "Safe where" (docs/theory.md eq. 5): each branch finite at every input. The series are evaluated at 0
    // where unused (no overflow of high powers), the closed forms divide by 2·small there instead of by σ or ζ.
    const T ss = select(near, s, T(0)), sn = select(near_sigma, sigma, T(0));
    const T sigma_c = select(near_sigma, T(2) * small, sigma), zeta_c = select(near, T(2) * small, zeta);
    const T A = k.A(), B = k.B();
    // the series only where some lane needs them: a lane's value depends on that lane alone, and a pack far from
    // σ = θ = 0 (or a scalar) skips them
    const bool series = any_lane(near), series_sigma = any_lane(near_sigma);
    E = exp_(sigma);
    a = expm1_(sigma_c) / sigma_c;
    if (series_sigma) a = select(near_sigma, sim3_series_a(sn), a);
    b = (sigma * E * A - expm1_(sigma) + E * B * s) / zeta_c;
    c = (sigma * E * B + a - E * A) / zeta_c;
    if (series) {
      b = select(near, sim3_series_b(sn, ss), b);
      c = select(near, sim3_series_c(sn, ss), c);
    }
    if (!derivatives) {
      da = b_s = c_s = b_sigma = c_sigma = T(0);
      return;
    }
    const T dA = coefs_dA(k), dB = coefs_dB(k);
    const T cos = T(1) - B * s;
    da = (exp_(sigma_c) - a) / sigma_c;
    if (series_sigma) da = select(near_sigma, sim3_series_da(sn), da);
    b_s = (E * (sigma * dA + B + s * dB) - b) / zeta_c;
    c_s = (E * (sigma * dB - dA) - c) / zeta_c;
    b_sigma = (E * ((T(1) + sigma) * A - cos) - T(2) * sigma * b) / zeta_c;
    c_sigma = (E * ((T(1) + sigma) * B - A) + da - T(2) * sigma * c) / zeta_c;
    if (series) {
      b_s = select(near, sim3_series_b_s(sn, ss), b_s);
      c_s = select(near, sim3_series_c_s(sn, ss), c_s);
      b_sigma = select(near, sim3_series_b_sigma(sn, ss), b_sigma);
      c_sigma = select(near, sim3_series_c_sigma(sn, ss), c_sigma);
    }
  }
};

// W⁻¹ = α·I + β·φ^ + γ·φ^² (sim3._w_inv_coefs; docs/theory.md eq. 26): with p = a − c·θ², Δ = p² + b²·θ²,
// α = 1/a, β = −b/Δ, γ = (b² − c·p)/(a·Δ)
template <typename T>
struct Sim3WInv {
  T alpha, beta, gamma;
  C10_HOST_DEVICE Sim3WInv(const Sim3W<T>& w, T s) {
    const T p = w.a - w.c * s;
    const T delta = p * p + w.b * w.b * s;
    alpha = T(1) / w.a;
    beta = -w.b / delta;
    gamma = (w.b * w.b - w.c * p) / (w.a * delta);
  }
};

// out = (a·I + b·φ^ + c·φ^²)·v = a·v + b·φ×v + c·φ×(φ×v) (sim3._w_apply); its transpose is (a, −b, c)
template <typename T>
C10_HOST_DEVICE inline void sim3_w_apply(T a, T b, T c, const T* phi, const T* v, T* out) {
  T pv[3], ppv[3];
  cross(phi, v, pv);
  cross(phi, pv, ppv);
  for (int i = 0; i < 3; ++i) out[i] = a * v[i] + b * pv[i] + c * ppv[i];
}

// out = (∂(Wρ)/∂φ)ᵀ·u for ∂(Wρ)/∂φ = −b·ρ^ + c·((φ·ρ)I + φρᵀ − 2ρφᵀ) + 2·(b_s·φ×ρ + c_s·φ×(φ×ρ))·φᵀ
// (sim3._jac_parts: d_phi), i.e. b·ρ×u + c·((φ·ρ)u + (φ·u)ρ − 2(ρ·u)φ) + 2·((b_s·φ×ρ + c_s·φ×(φ×ρ))·u)·φ
template <typename T>
C10_HOST_DEVICE inline void sim3_dphi_t_apply(const T* rho, const T* phi, const Sim3W<T>& w, const T* u, T* out) {
  T pr[3], ppr[3], ru[3];
  cross(phi, rho, pr);
  cross(phi, pr, ppr);
  cross(rho, u, ru);
  const T radial = T(2) * (w.b_s * dot3(pr, u) + w.c_s * dot3(ppr, u));
  const T phi_rho = dot3(phi, rho), phi_u = dot3(phi, u), rho_u = dot3(rho, u);
  for (int i = 0; i < 3; ++i)
    out[i] = w.b * ru[i] + w.c * (phi_rho * u[i] + phi_u * rho[i] - T(2) * rho_u * phi[i]) + radial * phi[i];
}

// ------------------------------------------------------------------------------------------------
// exp and log (sim3._exp_impl, _log_impl)
// ------------------------------------------------------------------------------------------------
// X = [[e^σ·exp(φ), W·ρ], [0, 1]]; Rodrigues and W share the coefficients of θ²
template <typename T>
C10_HOST_DEVICE inline void sim3_exp(const T* xi, T* X) {
  const T* rho = xi;
  const T* phi = xi + 3;
  const Coefs<T> k(norm2(phi));
  const Sim3W<T> w(xi[6], k);
  so3_exp_rs(phi, k, X, 4);
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) X[4 * i + j] = w.E * X[4 * i + j];
  T t[3];
  sim3_w_apply(w.a, w.b, w.c, phi, rho, t);
  X[3] = t[0]; X[7] = t[1]; X[11] = t[2];
  X[12] = T(0); X[13] = T(0); X[14] = T(0); X[15] = T(1);
}

// σ = ½·log(‖M‖²_F/3) (the scale of the block M = s·R), φ = SO(3)'s log of R = M·e^{−σ}, ρ = W⁻¹·t
template <typename T>
C10_HOST_DEVICE inline void sim3_log(const T* X, T* xi) {
  T s2 = T(0);
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) s2 = s2 + X[4 * i + j] * X[4 * i + j];
  const T sigma = T(0.5) * log_(s2 / T(3));
  const T inv = exp_(-sigma);
  T R[9];
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) R[3 * i + j] = X[4 * i + j] * inv;
  T* phi = xi + 3;
  so3_log_rs(R, 3, phi);
  const T s = norm2(phi);
  const Coefs<T> k(s);
  const Sim3WInv<T> wi(Sim3W<T>(sigma, k), s);
  const T t[3] = {X[3], X[7], X[11]};
  sim3_w_apply(wi.alpha, wi.beta, wi.gamma, phi, t, xi);
  xi[6] = sigma;
}

// ------------------------------------------------------------------------------------------------
// The backward passes (_common.exp_log_functions with sim3's pieces; docs/theory.md eqs. 27, 29, 31-32).
// Jr(ξ) = [[e^{−σ}Rᵀ·[W, ∂(Wρ)/∂φ, (∂W/∂σ)·ρ]], [0, Jr(φ), 0], [0, 0, 1]] (sim3._jac_right),
// Jr(ξ)⁻¹ = [[e^σ·W⁻¹R, −W⁻¹·∂(Wρ)/∂φ·Jr(φ)⁻¹, −W⁻¹·(∂W/∂σ)·ρ], [0, Jr(φ)⁻¹, 0], [0, 0, 1]] (_jac_right_inv),
// with (∂W/∂σ)·ρ = a'·ρ + b_σ·φ×ρ + c_σ·φ×(φ×ρ); both applied transposed, never formed.
// ------------------------------------------------------------------------------------------------
// ξ̄ = Jr(ξ)ᵀ·d, d = dual(XᵀḠ) = [Mᵀ·Ḡ_t, skew3_dual(Mᵀ·Ḡ_M), tr(Mᵀ·Ḡ_M)] with M = e^σ·R (sim3._dual):
// with u = e^{−σ}R·d_ρ, ξ̄_ρ = Wᵀ·u, ξ̄_φ = (∂(Wρ)/∂φ)ᵀ·u + Jr(φ)ᵀ·d_φ, ξ̄_σ = ((∂W/∂σ)·ρ)·u + d_σ
template <typename T>
C10_HOST_DEVICE inline void sim3_exp_backward(const T* G, const T* xi, T* gxi) {
  const T* rho = xi;
  const T* phi = xi + 3;
  const T sigma = xi[6];
  const Coefs<T> k(norm2(phi));
  const Sim3W<T> w(sigma, k, true);
  T R[9], M[9], N[9], d_rho[3], d_phi[3];
  so3_exp_rs(phi, k, R, 3);
  for (int i = 0; i < 9; ++i) M[i] = w.E * R[i];
  for (int i = 0; i < 3; ++i) d_rho[i] = M[i] * G[3] + M[3 + i] * G[7] + M[6 + i] * G[11];  // Mᵀ·Ḡ_t
  tmatmul3(M, 3, G, 4, N);                                                                 // Mᵀ·Ḡ_M
  skew3_dual(N, d_phi);
  const T d_sigma = N[0] + N[4] + N[8];
  const T inv = exp_(-sigma);
  T u[3];
  for (int i = 0; i < 3; ++i) u[i] = inv * (R[3 * i] * d_rho[0] + R[3 * i + 1] * d_rho[1] + R[3 * i + 2] * d_rho[2]);
  sim3_w_apply(w.a, -w.b, w.c, phi, u, gxi);  // Wᵀ·u
  T dphi_u[3], jd[3], ds[3];
  sim3_dphi_t_apply(rho, phi, w, u, dphi_u);
  jac_apply(phi, k.B(), k.C(), d_phi, jd);  // Jr(φ)ᵀ·d_φ
  for (int i = 0; i < 3; ++i) gxi[3 + i] = dphi_u[i] + jd[i];
  sim3_w_apply(w.da, w.b_sigma, w.c_sigma, phi, rho, ds);
  gxi[6] = dot3(ds, u) + d_sigma;
}

// X̄ = log_cotangent(X, u), u = Jr(ξ)⁻ᵀ·ḡ: with v = W⁻ᵀ·ḡ_ρ, u_ρ = e^σ·Rᵀ·v,
// u_φ = Jr(φ)⁻ᵀ·(ḡ_φ − (∂(Wρ)/∂φ)ᵀ·v), u_σ = ḡ_σ − ((∂W/∂σ)·ρ)·v; then (sim3._log_cotangent)
// X̄ = (M/s²)·[[½u_φ^ + (u_σ/3)·I, u_ρ]] on the top rows, 0 on the last, M the block of X, s² = ‖M‖²_F/3
template <typename T>
C10_HOST_DEVICE inline void sim3_log_backward(const T* g, const T* X, const T* xi, T* GX) {
  const T* rho = xi;
  const T* phi = xi + 3;
  const T s = norm2(phi);
  const Coefs<T> k(s);
  const Sim3W<T> w(xi[6], k, true);
  const Sim3WInv<T> wi(w, s);
  T v[3], R[9], u_rho[3], dv[3], e[3], u_phi[3], ds[3];
  sim3_w_apply(wi.alpha, -wi.beta, wi.gamma, phi, g, v);  // W⁻ᵀ·ḡ_ρ
  so3_exp_rs(phi, k, R, 3);
  for (int i = 0; i < 3; ++i) u_rho[i] = w.E * (R[i] * v[0] + R[3 + i] * v[1] + R[6 + i] * v[2]);
  sim3_dphi_t_apply(rho, phi, w, v, dv);
  for (int i = 0; i < 3; ++i) e[i] = g[3 + i] - dv[i];
  jac_apply(phi, T(-0.5), k.D(), e, u_phi);  // Jr(φ)⁻ᵀ·e
  sim3_w_apply(w.da, w.b_sigma, w.c_sigma, phi, rho, ds);
  const T u_sigma = g[6] - dot3(ds, v);
  T s2 = T(0);
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) s2 = s2 + X[4 * i + j] * X[4 * i + j];
  s2 = s2 / T(3);
  const T h[3] = {T(0.5) * u_phi[0], T(0.5) * u_phi[1], T(0.5) * u_phi[2]};
  T C[9];
  hat3(h, C);
  const T third = u_sigma / T(3);
  C[0] = C[0] + third; C[4] = C[4] + third; C[8] = C[8] + third;
  for (int i = 0; i < 3; ++i) {
    const T p[3] = {X[4 * i] / s2, X[4 * i + 1] / s2, X[4 * i + 2] / s2};  // row i of M/s²
    for (int j = 0; j < 3; ++j) GX[4 * i + j] = p[0] * C[j] + p[1] * C[3 + j] + p[2] * C[6 + j];
    GX[4 * i + 3] = dot3(p, u_rho);
  }
  GX[12] = T(0); GX[13] = T(0); GX[14] = T(0); GX[15] = T(0);
}

}  // namespace torchlie
