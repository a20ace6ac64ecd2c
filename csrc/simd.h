// SIMD packs of 8 floats for the CPU kernels, with the operations lie.h and sim3.h use: arithmetic,
// comparisons, select, sqrt, sin, cos, atan2, exp, expm1 and log. Written with GCC/Clang vector extensions, so
// the compiler emits the target's SIMD instructions (AVX2 when built with -mavx2, SSE otherwise) and no
// intrinsics are needed.
//
// sin/cos: Cody–Waite reduction by π/2 in double precision (exact to rounding for |x| < 2²⁰π, and
// well behaved far beyond), then the Cephes single-precision minimax polynomials on [−π/4, π/4].
// atan2: reduction to [0, tan(π/8)] and the Cephes atanf polynomial. Both are within 2 ulp of libm
// on their domain (tests/test_cpp.py compares the C++ float32 results with the Python backend's).
// exp/expm1: x = n·ln 2 + r with |r| ≤ ln 2/2 (Cody–Waite, ln 2 in two parts), e^r − 1 by its Taylor series
// to r⁸/8! (truncation below 2e-9 relative), 2ⁿ from exponent bits. log: x = 2ᵉ·m with m ∈ [√½, √2),
// log m = 2·atanh(s), s = (m − 1)/(m + 1), |s| ≤ 0.172, by its series to s¹¹ (truncation below 1e-10).
// Branch-free, with libm's special values (±0, ±Inf, NaN, overflow, subnormals); within 2 ulp of the
// correctly rounded result (tests/test_cpp.py: test_simd_exp_expm1_log_against_libm).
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
  friend M8 operator>=(F8 a, F8 b) { return {a.x >= b.x}; }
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

namespace simd_detail {
inline F8 rint(F8 x) {
  F8 r;
  for (int l = 0; l < 8; ++l) r.x[l] = __builtin_rintf(x.x[l]);
  return r;
}

inline F8 bits_to_float(i8 b) { return {(F8::v)b}; }  // a vector cast keeps the bits

inline F8 pow2(i8 n) { return bits_to_float((n + 127) << 23); }  // 2ⁿ for integers n ∈ [−126, 127]

// x = n·ln 2 + r, |r| ≤ ln 2/2 (a few ulp more where n·ln 2 rounds): n = rint(x/ln 2), ln 2 = C1 + C2
// with C1 = 355/512 (n·C1 exact for |n| < 2¹⁵). NaN in x gives NaN in r (and n = 0).
inline void reduce_ln2(F8 x, F8* r, i8* n) {
  const F8 j = rint(select(x == x, x, F8(0.0f)) * F8(1.44269504088896341f));
  *r = (x - j * F8(0.693359375f)) - j * F8(-2.12194440e-4f);
  *n = __builtin_convertvector(j.x, i8);
}

// e^r − 1 for |r| ≤ ln 2/2: r + r²·(1/2! + r/3! + … + r⁶/8!)
inline F8 expm1_reduced(F8 r) {
  F8 p = F8(2.48015873015873016e-5f);  // 1/8!
  p = p * r + F8(1.98412698412698413e-4f);
  p = p * r + F8(1.38888888888888889e-3f);
  p = p * r + F8(8.33333333333333333e-3f);
  p = p * r + F8(4.16666666666666667e-2f);
  p = p * r + F8(1.66666666666666667e-1f);
  p = p * r + F8(0.5f);
  return r + r * r * p;
}
}  // namespace simd_detail

// e^x: x clamped to [−104, 89] first (e^89 overflows to +Inf and e^−104 underflows to 0 in the last product,
// as libm's do; NaN passes), 2ⁿ in two factors so that every factor is a normal float
inline F8 exp_(F8 x) {
  using namespace simd_detail;
  const F8 xc = select(x < F8(-104.0f), F8(-104.0f), select(x > F8(89.0f), F8(89.0f), x));
  F8 r;
  i8 n;
  reduce_ln2(xc, &r, &n);
  const i8 n1 = n >> 1;
  return (F8(1.0f) + expm1_reduced(r)) * pow2(n1) * pow2(n - n1);
}

// e^x − 1 = 2ⁿ·(e^r − 1) + (2ⁿ − 1), both terms exact but for one rounding each (e^r − 1 itself for n = 0,
// so relative accuracy near 0); for x > 60, e^x − 1 = e^x to rounding, and below −30 it is −1
inline F8 expm1_(F8 x) {
  using namespace simd_detail;
  const F8 xc = select(x < F8(-30.0f), F8(-30.0f), select(x > F8(60.0f), F8(60.0f), x));
  F8 r;
  i8 n;
  reduce_ln2(xc, &r, &n);
  const F8 t = pow2(n);
  return select(x > F8(60.0f), exp_(x) - F8(1.0f), t * expm1_reduced(r) + (t - F8(1.0f)));
}

// log x = e·ln 2 + log m, x = 2ᵉ·m, m ∈ [√½, √2) (subnormal x scaled by 2²⁴ first); log(±0) = −Inf,
// log(+Inf) = +Inf, NaN for x < 0 and NaN
inline F8 log_(F8 x) {
  using namespace simd_detail;
  const M8 tiny = x < F8(1.17549435e-38f);  // below the smallest normal float
  const F8 xs = select(tiny, x * F8(16777216.0f), x);
  const i8 b = (i8)xs.x;
  i8 e = ((b >> 23) & 0xff) - 127;
  F8 m = bits_to_float((b & 0x007fffff) | 0x3f800000);  // [1, 2)
  const M8 big = F8(1.41421356237309505f) < m;
  m = select(big, m * F8(0.5f), m);
  e = e - big.m - (tiny.m & 24);  // big.m is −1 where set
  // log m = 2s + s·R(s²) (the atanh series: R = 2z/3 + 2z²/5 + …, z = s², s = f/(2 + f), f = m − 1), written
  // f − (f²/2 − s·(f²/2 + R)) as in fdlibm's log: the leading f is exact (Sterbenz), the rest ~f²/2
  const F8 f = m - F8(1.0f);
  const F8 sv = f / (f + F8(2.0f));
  const F8 z = sv * sv;
  F8 R = F8(2.0f / 11.0f);
  R = R * z + F8(2.0f / 9.0f);
  R = R * z + F8(2.0f / 7.0f);
  R = R * z + F8(2.0f / 5.0f);
  R = R * z + F8(2.0f / 3.0f);
  R = R * z;
  const F8 hfsq = F8(0.5f) * f * f;
  const F8 fe = {__builtin_convertvector(e, F8::v)};  // e·ln 2 in two parts, C1 = 355/512 (e·C1 exact)
  F8 out = fe * F8(0.693359375f) + (f - (hfsq - (sv * (hfsq + R) + fe * F8(-2.12194440e-4f))));
  const F8 inf = F8(__builtin_inff());
  out = select(x == inf, inf, out);
  out = select(x == F8(0.0f), -inf, out);
  return select(x >= F8(0.0f), out, F8(__builtin_nanf("")));  // x < 0 or NaN
}

}  // namespace torchlie

#endif
