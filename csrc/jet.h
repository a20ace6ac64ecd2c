// Forward-mode derivatives of lie.h's per-element maths: a jet is a value with its derivatives along K
// directions, x + Σ_k d_k·ε_k with ε_j·ε_k = 0. Evaluating a function written for a scalar type T (lie.h's
// style: float, double or simd.h's FloatPack/DoublePack; branch-free with select) on Jet<T, K> gives its value and its
// K directional derivatives in one pass, by the chain rule of every operation below.
//
// jet_seed + the function + jet_pullback give a first-order backward pass (a vector-Jacobian product)
// from the forward formula alone, exact to rounding: the derivative of each select branch is that
// branch's derivative, as autograd gives for torch.where, so below a Taylor switch it is the series'
// derivative and above it the closed form's. The functions these serve evaluate their closed forms only
// where they are finite (the "safe where" of docs/theory.md eq. 5), so no NaN reaches a derivative.
#pragma once

#include <c10/macros/Macros.h>

#include <type_traits>

#include "lie.h"  // the scalar sin_, cos_, sqrt_, atan2_, exp_, expm1_, log_ and select the jet rules call

namespace torchlie {

template <typename T, int K>
struct Jet {
  T v;     // the value
  T d[K];  // its derivatives along the K directions

  Jet() = default;
  // a constant: T(a) with zero derivatives (a: a number, or a T)
  template <typename S, typename = typename std::enable_if<!std::is_same<S, Jet>::value>::type>
  C10_HOST_DEVICE Jet(S a) : v(T(a)) {
    for (int k = 0; k < K; ++k) d[k] = T(0);
  }

  C10_HOST_DEVICE Jet operator-() const {
    Jet r;
    r.v = -v;
    for (int k = 0; k < K; ++k) r.d[k] = -d[k];
    return r;
  }
  friend C10_HOST_DEVICE Jet operator+(const Jet& a, const Jet& b) {
    Jet r;
    r.v = a.v + b.v;
    for (int k = 0; k < K; ++k) r.d[k] = a.d[k] + b.d[k];
    return r;
  }
  friend C10_HOST_DEVICE Jet operator-(const Jet& a, const Jet& b) {
    Jet r;
    r.v = a.v - b.v;
    for (int k = 0; k < K; ++k) r.d[k] = a.d[k] - b.d[k];
    return r;
  }
  friend C10_HOST_DEVICE Jet operator*(const Jet& a, const Jet& b) {
    Jet r;
    r.v = a.v * b.v;
    for (int k = 0; k < K; ++k) r.d[k] = a.d[k] * b.v + a.v * b.d[k];
    return r;
  }
  friend C10_HOST_DEVICE Jet operator/(const Jet& a, const Jet& b) {
    Jet r;
    r.v = a.v / b.v;
    const T inv = T(1) / b.v;
    for (int k = 0; k < K; ++k) r.d[k] = (a.d[k] - r.v * b.d[k]) * inv;
    return r;
  }
  // comparisons compare values (the mask type of T: bool, or simd.h's lane mask)
  friend C10_HOST_DEVICE auto operator<(const Jet& a, const Jet& b) -> decltype(a.v < b.v) { return a.v < b.v; }
  friend C10_HOST_DEVICE auto operator>(const Jet& a, const Jet& b) -> decltype(a.v > b.v) { return a.v > b.v; }
  friend C10_HOST_DEVICE auto operator==(const Jet& a, const Jet& b) -> decltype(a.v == b.v) { return a.v == b.v; }
  friend C10_HOST_DEVICE auto operator>=(const Jet& a, const Jet& b) -> decltype(a.v >= b.v) { return a.v >= b.v; }
};

template <typename T, int K>
struct Real<Jet<T, K>> {
  using type = typename Real<T>::type;
};

// select on a lane mask (SIMD jets); a bool mask takes lie.h's select(bool, T, T)
template <typename M, typename T, int K, typename = typename std::enable_if<!std::is_same<M, bool>::value>::type>
C10_HOST_DEVICE inline Jet<T, K> select(M m, const Jet<T, K>& a, const Jet<T, K>& b) {
  Jet<T, K> r;
  r.v = select(m, a.v, b.v);
  for (int k = 0; k < K; ++k) r.d[k] = select(m, a.d[k], b.d[k]);
  return r;
}

// f(a) with derivative f'(a)·da
template <typename T, int K>
C10_HOST_DEVICE inline Jet<T, K> chain(const Jet<T, K>& a, T value, T slope) {
  Jet<T, K> r;
  r.v = value;
  for (int k = 0; k < K; ++k) r.d[k] = slope * a.d[k];
  return r;
}

// sin and cos of a jet: both need both of the value (one joint evaluation)
template <typename T, int K>
C10_HOST_DEVICE inline void sincos_(const Jet<T, K>& a, Jet<T, K>* s, Jet<T, K>* c) {
  T sv, cv;
  sincos_(a.v, &sv, &cv);
  *s = chain(a, sv, cv);
  *c = chain(a, cv, -sv);
}

template <typename T, int K>
C10_HOST_DEVICE inline Jet<T, K> sin_(const Jet<T, K>& a) {
  T sv, cv;
  sincos_(a.v, &sv, &cv);
  return chain(a, sv, cv);
}

template <typename T, int K>
C10_HOST_DEVICE inline Jet<T, K> cos_(const Jet<T, K>& a) {
  T sv, cv;
  sincos_(a.v, &sv, &cv);
  return chain(a, cv, -sv);
}

// d√a = da/(2√a): infinite at a = 0 (callers take square roots of positive numbers only)
template <typename T, int K>
C10_HOST_DEVICE inline Jet<T, K> sqrt_(const Jet<T, K>& a) {
  const T r = sqrt_(a.v);
  return chain(a, r, T(0.5) / r);
}

// Sim(3)'s scale (csrc/sim3.h): d e^a = e^a·da, d expm1(a) = e^a·da, d log a = da/a
template <typename T, int K>
C10_HOST_DEVICE inline Jet<T, K> exp_(const Jet<T, K>& a) {
  const T e = exp_(a.v);
  return chain(a, e, e);
}

template <typename T, int K>
C10_HOST_DEVICE inline Jet<T, K> expm1_(const Jet<T, K>& a) { return chain(a, expm1_(a.v), exp_(a.v)); }

template <typename T, int K>
C10_HOST_DEVICE inline Jet<T, K> log_(const Jet<T, K>& a) { return chain(a, log_(a.v), T(1) / a.v); }

// d atan2(y, x) = (x·dy − y·dx)/(x² + y²)
template <typename T, int K>
C10_HOST_DEVICE inline Jet<T, K> atan2_(const Jet<T, K>& y, const Jet<T, K>& x) {
  Jet<T, K> r;
  r.v = atan2_(y.v, x.v);
  const T inv = T(1) / (x.v * x.v + y.v * y.v);
  for (int k = 0; k < K; ++k) r.d[k] = (x.v * y.d[k] - y.v * x.d[k]) * inv;
  return r;
}

// The K inputs x as jets along the coordinate directions: x_i + ε_i
template <int K, typename T>
C10_HOST_DEVICE inline void jet_seed(const T* x, Jet<T, K>* xj) {
  for (int i = 0; i < K; ++i) {
    xj[i].v = x[i];
    for (int k = 0; k < K; ++k) xj[i].d[k] = T(i == k ? 1 : 0);
  }
}

// The vector-Jacobian product of the NOUT outputs y (jets along the K seeded inputs): gx_k = Σ_j G_j·∂y_j/∂x_k
template <int K, int NOUT, typename T>
C10_HOST_DEVICE inline void jet_pullback(const T* G, const Jet<T, K>* y, T* gx) {
  for (int k = 0; k < K; ++k) {
    T s = T(0);
    for (int j = 0; j < NOUT; ++j) s = s + G[j] * y[j].d[k];
    gx[k] = s;
  }
}

// The forward-mode derivative of an op (lie.h's and the element ops' Op::apply, one or two inputs): the op on
// the jets x + t·ε. Inputs: the op's, then the tangents of all of them in one, flat (K0 + K1 entries, the layout
// of the backward op's gradient); output: the output's tangent. The op's non-finite rule carries over: a
// non-finite input entry read makes the value NaN, and so its tangent.
template <typename Op>
struct JvpOp {
  static constexpr int kt = Op::k0 + (Op::nin > 1 ? Op::k1 : 0);
  static constexpr int nin = Op::nin + 1, k0 = Op::k0, k1 = Op::nin > 1 ? Op::k1 : kt, k2 = Op::nin > 1 ? kt : 0;
  static constexpr int kout = Op::kout;
  template <typename T>
  C10_HOST_DEVICE static void apply(const T* a, const T* b, const T* c, T* dy) {
    static_assert(Op::nin == 1 || Op::nin == 2, "JvpOp: ops of one or two inputs");
    const T* t = Op::nin > 1 ? c : b;
    Jet<T, 1> aj[Op::k0], bj[Op::nin > 1 && Op::k1 > 0 ? Op::k1 : 1], yj[Op::kout];
    for (int i = 0; i < Op::k0; ++i) {
      aj[i].v = a[i];
      aj[i].d[0] = t[i];
    }
    if (Op::nin > 1) {
      for (int i = 0; i < Op::k1; ++i) {
        bj[i].v = b[i];
        bj[i].d[0] = t[Op::k0 + i];
      }
    }
    Op::template apply<Jet<T, 1>>(aj, bj, nullptr, yj);
    for (int j = 0; j < Op::kout; ++j) dy[j] = yj[j].d[0];
  }
};

}  // namespace torchlie
