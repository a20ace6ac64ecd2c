// SIMD packs of 8 floats for the CPU kernels, with the operations lie.h uses: arithmetic, comparisons,
// select, sqrt, sin, cos and atan2. Written with GCC/Clang vector extensions, so the compiler emits the
// target's SIMD instructions (AVX2 when built with -mavx2, SSE otherwise) and no intrinsics are needed.
//
// sin/cos: Cody–Waite reduction by π/2 in double precision (exact to rounding for |x| < 2²⁰π, and
// well behaved far beyond), then the Cephes single-precision minimax polynomials on [−π/4, π/4].
// atan2: reduction to [0, tan(π/8)] and the Cephes atanf polynomial. Both are within 2 ulp of libm
// on their domain (tests/test_cpp.py compares the C++ float32 results with the Python backend's).
#pragma once

#if defined(__GNUC__) && !defined(__CUDACC__)
#define TORCHLIE_HAVE_SIMD 1

#include <stdint.h>

#include "constants.h"

namespace torchlie {

struct F8;

struct M8 {  // lane mask: all ones or zero per lane
  typedef int32_t v __attribute__((vector_size(32)));
  v m;
  M8 operator&(M8 o) const { return {m & o.m}; }
  M8 operator|(M8 o) const { return {m | o.m}; }
  M8 operator!() const { return {~m}; }
};

struct F8 {
  typedef float v __attribute__((vector_size(32)));
  v x;
  F8() = default;
  F8(v x_) : x(x_) {}
  F8(float a) : x(v{} + a) {}
  F8(double a) : x(v{} + static_cast<float>(a)) {}
  F8(int a) : x(v{} + static_cast<float>(a)) {}
  F8 operator-() const { return {-x}; }
  friend F8 operator+(F8 a, F8 b) { return {a.x + b.x}; }
  friend F8 operator-(F8 a, F8 b) { return {a.x - b.x}; }
  friend F8 operator*(F8 a, F8 b) { return {a.x * b.x}; }
  friend F8 operator/(F8 a, F8 b) { return {a.x / b.x}; }
  friend M8 operator<(F8 a, F8 b) { return {a.x < b.x}; }
  friend M8 operator>(F8 a, F8 b) { return {a.x > b.x}; }
  friend M8 operator==(F8 a, F8 b) { return {a.x == b.x}; }
};

template <>
struct Real<F8> {
  using type = float;
};

inline F8 select(M8 m, F8 a, F8 b) { return {m.m ? a.x : b.x}; }

inline F8 sqrt_(F8 a) {
  F8 r;
  for (int l = 0; l < 8; ++l) r.x[l] = __builtin_sqrtf(a.x[l]);
  return r;
}

namespace simd_detail {
typedef double d4 __attribute__((vector_size(32)));
typedef int32_t i8 __attribute__((vector_size(32)));

inline F8 abs(F8 a) {
  i8 b = reinterpret_cast<i8&>(a.x) & 0x7fffffff;
  return {reinterpret_cast<F8::v&>(b)};
}

inline F8 flip_sign(F8 a, i8 mask) {  // a with its sign flipped where mask has the sign bit set
  i8 b = reinterpret_cast<i8&>(a.x) ^ (mask & static_cast<int32_t>(0x80000000u));
  return {reinterpret_cast<F8::v&>(b)};
}

// x = j·π/2 + r, |r| ≤ π/4; j rounded in double, r = x − j·π/2 with π/2 in two parts (double)
inline void reduce(F8 x, F8* r, i8* q) {
  F8 j;
  for (int l = 0; l < 8; ++l) j.x[l] = __builtin_rintf(x.x[l] * 0.636619772367581343f);
  d4 lo{}, hi{};
  for (int l = 0; l < 4; ++l) {
    lo[l] = (static_cast<double>(x.x[l]) - static_cast<double>(j.x[l]) * 1.5707963267341256) -
            static_cast<double>(j.x[l]) * 6.077100506506192e-11;
    hi[l] = (static_cast<double>(x.x[l + 4]) - static_cast<double>(j.x[l + 4]) * 1.5707963267341256) -
            static_cast<double>(j.x[l + 4]) * 6.077100506506192e-11;
  }
  for (int l = 0; l < 4; ++l) {
    r->x[l] = static_cast<float>(lo[l]);
    r->x[l + 4] = static_cast<float>(hi[l]);
  }
  *q = __builtin_convertvector(j.x, i8);
}

inline void sincos(F8 x, F8* s, F8* c) {
  F8 r;
  i8 q;
  reduce(x, &r, &q);
  const F8 z = r * r;
  const F8 sp = ((F8(-1.9515295891e-4f) * z + F8(8.3321608736e-3f)) * z + F8(-1.6666654611e-1f)) * z * r + r;
  const F8 cp = ((F8(2.443315711809948e-5f) * z + F8(-1.388731625493765e-3f)) * z + F8(4.166664568298827e-2f)) * z * z -
                F8(0.5f) * z + F8(1.0f);
  const M8 swap{(q & 1) != 0};
  *s = flip_sign(select(swap, cp, sp), (q & 2) << 30);
  *c = flip_sign(select(swap, sp, cp), ((q + 1) & 2) << 30);
}

// atan(a) for a ∈ [0, 1]
inline F8 atan01(F8 a) {
  const M8 big = F8(0.4142135623730950f) < a;  // tan(π/8)
  const F8 t = select(big, (a - F8(1.0f)) / (a + F8(1.0f)), a);
  const F8 z = t * t;
  const F8 p = (((F8(8.05374449538e-2f) * z + F8(-1.38776856032e-1f)) * z + F8(1.99777106478e-1f)) * z +
                F8(-3.33329491539e-1f)) * z * t + t;
  return select(big, F8(0.785398163397448310f) + p, p);
}
}  // namespace simd_detail

inline F8 sin_(F8 a) {
  F8 s, c;
  simd_detail::sincos(a, &s, &c);
  return s;
}

inline F8 cos_(F8 a) {
  F8 s, c;
  simd_detail::sincos(a, &s, &c);
  return c;
}

// atan2(y, x) ∈ [−π, π], the quadrant from the signs of x and y, atan2(±0, x) = ±0 or ±π
inline F8 atan2_(F8 y, F8 x) {
  using namespace simd_detail;
  const F8 ax = abs(x), ay = abs(y);
  const M8 swap = ax < ay;
  const F8 mx = select(swap, ay, ax), mn = select(swap, ax, ay);
  F8 r = atan01(select(mx == F8(0.0f), F8(0.0f), mn / mx));
  r = select(swap, F8(1.57079632679489662f) - r, r);
  const M8 neg_x = x < F8(0.0f);
  i8 xb = reinterpret_cast<const i8&>(x.x);
  const M8 x_sign{xb < 0};  // x = −0 counts as negative, as in atan2
  r = select(neg_x | (x_sign & (mx == F8(0.0f))), F8(3.14159265358979324f) - r, r);
  return flip_sign(r, reinterpret_cast<const i8&>(y.x));
}

}  // namespace torchlie

#endif
