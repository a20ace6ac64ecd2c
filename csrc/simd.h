// SIMD packs for the CPU kernels, with the operations lie.h and sim3.h use: arithmetic, comparisons, select,
// sqrt, sin, cos, atan2, exp, expm1 and log. A FloatPack carries 16 floats and a DoublePack 8 doubles where the
// build targets AVX-512 (-mavx512f -mavx512dq -mavx512vl -mavx512bw), else 8 and 4 (AVX2 with -mavx2, SSE
// otherwise). Written with GCC/Clang vector extensions, so the compiler emits the target's SIMD instructions and
// no intrinsics are needed.
//
// FloatPack (float32):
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
// DoublePack (float64), the same reductions with double-precision constants and Taylor series long enough that the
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

// Pack<S, I, N>: N lanes of S (float or double) in one vector, with arithmetic and comparisons lane by lane; a
// comparison gives a Mask<I, N>, all ones or zero per lane in the integer I of S's width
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

// A pack is one vector register: 64 bytes where the build targets AVX-512 (F, DQ, VL and BW: 16 floats, 8
// doubles), else 32 (AVX2, or SSE's pairs of registers: 8 floats, 4 doubles)
#if defined(__AVX512F__) && defined(__AVX512DQ__) && defined(__AVX512VL__) && defined(__AVX512BW__)
#define TORCHLIE_AVX512_PACKS 1
constexpr int kPackBytes = 64;
#else
constexpr int kPackBytes = 32;
#endif
constexpr int kFloatLanes = kPackBytes / 4, kDoubleLanes = kPackBytes / 8;

using FloatPack = Pack<float, int32_t, kFloatLanes>;
using FloatMask = Mask<int32_t, kFloatLanes>;
using DoublePack = Pack<double, int64_t, kDoubleLanes>;
using DoubleMask = Mask<int64_t, kDoubleLanes>;

// a pack's lanes in two halves, and a pack from its halves: sin/cos's float reduction widens each half to
// double; cpu.h loads and stores a 512-bit pack's partial blocks (a double pack's every block) as two 256-bit halves
typedef float FloatHalf __attribute__((vector_size(kPackBytes / 2)));
typedef double DoubleHalf __attribute__((vector_size(kPackBytes / 2)));

#ifdef TORCHLIE_AVX512_PACKS
inline FloatHalf lower_half(FloatPack::v x) { return __builtin_shufflevector(x, x, 0, 1, 2, 3, 4, 5, 6, 7); }
inline FloatHalf upper_half(FloatPack::v x) { return __builtin_shufflevector(x, x, 8, 9, 10, 11, 12, 13, 14, 15); }
inline FloatPack::v join_halves(FloatHalf lo, FloatHalf hi) {
  return __builtin_shufflevector(lo, hi, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
}
inline DoubleHalf lower_half(DoublePack::v x) { return __builtin_shufflevector(x, x, 0, 1, 2, 3); }
inline DoubleHalf upper_half(DoublePack::v x) { return __builtin_shufflevector(x, x, 4, 5, 6, 7); }
inline DoublePack::v join_halves(DoubleHalf lo, DoubleHalf hi) {
  return __builtin_shufflevector(lo, hi, 0, 1, 2, 3, 4, 5, 6, 7);
}
#else
inline FloatHalf lower_half(FloatPack::v x) { return __builtin_shufflevector(x, x, 0, 1, 2, 3); }
inline FloatHalf upper_half(FloatPack::v x) { return __builtin_shufflevector(x, x, 4, 5, 6, 7); }
inline FloatPack::v join_halves(FloatHalf lo, FloatHalf hi) {
  return __builtin_shufflevector(lo, hi, 0, 1, 2, 3, 4, 5, 6, 7);
}
inline DoubleHalf lower_half(DoublePack::v x) { return __builtin_shufflevector(x, x, 0, 1); }
inline DoubleHalf upper_half(DoublePack::v x) { return __builtin_shufflevector(x, x, 2, 3); }
inline DoublePack::v join_halves(DoubleHalf lo, DoubleHalf hi) { return __builtin_shufflevector(lo, hi, 0, 1, 2, 3); }
#endif

namespace simd_detail {
typedef double dwide __attribute__((vector_size(kPackBytes)));   // half a FloatPack's lanes, widened to double
typedef int32_t fbits __attribute__((vector_size(kPackBytes)));  // a FloatPack's lanes as integers

inline FloatPack abs(FloatPack a) {
  fbits b = reinterpret_cast<fbits&>(a.x) & 0x7fffffff;
  return {reinterpret_cast<FloatPack::v&>(b)};
}

inline FloatPack flip_sign(FloatPack a, fbits mask) {  // a with its sign flipped where mask has the sign bit set
  fbits b = reinterpret_cast<fbits&>(a.x) ^ (mask & static_cast<int32_t>(0x80000000u));
  return {reinterpret_cast<FloatPack::v&>(b)};
}

// x = j·π/2 + r, |r| ≤ π/4; j rounded in double, r = x − j·π/2 with π/2 in two parts (double)
inline void reduce(FloatPack x, FloatPack* r, fbits* q) {
  FloatPack j;
  for (int l = 0; l < kFloatLanes; ++l) j.x[l] = __builtin_rintf(x.x[l] * 0.636619772367581343f);
  // in two halves widened to double, in registers (lane by lane, the stores and reloads cost more)
  const FloatHalf x_lo = lower_half(x.x), x_hi = upper_half(x.x);
  const FloatHalf j_lo = lower_half(j.x), j_hi = upper_half(j.x);
  const dwide jd_lo = __builtin_convertvector(j_lo, dwide), jd_hi = __builtin_convertvector(j_hi, dwide);
  const dwide lo = (__builtin_convertvector(x_lo, dwide) - jd_lo * 1.5707963267341256) - jd_lo * 6.077100506506192e-11;
  const dwide hi = (__builtin_convertvector(x_hi, dwide) - jd_hi * 1.5707963267341256) - jd_hi * 6.077100506506192e-11;
  r->x = join_halves(__builtin_convertvector(lo, FloatHalf), __builtin_convertvector(hi, FloatHalf));
  *q = __builtin_convertvector(j.x, fbits);
}

inline void sincos(FloatPack x, FloatPack* s, FloatPack* c) {
  FloatPack r;
  fbits q;
  reduce(x, &r, &q);
  const FloatPack z = r * r;
  const FloatPack sp = ((FloatPack(-1.9515295891e-4f) * z + FloatPack(8.3321608736e-3f)) * z + FloatPack(-1.6666654611e-1f)) * z * r + r;
  const FloatPack cp = ((FloatPack(2.443315711809948e-5f) * z + FloatPack(-1.388731625493765e-3f)) * z + FloatPack(4.166664568298827e-2f)) * z * z -
                FloatPack(0.5f) * z + FloatPack(1.0f);
  const FloatMask swap{(q & 1) != 0};
  *s = flip_sign(select(swap, cp, sp), (q & 2) << 30);
  *c = flip_sign(select(swap, sp, cp), ((q + 1) & 2) << 30);
}

// atan(a) for a ∈ [0, 1]
inline FloatPack atan01(FloatPack a) {
  const FloatMask big = FloatPack(0.4142135623730950f) < a;  // tan(π/8)
  const FloatPack t = select(big, (a - FloatPack(1.0f)) / (a + FloatPack(1.0f)), a);
  const FloatPack z = t * t;
  const FloatPack p = (((FloatPack(8.05374449538e-2f) * z + FloatPack(-1.38776856032e-1f)) * z + FloatPack(1.99777106478e-1f)) * z +
                FloatPack(-3.33329491539e-1f)) * z * t + t;
  return select(big, FloatPack(0.785398163397448310f) + p, p);
}
}  // namespace simd_detail

inline void sincos_(FloatPack a, FloatPack* s, FloatPack* c) { simd_detail::sincos(a, s, c); }

inline FloatPack sin_(FloatPack a) {
  FloatPack s, c;
  simd_detail::sincos(a, &s, &c);
  return s;
}

inline FloatPack cos_(FloatPack a) {
  FloatPack s, c;
  simd_detail::sincos(a, &s, &c);
  return c;
}

// atan2(y, x) ∈ [−π, π], the quadrant from the signs of x and y, atan2(±0, x) = ±0 or ±π
inline FloatPack atan2_(FloatPack y, FloatPack x) {
  using namespace simd_detail;
  const FloatPack ax = abs(x), ay = abs(y);
  const FloatMask swap = ax < ay;
  const FloatPack mx = select(swap, ay, ax), mn = select(swap, ax, ay);
  FloatPack r = atan01(select(mx == FloatPack(0.0f), FloatPack(0.0f), mn / mx));
  r = select(swap, FloatPack(1.57079632679489662f) - r, r);
  const FloatMask neg_x = x < FloatPack(0.0f);
  fbits xb = reinterpret_cast<const fbits&>(x.x);
  const FloatMask x_sign{xb < 0};  // x = −0 counts as negative, as in atan2
  r = select(neg_x | (x_sign & (mx == FloatPack(0.0f))), FloatPack(3.14159265358979324f) - r, r);
  return flip_sign(r, reinterpret_cast<const fbits&>(y.x));
}

namespace simd_detail {
inline FloatPack rint(FloatPack x) {
  FloatPack r;
  for (int l = 0; l < kFloatLanes; ++l) r.x[l] = __builtin_rintf(x.x[l]);
  return r;
}

inline FloatPack bits_to_float(fbits b) { return {(FloatPack::v)b}; }  // a vector cast keeps the bits

inline FloatPack pow2(fbits n) { return bits_to_float((n + 127) << 23); }  // 2ⁿ for integers n ∈ [−126, 127]

// x = n·ln 2 + r, |r| ≤ ln 2/2 (a few ulp more where n·ln 2 rounds): n = rint(x/ln 2), ln 2 = C1 + C2
// with C1 = 355/512 (n·C1 exact for |n| < 2¹⁵). NaN in x gives NaN in r (and n = 0).
inline void reduce_ln2(FloatPack x, FloatPack* r, fbits* n) {
  const FloatPack j = rint(select(x == x, x, FloatPack(0.0f)) * FloatPack(1.44269504088896341f));
  *r = (x - j * FloatPack(0.693359375f)) - j * FloatPack(-2.12194440e-4f);
  *n = __builtin_convertvector(j.x, fbits);
}

// e^r − 1 for |r| ≤ ln 2/2: r + r²·(1/2! + r/3! + … + r⁶/8!)
inline FloatPack expm1_reduced(FloatPack r) {
  FloatPack p = FloatPack(2.48015873015873016e-5f);  // 1/8!
  p = p * r + FloatPack(1.98412698412698413e-4f);
  p = p * r + FloatPack(1.38888888888888889e-3f);
  p = p * r + FloatPack(8.33333333333333333e-3f);
  p = p * r + FloatPack(4.16666666666666667e-2f);
  p = p * r + FloatPack(1.66666666666666667e-1f);
  p = p * r + FloatPack(0.5f);
  return r + r * r * p;
}
}  // namespace simd_detail

// e^x: x clamped to [−104, 89] first (e^89 overflows to +Inf and e^−104 underflows to 0 in the last product,
// as libm's do; NaN passes), 2ⁿ in two factors so that every factor is a normal float
inline FloatPack exp_(FloatPack x) {
  using namespace simd_detail;
  const FloatPack xc = select(x < FloatPack(-104.0f), FloatPack(-104.0f), select(x > FloatPack(89.0f), FloatPack(89.0f), x));
  FloatPack r;
  fbits n;
  reduce_ln2(xc, &r, &n);
  const fbits n1 = n >> 1;
  return (FloatPack(1.0f) + expm1_reduced(r)) * pow2(n1) * pow2(n - n1);
}

// e^x − 1 = 2ⁿ·(e^r − 1) + (2ⁿ − 1), both terms exact but for one rounding each (e^r − 1 itself for n = 0,
// so relative accuracy near 0); for x > 60, e^x − 1 = e^x to rounding, and below −30 it is −1
inline FloatPack expm1_(FloatPack x) {
  using namespace simd_detail;
  const FloatPack xc = select(x < FloatPack(-30.0f), FloatPack(-30.0f), select(x > FloatPack(60.0f), FloatPack(60.0f), x));
  FloatPack r;
  fbits n;
  reduce_ln2(xc, &r, &n);
  const FloatPack t = pow2(n);
  return select(x > FloatPack(60.0f), exp_(x) - FloatPack(1.0f), t * expm1_reduced(r) + (t - FloatPack(1.0f)));
}

// log x = e·ln 2 + log m, x = 2ᵉ·m, m ∈ [√½, √2) (subnormal x scaled by 2²⁴ first); log(±0) = −Inf,
// log(+Inf) = +Inf, NaN for x < 0 and NaN
inline FloatPack log_(FloatPack x) {
  using namespace simd_detail;
  const FloatMask tiny = x < FloatPack(1.17549435e-38f);  // below the smallest normal float
  const FloatPack xs = select(tiny, x * FloatPack(16777216.0f), x);
  const fbits b = (fbits)xs.x;
  fbits e = ((b >> 23) & 0xff) - 127;
  FloatPack m = bits_to_float((b & 0x007fffff) | 0x3f800000);  // [1, 2)
  const FloatMask big = FloatPack(1.41421356237309505f) < m;
  m = select(big, m * FloatPack(0.5f), m);
  e = e - big.m - (tiny.m & 24);  // big.m is −1 where set
  // log m = 2s + s·R(s²) (the atanh series: R = 2z/3 + 2z²/5 + …, z = s², s = f/(2 + f), f = m − 1), written
  // f − (f²/2 − s·(f²/2 + R)) as in fdlibm's log: the leading f is exact (Sterbenz), the rest ~f²/2
  const FloatPack f = m - FloatPack(1.0f);
  const FloatPack sv = f / (f + FloatPack(2.0f));
  const FloatPack z = sv * sv;
  FloatPack R = FloatPack(2.0f / 11.0f);
  R = R * z + FloatPack(2.0f / 9.0f);
  R = R * z + FloatPack(2.0f / 7.0f);
  R = R * z + FloatPack(2.0f / 5.0f);
  R = R * z + FloatPack(2.0f / 3.0f);
  R = R * z;
  const FloatPack hfsq = FloatPack(0.5f) * f * f;
  const FloatPack fe = {__builtin_convertvector(e, FloatPack::v)};  // e·ln 2 in two parts, C1 = 355/512 (e·C1 exact)
  FloatPack out = fe * FloatPack(0.693359375f) + (f - (hfsq - (sv * (hfsq + R) + fe * FloatPack(-2.12194440e-4f))));
  const FloatPack inf = FloatPack(__builtin_inff());
  out = select(x == inf, inf, out);
  out = select(x == FloatPack(0.0f), -inf, out);
  return select(x >= FloatPack(0.0f), out, FloatPack(__builtin_nanf("")));  // x < 0 or NaN
}

// ------------------------------------------------------------------------------------------------
// DoublePack: 4 doubles, or 8 with AVX-512
// ------------------------------------------------------------------------------------------------
namespace simd_detail {
typedef int64_t dbits __attribute__((vector_size(kPackBytes)));  // a DoublePack's lanes as integers

inline dbits bits(DoublePack a) { return reinterpret_cast<const dbits&>(a.x); }
inline DoublePack from_bits(dbits b) { return {reinterpret_cast<const DoublePack::v&>(b)}; }

inline DoublePack abs(DoublePack a) { return from_bits(bits(a) & 0x7fffffffffffffffLL); }

inline DoublePack flip_sign(DoublePack a, dbits mask) {  // a with its sign flipped where mask has the sign bit set
  return from_bits(bits(a) ^ (mask & static_cast<int64_t>(0x8000000000000000ULL)));
}

// rint(x) for |x| < 2⁵¹ (round to nearest even, as the default rounding mode does), and the integer itself:
// adding 1.5·2⁵² puts the integer part in the low mantissa bits
constexpr double kRound = 6755399441055744.0;  // 1.5·2⁵²
inline DoublePack rint(DoublePack x, dbits* n) {
  const DoublePack big = x + DoublePack(kRound);
  *n = bits(big) - bits(DoublePack(kRound));
  return big - DoublePack(kRound);
}

inline DoublePack int_to_double(dbits n) { return from_bits(n + bits(DoublePack(kRound))) - DoublePack(kRound); }  // |n| < 2⁵¹

// Horner's rule on the coefficients c[0] + c[1]·z + … + c[N−1]·z^{N−1}
template <int N>
inline DoublePack horner(DoublePack z, const double (&c)[N]) {
  DoublePack p = DoublePack(c[N - 1]);
  for (int k = N - 2; k >= 0; --k) p = p * z + DoublePack(c[k]);
  return p;
}

constexpr double kSinCoef[7] = {  // (−1)ᵏ/(2k + 1)!, k = 1…7
    -0.16666666666666666, 0.008333333333333333, -0.0001984126984126984, 2.7557319223985893e-06,
    -2.505210838544172e-08, 1.6059043836821613e-10, -7.647163731819816e-13};
constexpr double kCosCoef[7] = {  // (−1)ᵏ/(2k)!, k = 2…8
    0.041666666666666664, -0.001388888888888889, 2.48015873015873e-05, -2.755731922398589e-07,
    2.08767569878681e-09, -1.1470745597729725e-11, 4.779477332387385e-14};

inline void sincos(DoublePack x_in, DoublePack* s, DoublePack* c) {
  const DoubleMask large = !(abs(x_in) < DoublePack(1e5));  // large, infinite or NaN lanes: libm's, after the polynomials
  const DoublePack x = select(large, DoublePack(0.0), x_in);
  dbits q;
  const DoublePack j = rint(x * DoublePack(0.6366197723675814), &q);  // x·2/π
  // r = x − j·π/2 as r_hi + r_lo, π/2 = P1 + P2 + P3, P1 and P2 of 33 significant bits (j·P1 and j·P2 exact
  // for |j| < 2²⁰, and x − j·P1 exact): the rounding error of the subtraction of j·P2 is kept (two-sum)
  const DoublePack t = x - j * DoublePack(1.5707963267341256), p2 = j * DoublePack(6.077100506303966e-11);
  const DoublePack r = t - p2, v = r - t;
  const DoublePack r_lo = ((t - (r - v)) - (p2 + v)) - j * DoublePack(2.0222662487959506e-21);
  // sin(r + r_lo) = sin r + r_lo·cos r, cos(r + r_lo) = cos r − r_lo·sin r, to rounding (|r_lo| ≤ ulp(r))
  const DoublePack z = r * r, hz = DoublePack(0.5) * z, w = DoublePack(1.0) - hz;
  const DoublePack sp = r + (r * z * horner(z, kSinCoef) + r_lo);
  const DoublePack cp = w + (((DoublePack(1.0) - w) - hz) + (z * z * horner(z, kCosCoef) - r * r_lo));  // 1 − hz, its error kept
  const DoubleMask swap{(q & 1) != 0};
  *s = flip_sign(select(swap, cp, sp), (q & 2) << 62);
  *c = flip_sign(select(swap, sp, cp), ((q + 1) & 2) << 62);
  if (any_lane(large))  // each lane's result depends on that lane only, whatever its neighbours hold
    for (int l = 0; l < kDoubleLanes; ++l)
      if (large.m[l]) s->x[l] = __builtin_sin(x_in.x[l]), c->x[l] = __builtin_cos(x_in.x[l]);
}

constexpr double kAtanCoef[10] = {  // (−1)ᵏ/(2k + 1), k = 1…10
    -0.3333333333333333, 0.2, -0.14285714285714285, 0.1111111111111111, -0.09090909090909091,
    0.07692307692307693, -0.06666666666666667, 0.058823529411764705, -0.05263157894736842, 0.047619047619047616};

// atan(n/d) for 0 ≤ n ≤ d, d > 0 finite: atan c + atan u, u = (n − c·d)/(d + c·n) = (t − c)/(1 + t·c), t = n/d,
// with the c of t's third of [0, π/4] (u from n and d, not from the rounded t)
inline DoublePack atan01(DoublePack n, DoublePack d) {
  const DoublePack t = n / d;
  const DoubleMask hi = DoublePack(0.6681786379192989) < t;                   // tan(3π/16) < t: c = 1
  const DoubleMask mid = !hi & (DoublePack(0.198912367379658) < t);           // tan(π/16) < t: c = tan(π/8)
  const DoublePack c = select(hi, DoublePack(1.0), select(mid, DoublePack(0.41421356237309503), DoublePack(0.0)));
  // atan c in two parts: π/4, and atan of the double nearest tan(π/8)
  const DoublePack base = select(hi, DoublePack(0.7853981633974483), select(mid, DoublePack(0.39269908169872414), DoublePack(0.0)));
  const DoublePack base_lo = select(hi, DoublePack(3.061616997868383e-17), select(mid, DoublePack(3.060132146563891e-18), DoublePack(0.0)));
  const DoublePack u = (n - c * d) / (d + c * n);
  const DoublePack z = u * u;
  return base + ((u + u * z * horner(z, kAtanCoef)) + base_lo);
}

constexpr double kExpm1Coef[12] = {  // 1/k!, k = 2…13
    0.5, 0.16666666666666666, 0.041666666666666664, 0.008333333333333333, 0.001388888888888889,
    0.0001984126984126984, 2.48015873015873e-05, 2.7557319223985893e-06, 2.755731922398589e-07,
    2.505210838544172e-08, 2.08767569878681e-09, 1.6059043836821613e-10};

// x = n·ln 2 + r, |r| ≤ ln 2/2 (a few ulp more where n·ln 2 rounds), ln 2 = L1 + L2 with L1 of 42 significant
// bits (n·L1 exact for |n| < 2¹¹). NaN in x gives NaN in r (and n = 0).
inline void reduce_ln2(DoublePack x, DoublePack* r, dbits* n) {
  const DoublePack j = rint(select(x == x, x, DoublePack(0.0)) * DoublePack(1.4426950408889634), n);
  *r = (x - j * DoublePack(0.6931471805598903)) - j * DoublePack(5.497923018708371e-14);
}

inline DoublePack expm1_reduced(DoublePack r) { return r + r * r * horner(r, kExpm1Coef); }  // e^r − 1, |r| ≤ ln 2/2

inline DoublePack pow2(dbits n) { return from_bits((n + 1023) << 52); }  // 2ⁿ for integers n ∈ [−1022, 1023]

constexpr double kLogCoef[10] = {  // 2/(2k + 1), k = 1…10
    0.6666666666666666, 0.4, 0.2857142857142857, 0.2222222222222222, 0.18181818181818182,
    0.15384615384615385, 0.13333333333333333, 0.11764705882352941, 0.10526315789473684, 0.09523809523809523};
}  // namespace simd_detail

inline void sincos_(DoublePack a, DoublePack* s, DoublePack* c) { simd_detail::sincos(a, s, c); }

inline DoublePack sin_(DoublePack a) {
  DoublePack s, c;
  simd_detail::sincos(a, &s, &c);
  return s;
}

inline DoublePack cos_(DoublePack a) {
  DoublePack s, c;
  simd_detail::sincos(a, &s, &c);
  return c;
}

// atan2(y, x) ∈ [−π, π], the quadrant from the signs of x and y, atan2(±0, x) = ±0 or ±π
inline DoublePack atan2_(DoublePack y, DoublePack x) {
  using namespace simd_detail;
  const DoublePack ax = abs(x), ay = abs(y);
  const DoubleMask swap = ax < ay;
  const DoublePack mx = select(swap, ay, ax), mn = select(swap, ax, ay);
  const DoublePack scale = select(DoublePack(1e307) < mx, DoublePack(0.25), DoublePack(1.0));  // d + c·n stays finite
  DoublePack r = atan01(select(mx == DoublePack(0.0), DoublePack(0.0), mn * scale), select(mx == DoublePack(0.0), DoublePack(1.0), mx * scale));
  r = select(swap, DoublePack(1.5707963267948966) - (r - DoublePack(6.123233995736766e-17)), r);  // π/2 and π in two parts
  const DoubleMask neg_x = x < DoublePack(0.0);
  const DoubleMask x_sign{bits(x) < 0};  // x = −0 counts as negative, as in atan2
  r = select(neg_x | (x_sign & (mx == DoublePack(0.0))), DoublePack(3.141592653589793) - (r - DoublePack(1.2246467991473532e-16)), r);
  return flip_sign(r, bits(y));
}

// e^x: x clamped to [−746, 710] first (e^710 overflows to +Inf and e^−746 underflows to 0 in the last product,
// as libm's do; NaN passes), 2ⁿ in two factors so that every factor is a normal double
inline DoublePack exp_(DoublePack x) {
  using namespace simd_detail;
  const DoublePack xc = select(x < DoublePack(-746.0), DoublePack(-746.0), select(x > DoublePack(710.0), DoublePack(710.0), x));
  DoublePack r;
  dbits n;
  reduce_ln2(xc, &r, &n);
  const dbits n1 = n >> 1;
  return (DoublePack(1.0) + expm1_reduced(r)) * pow2(n1) * pow2(n - n1);
}

// e^x − 1 = 2ⁿ·(e^r − 1) + (2ⁿ − 1), both terms exact but for one rounding each (e^r − 1 itself for n = 0,
// so relative accuracy near 0); for x > 40, e^x − 1 = e^x to rounding, and below −40 it is −1
inline DoublePack expm1_(DoublePack x) {
  using namespace simd_detail;
  const DoublePack xc = select(x < DoublePack(-40.0), DoublePack(-40.0), select(x > DoublePack(40.0), DoublePack(40.0), x));
  DoublePack r;
  dbits n;
  reduce_ln2(xc, &r, &n);
  const DoublePack t = pow2(n);
  return select(x > DoublePack(40.0), exp_(x) - DoublePack(1.0), t * expm1_reduced(r) + (t - DoublePack(1.0)));
}

// log x = e·ln 2 + log m, x = 2ᵉ·m, m ∈ [√½, √2) (subnormal x scaled by 2⁵⁴ first); log(±0) = −Inf,
// log(+Inf) = +Inf, NaN for x < 0 and NaN
inline DoublePack log_(DoublePack x) {
  using namespace simd_detail;
  const DoubleMask tiny = x < DoublePack(2.2250738585072014e-308);  // below the smallest normal double
  const DoublePack xs = select(tiny, x * DoublePack(18014398509481984.0), x);  // 2⁵⁴
  const dbits b = bits(xs);
  dbits e = ((b >> 52) & 0x7ff) - 1023;
  DoublePack m = from_bits((b & 0x000fffffffffffffLL) | 0x3ff0000000000000LL);  // [1, 2)
  const DoubleMask big = DoublePack(1.4142135623730951) < m;
  m = select(big, m * DoublePack(0.5), m);
  e = e - big.m - (tiny.m & 54);  // big.m is −1 where set
  // log m = 2s + s·R(s²), written f − (f²/2 − s·(f²/2 + R)) as in the float version
  const DoublePack f = m - DoublePack(1.0);
  const DoublePack sv = f / (f + DoublePack(2.0));
  const DoublePack z = sv * sv;
  const DoublePack R = z * horner(z, kLogCoef);
  const DoublePack hfsq = DoublePack(0.5) * f * f;
  const DoublePack fe = int_to_double(e);  // e·ln 2 in two parts, L1 of 42 bits (e·L1 exact)
  DoublePack out = fe * DoublePack(0.6931471805598903) + (f - (hfsq - (sv * (hfsq + R) + fe * DoublePack(5.497923018708371e-14))));
  const DoublePack inf = DoublePack(__builtin_inf());
  out = select(x == inf, inf, out);
  out = select(x == DoublePack(0.0), -inf, out);
  return select(x >= DoublePack(0.0), out, DoublePack(__builtin_nan("")));  // x < 0 or NaN
}

}  // namespace torchlie

#endif
