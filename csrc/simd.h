// SIMD packs for the CPU kernels, with the operations lie.h and sim3.h use: arithmetic, comparisons, select,
// sqrt, sin, cos, atan2, exp, expm1 and log. F8 carries 8 floats, D4 4 doubles. Written with GCC/Clang vector
// extensions, so the compiler emits the target's SIMD instructions (AVX2 when built with -mavx2, SSE
// otherwise) and no intrinsics are needed.
//
// F8 (float32):
// sin/cos: Cody–Waite reduction by π/2 in double precision (exact to rounding for |x| < 2²⁰π, and
// well behaved far beyond), then the Cephes single-precision minimax polynomials on [−π/4, π/4].
// atan2: reduction to [0, tan(π/8)] and the Cephes atanf polynomial. Both are within 2 ulp of libm
// on their domain (tests/test_cpp.py compares the C++ float32 results with the Python backend's).
// exp/expm1: x = n·ln 2 + r with |r| ≤ ln 2/2 (Cody–Waite, ln 2 in two parts), e^r − 1 by its Taylor series
// to r⁸/8! (truncation below 2e-9 relative), 2ⁿ from exponent bits. log: x = 2ᵉ·m with m ∈ [√½, √2),
// log m = 2·atanh(s), s = (m − 1)/(m + 1), |s| ≤ 0.172, by its series to s¹¹ (truncation below 1e-10).
// Branch-free, with libm's special values (±0, ±Inf, NaN, overflow, subnormals); within 2 ulp of the
// correctly rounded result (tests/test_cpp.py: test_simd_exp_expm1_log_against_libm).
//
// D4 (float64), the same reductions with double-precision constants and Taylor series long enough that the
// truncation is below a quarter ulp: sin/cos: π/2 in three parts (j·part exact for |j| < 2²⁰), then sin to
// r¹⁵/15! and cos to r¹⁶/16! on |r| ≤ π/4; lanes with |x| ≥ 10⁵, ±Inf or NaN take libm's values instead.
// atan2: reduction to t ∈ [0, 1], then atan t = atan c + atan((t − c)/(1 + t·c)) with c = 0, tan(π/8) or 1,
// so that |u| ≤ tan(π/16), and atan u by its series to u²¹. exp/expm1: ln 2 in two parts (n·part exact for
// |n| < 2¹¹), e^r − 1 to r¹³/13!. log: the atanh series to s²¹. Within 2 ulp of the exact result, libm's
// special values (tests/test_cpp.py: test_simd_double_against_long_double).
#pragma once

#if defined(__GNUC__) && !defined(__CUDACC__)
#define TORCHLIE_HAVE_SIMD 1

#include <stdint.h>

#include "constants.h"

namespace torchlie {

// Pack<S, I, N>: N lanes of S (float or double) in one 32-byte vector, with arithmetic and comparisons lane by
// lane; a comparison gives a Mask<I, N>, all ones or zero per lane in the integer I of S's width
template <typename I, int N>
struct Mask {
  typedef I v __attribute__((vector_size(sizeof(I) * N)));
  v m;
  Mask operator&(Mask o) const { return {m & o.m}; }
  Mask operator|(Mask o) const { return {m | o.m}; }
  Mask operator!() const { return {~m}; }
};

template <typename S, typename I, int N>
struct Pack {
  typedef S v __attribute__((vector_size(sizeof(S) * N)));
  using M = Mask<I, N>;
  v x;
  Pack() = default;
  Pack(v x_) : x(x_) {}
  Pack(float a) : x(v{} + static_cast<S>(a)) {}
  Pack(double a) : x(v{} + static_cast<S>(a)) {}
  Pack(int a) : x(v{} + static_cast<S>(a)) {}
  Pack operator-() const { return {-x}; }
  friend Pack operator+(Pack a, Pack b) { return {a.x + b.x}; }
  friend Pack operator-(Pack a, Pack b) { return {a.x - b.x}; }
  friend Pack operator*(Pack a, Pack b) { return {a.x * b.x}; }
  friend Pack operator/(Pack a, Pack b) { return {a.x / b.x}; }
  friend M operator<(Pack a, Pack b) { return {a.x < b.x}; }
  friend M operator>(Pack a, Pack b) { return {a.x > b.x}; }
  friend M operator==(Pack a, Pack b) { return {a.x == b.x}; }
  friend M operator>=(Pack a, Pack b) { return {a.x >= b.x}; }
};

template <typename S, typename I, int N>
struct Real<Pack<S, I, N>> {
  using type = S;
};

template <typename S, typename I, int N>
inline Pack<S, I, N> select(Mask<I, N> m, Pack<S, I, N> a, Pack<S, I, N> b) {
  return {m.m ? a.x : b.x};
}

template <typename I, int N>
inline bool any_lane(Mask<I, N> m) {
  I bits = 0;
  for (int l = 0; l < N; ++l) bits |= m.m[l];
  return bits != 0;
}

template <typename S, typename I, int N>
inline Pack<S, I, N> sqrt_(Pack<S, I, N> a) {
  Pack<S, I, N> r;
  for (int l = 0; l < N; ++l) r.x[l] = sizeof(S) == 4 ? __builtin_sqrtf(a.x[l]) : __builtin_sqrt(a.x[l]);
  return r;
}

using F8 = Pack<float, int32_t, 8>;
using M8 = Mask<int32_t, 8>;
using D4 = Pack<double, int64_t, 4>;
using M4 = Mask<int64_t, 4>;

namespace simd_detail {
typedef double d4 __attribute__((vector_size(32)));
typedef float f4 __attribute__((vector_size(16)));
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
  // in two halves of 4 lanes widened to double, in registers (lane by lane, the stores and reloads cost more)
  const f4 x_lo = __builtin_shufflevector(x.x, x.x, 0, 1, 2, 3), x_hi = __builtin_shufflevector(x.x, x.x, 4, 5, 6, 7);
  const f4 j_lo = __builtin_shufflevector(j.x, j.x, 0, 1, 2, 3), j_hi = __builtin_shufflevector(j.x, j.x, 4, 5, 6, 7);
  const d4 jd_lo = __builtin_convertvector(j_lo, d4), jd_hi = __builtin_convertvector(j_hi, d4);
  const d4 lo = (__builtin_convertvector(x_lo, d4) - jd_lo * 1.5707963267341256) - jd_lo * 6.077100506506192e-11;
  const d4 hi = (__builtin_convertvector(x_hi, d4) - jd_hi * 1.5707963267341256) - jd_hi * 6.077100506506192e-11;
  r->x = __builtin_shufflevector(__builtin_convertvector(lo, f4), __builtin_convertvector(hi, f4), 0, 1, 2, 3, 4, 5,
                                 6, 7);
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

inline void sincos_(F8 a, F8* s, F8* c) { simd_detail::sincos(a, s, c); }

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

// ------------------------------------------------------------------------------------------------
// D4: 4 doubles
// ------------------------------------------------------------------------------------------------
namespace simd_detail {
typedef int64_t i4 __attribute__((vector_size(32)));

inline i4 bits(D4 a) { return reinterpret_cast<const i4&>(a.x); }
inline D4 from_bits(i4 b) { return {reinterpret_cast<const D4::v&>(b)}; }

inline D4 abs(D4 a) { return from_bits(bits(a) & 0x7fffffffffffffffLL); }

inline D4 flip_sign(D4 a, i4 mask) {  // a with its sign flipped where mask has the sign bit set
  return from_bits(bits(a) ^ (mask & static_cast<int64_t>(0x8000000000000000ULL)));
}

// rint(x) for |x| < 2⁵¹ (round to nearest even, as the default rounding mode does), and the integer itself:
// adding 1.5·2⁵² puts the integer part in the low mantissa bits
constexpr double kRound = 6755399441055744.0;  // 1.5·2⁵²
inline D4 rint(D4 x, i4* n) {
  const D4 big = x + D4(kRound);
  *n = bits(big) - bits(D4(kRound));
  return big - D4(kRound);
}

inline D4 int_to_double(i4 n) { return from_bits(n + bits(D4(kRound))) - D4(kRound); }  // |n| < 2⁵¹

// Horner's rule on the coefficients c[0] + c[1]·z + … + c[N−1]·z^{N−1}
template <int N>
inline D4 horner(D4 z, const double (&c)[N]) {
  D4 p = D4(c[N - 1]);
  for (int k = N - 2; k >= 0; --k) p = p * z + D4(c[k]);
  return p;
}

constexpr double kSinCoef[7] = {  // (−1)ᵏ/(2k + 1)!, k = 1…7
    -0.16666666666666666, 0.008333333333333333, -0.0001984126984126984, 2.7557319223985893e-06,
    -2.505210838544172e-08, 1.6059043836821613e-10, -7.647163731819816e-13};
constexpr double kCosCoef[7] = {  // (−1)ᵏ/(2k)!, k = 2…8
    0.041666666666666664, -0.001388888888888889, 2.48015873015873e-05, -2.755731922398589e-07,
    2.08767569878681e-09, -1.1470745597729725e-11, 4.779477332387385e-14};

inline void sincos(D4 x_in, D4* s, D4* c) {
  const M4 large = !(abs(x_in) < D4(1e5));  // large, infinite or NaN lanes: libm's, after the polynomials
  const D4 x = select(large, D4(0.0), x_in);
  i4 q;
  const D4 j = rint(x * D4(0.6366197723675814), &q);  // x·2/π
  // r = x − j·π/2 as r_hi + r_lo, π/2 = P1 + P2 + P3, P1 and P2 of 33 significant bits (j·P1 and j·P2 exact
  // for |j| < 2²⁰, and x − j·P1 exact): the rounding error of the subtraction of j·P2 is kept (two-sum)
  const D4 t = x - j * D4(1.5707963267341256), p2 = j * D4(6.077100506303966e-11);
  const D4 r = t - p2, v = r - t;
  const D4 r_lo = ((t - (r - v)) - (p2 + v)) - j * D4(2.0222662487959506e-21);
  // sin(r + r_lo) = sin r + r_lo·cos r, cos(r + r_lo) = cos r − r_lo·sin r, to rounding (|r_lo| ≤ ulp(r))
  const D4 z = r * r, hz = D4(0.5) * z, w = D4(1.0) - hz;
  const D4 sp = r + (r * z * horner(z, kSinCoef) + r_lo);
  const D4 cp = w + (((D4(1.0) - w) - hz) + (z * z * horner(z, kCosCoef) - r * r_lo));  // 1 − hz, its error kept
  const M4 swap{(q & 1) != 0};
  *s = flip_sign(select(swap, cp, sp), (q & 2) << 62);
  *c = flip_sign(select(swap, sp, cp), ((q + 1) & 2) << 62);
  if (any_lane(large))  // each lane's result depends on that lane only, whatever its neighbours hold
    for (int l = 0; l < 4; ++l)
      if (large.m[l]) s->x[l] = __builtin_sin(x_in.x[l]), c->x[l] = __builtin_cos(x_in.x[l]);
}

constexpr double kAtanCoef[10] = {  // (−1)ᵏ/(2k + 1), k = 1…10
    -0.3333333333333333, 0.2, -0.14285714285714285, 0.1111111111111111, -0.09090909090909091,
    0.07692307692307693, -0.06666666666666667, 0.058823529411764705, -0.05263157894736842, 0.047619047619047616};

// atan(n/d) for 0 ≤ n ≤ d, d > 0 finite: atan c + atan u, u = (n − c·d)/(d + c·n) = (t − c)/(1 + t·c), t = n/d,
// with the c of t's third of [0, π/4] (u from n and d, not from the rounded t)
inline D4 atan01(D4 n, D4 d) {
  const D4 t = n / d;
  const M4 hi = D4(0.6681786379192989) < t;                   // tan(3π/16) < t: c = 1
  const M4 mid = !hi & (D4(0.198912367379658) < t);           // tan(π/16) < t: c = tan(π/8)
  const D4 c = select(hi, D4(1.0), select(mid, D4(0.41421356237309503), D4(0.0)));
  // atan c in two parts: π/4, and atan of the double nearest tan(π/8)
  const D4 base = select(hi, D4(0.7853981633974483), select(mid, D4(0.39269908169872414), D4(0.0)));
  const D4 base_lo = select(hi, D4(3.061616997868383e-17), select(mid, D4(3.060132146563891e-18), D4(0.0)));
  const D4 u = (n - c * d) / (d + c * n);
  const D4 z = u * u;
  return base + ((u + u * z * horner(z, kAtanCoef)) + base_lo);
}

constexpr double kExpm1Coef[12] = {  // 1/k!, k = 2…13
    0.5, 0.16666666666666666, 0.041666666666666664, 0.008333333333333333, 0.001388888888888889,
    0.0001984126984126984, 2.48015873015873e-05, 2.7557319223985893e-06, 2.755731922398589e-07,
    2.505210838544172e-08, 2.08767569878681e-09, 1.6059043836821613e-10};

// x = n·ln 2 + r, |r| ≤ ln 2/2 (a few ulp more where n·ln 2 rounds), ln 2 = L1 + L2 with L1 of 42 significant
// bits (n·L1 exact for |n| < 2¹¹). NaN in x gives NaN in r (and n = 0).
inline void reduce_ln2(D4 x, D4* r, i4* n) {
  const D4 j = rint(select(x == x, x, D4(0.0)) * D4(1.4426950408889634), n);
  *r = (x - j * D4(0.6931471805598903)) - j * D4(5.497923018708371e-14);
}

inline D4 expm1_reduced(D4 r) { return r + r * r * horner(r, kExpm1Coef); }  // e^r − 1, |r| ≤ ln 2/2

inline D4 pow2(i4 n) { return from_bits((n + 1023) << 52); }  // 2ⁿ for integers n ∈ [−1022, 1023]

constexpr double kLogCoef[10] = {  // 2/(2k + 1), k = 1…10
    0.6666666666666666, 0.4, 0.2857142857142857, 0.2222222222222222, 0.18181818181818182,
    0.15384615384615385, 0.13333333333333333, 0.11764705882352941, 0.10526315789473684, 0.09523809523809523};
}  // namespace simd_detail

inline void sincos_(D4 a, D4* s, D4* c) { simd_detail::sincos(a, s, c); }

inline D4 sin_(D4 a) {
  D4 s, c;
  simd_detail::sincos(a, &s, &c);
  return s;
}

inline D4 cos_(D4 a) {
  D4 s, c;
  simd_detail::sincos(a, &s, &c);
  return c;
}

// atan2(y, x) ∈ [−π, π], the quadrant from the signs of x and y, atan2(±0, x) = ±0 or ±π
inline D4 atan2_(D4 y, D4 x) {
  using namespace simd_detail;
  const D4 ax = abs(x), ay = abs(y);
  const M4 swap = ax < ay;
  const D4 mx = select(swap, ay, ax), mn = select(swap, ax, ay);
  const D4 scale = select(D4(1e307) < mx, D4(0.25), D4(1.0));  // d + c·n stays finite
  D4 r = atan01(select(mx == D4(0.0), D4(0.0), mn * scale), select(mx == D4(0.0), D4(1.0), mx * scale));
  r = select(swap, D4(1.5707963267948966) - (r - D4(6.123233995736766e-17)), r);  // π/2 and π in two parts
  const M4 neg_x = x < D4(0.0);
  const M4 x_sign{bits(x) < 0};  // x = −0 counts as negative, as in atan2
  r = select(neg_x | (x_sign & (mx == D4(0.0))), D4(3.141592653589793) - (r - D4(1.2246467991473532e-16)), r);
  return flip_sign(r, bits(y));
}

// e^x: x clamped to [−746, 710] first (e^710 overflows to +Inf and e^−746 underflows to 0 in the last product,
// as libm's do; NaN passes), 2ⁿ in two factors so that every factor is a normal double
inline D4 exp_(D4 x) {
  using namespace simd_detail;
  const D4 xc = select(x < D4(-746.0), D4(-746.0), select(x > D4(710.0), D4(710.0), x));
  D4 r;
  i4 n;
  reduce_ln2(xc, &r, &n);
  const i4 n1 = n >> 1;
  return (D4(1.0) + expm1_reduced(r)) * pow2(n1) * pow2(n - n1);
}

// e^x − 1 = 2ⁿ·(e^r − 1) + (2ⁿ − 1), both terms exact but for one rounding each (e^r − 1 itself for n = 0,
// so relative accuracy near 0); for x > 40, e^x − 1 = e^x to rounding, and below −40 it is −1
inline D4 expm1_(D4 x) {
  using namespace simd_detail;
  const D4 xc = select(x < D4(-40.0), D4(-40.0), select(x > D4(40.0), D4(40.0), x));
  D4 r;
  i4 n;
  reduce_ln2(xc, &r, &n);
  const D4 t = pow2(n);
  return select(x > D4(40.0), exp_(x) - D4(1.0), t * expm1_reduced(r) + (t - D4(1.0)));
}

// log x = e·ln 2 + log m, x = 2ᵉ·m, m ∈ [√½, √2) (subnormal x scaled by 2⁵⁴ first); log(±0) = −Inf,
// log(+Inf) = +Inf, NaN for x < 0 and NaN
inline D4 log_(D4 x) {
  using namespace simd_detail;
  const M4 tiny = x < D4(2.2250738585072014e-308);  // below the smallest normal double
  const D4 xs = select(tiny, x * D4(18014398509481984.0), x);  // 2⁵⁴
  const i4 b = bits(xs);
  i4 e = ((b >> 52) & 0x7ff) - 1023;
  D4 m = from_bits((b & 0x000fffffffffffffLL) | 0x3ff0000000000000LL);  // [1, 2)
  const M4 big = D4(1.4142135623730951) < m;
  m = select(big, m * D4(0.5), m);
  e = e - big.m - (tiny.m & 54);  // big.m is −1 where set
  // log m = 2s + s·R(s²), written f − (f²/2 − s·(f²/2 + R)) as in the float version
  const D4 f = m - D4(1.0);
  const D4 sv = f / (f + D4(2.0));
  const D4 z = sv * sv;
  const D4 R = z * horner(z, kLogCoef);
  const D4 hfsq = D4(0.5) * f * f;
  const D4 fe = int_to_double(e);  // e·ln 2 in two parts, L1 of 42 bits (e·L1 exact)
  D4 out = fe * D4(0.6931471805598903) + (f - (hfsq - (sv * (hfsq + R) + fe * D4(5.497923018708371e-14))));
  const D4 inf = D4(__builtin_inf());
  out = select(x == inf, inf, out);
  out = select(x == D4(0.0), -inf, out);
  return select(x >= D4(0.0), out, D4(__builtin_nan("")));  // x < 0 or NaN
}

}  // namespace torchlie

#endif
