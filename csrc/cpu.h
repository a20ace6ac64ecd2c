// CPU kernels: one pass over memory per op, the batch split across threads with at::parallel_for.
// float32 runs a FloatPack of batch elements at a time (8, or 16 with AVX-512) through lie.h's maths
// instantiated on it, float64 a DoublePack (4, or 8) (simd.h); without SIMD (a compiler without vector
// extensions) one element at a time. Under AVX2, a whole pack's contiguous rows load and store through register
// transposes: 8 × 8 floats or 4 × 4 doubles; on 512-bit packs, a float pack's whole blocks by one transpose of
// its 16 rows and the rest per 256-bit half. Tails, strided and broadcast inputs go entry by entry.
// Included by the two files that register the CPU kernels (cpu.cpp: the groups' ops; cpu_element.cpp: the
// element ops), so that the compiler builds the two halves of the op table in parallel.
#pragma once

#include <ATen/Dispatch.h>
#include <ATen/Parallel.h>

#include "launch.h"
#include "lie.h"
#include "group_ops.h"
#include "rotation.h"
#include "simd.h"

#ifdef __AVX2__
#include <immintrin.h>

#include <type_traits>
#endif

namespace torchlie {
namespace cpu {

constexpr int64_t kGrain = 1024;  // ~20–200 ns per element: chunks of 1024 elements per thread

template <typename Op, typename T>
void cpu_loop(int64_t n, const Arg* args, void* out_) {
  const auto outs = output_ptrs<Op, T>(out_);
  at::parallel_for(0, n, kGrain, [&](int64_t begin, int64_t end) {
    T b0[Op::k0 > 0 ? Op::k0 : 1], b1[Op::k1 > 0 ? Op::k1 : 1], b2[Op::k2 > 0 ? Op::k2 : 1];
    for (int64_t i = begin; i < end; ++i) {
      const T* x0 = element<T, Op::k0>(args[0], i, b0);
      const T* x1 = Op::nin > 1 ? element<T, Op::k1>(args[1], i, b1) : nullptr;
      const T* x2 = Op::nin > 2 ? element<T, Op::k2>(args[2], i, b2) : nullptr;
      apply_element<Op>(x0, x1, x2, i, outs[0], outs[1], outs[2]);
    }
  });
}

#ifdef TORCHLIE_HAVE_SIMD
template <typename P>
constexpr int kLanes = sizeof(P) / sizeof(typename Real<P>::type);

#define TORCHLIE_INLINE inline __attribute__((always_inline))

#ifdef __AVX2__
// K packs of L lanes (pack k: entry k of L batch elements) -> the L elements' K contiguous entries each, a block
// of L entries at a time by an L×L transpose in registers; the last block's rows, shorter than L, by full stores
// that the later ones overwrite (packs_to_rows), so nothing outside the L elements is written; loads transpose
// the same way (the last block's rows by full loads and, at the end, masked ones: partial_rows_to_packs) or
// gather a short last block's entries one by one (no read outside the L elements either).
TORCHLIE_INLINE void transpose8(__m256* r) {
  __m256 t[8], u[8];
  for (int j = 0; j < 8; j += 2) {
    t[j] = _mm256_unpacklo_ps(r[j], r[j + 1]);
    t[j + 1] = _mm256_unpackhi_ps(r[j], r[j + 1]);
  }
  for (int j = 0; j < 8; j += 4) {
    u[j] = _mm256_shuffle_ps(t[j], t[j + 2], _MM_SHUFFLE(1, 0, 1, 0));
    u[j + 1] = _mm256_shuffle_ps(t[j], t[j + 2], _MM_SHUFFLE(3, 2, 3, 2));
    u[j + 2] = _mm256_shuffle_ps(t[j + 1], t[j + 3], _MM_SHUFFLE(1, 0, 1, 0));
    u[j + 3] = _mm256_shuffle_ps(t[j + 1], t[j + 3], _MM_SHUFFLE(3, 2, 3, 2));
  }
  for (int j = 0; j < 4; ++j) {
    r[j] = _mm256_permute2f128_ps(u[j], u[j + 4], 0x20);
    r[j + 4] = _mm256_permute2f128_ps(u[j], u[j + 4], 0x31);
  }
}

TORCHLIE_INLINE void transpose4(__m256d* r) {
  const __m256d t0 = _mm256_unpacklo_pd(r[0], r[1]), t1 = _mm256_unpackhi_pd(r[0], r[1]);
  const __m256d t2 = _mm256_unpacklo_pd(r[2], r[3]), t3 = _mm256_unpackhi_pd(r[2], r[3]);
  r[0] = _mm256_permute2f128_pd(t0, t2, 0x20);
  r[1] = _mm256_permute2f128_pd(t1, t3, 0x20);
  r[2] = _mm256_permute2f128_pd(t0, t2, 0x31);
  r[3] = _mm256_permute2f128_pd(t1, t3, 0x31);
}

// one row of L entries of a pack's type: a load, a load of its first n entries (n < L), a store
struct RowsF8 {
  using V = __m256;
  static constexpr int L = 8;
  static TORCHLIE_INLINE V load(const float* q) { return _mm256_loadu_ps(q); }
  static TORCHLIE_INLINE V load_first(const float* q, int n) {  // entries past the first n read as 0, not at all
    return _mm256_maskload_ps(q, _mm256_cmpgt_epi32(_mm256_set1_epi32(n), _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7)));
  }
  static TORCHLIE_INLINE void store(float* o, V r) { _mm256_storeu_ps(o, r); }
  static TORCHLIE_INLINE void transpose(V* r) { transpose8(r); }
};

struct RowsD4 {
  using V = __m256d;
  static constexpr int L = 4;
  static TORCHLIE_INLINE V load(const double* q) { return _mm256_loadu_pd(q); }
  static TORCHLIE_INLINE V load_first(const double* q, int n) {
    return _mm256_maskload_pd(q, _mm256_cmpgt_epi64(_mm256_set1_epi64x(n), _mm256_setr_epi64x(0, 1, 2, 3)));
  }
  static TORCHLIE_INLINE void store(double* o, V r) { _mm256_storeu_pd(o, r); }
  static TORCHLIE_INLINE void transpose(V* r) { transpose4(r); }
};

// the rows of a pack's scalar type, and the pack of one such row (P itself, or half of an AVX-512 pack)
template <typename P>
using Rows = std::conditional_t<std::is_same_v<typename Real<P>::type, float>, RowsF8, RowsD4>;

template <typename P>
using RowPack = Pack<typename Real<P>::type, std::conditional_t<std::is_same_v<typename Real<P>::type, float>, int32_t,
                                                                 int64_t>, Rows<P>::L>;

// the entries [0, E) of L rows of K (E a multiple of L): the whole blocks of a load
template <int E, int K, typename P>
TORCHLIE_INLINE void rows_to_packs(const typename Real<P>::type* q, P* packs) {
  using R = Rows<P>;
  for (int k0 = 0; k0 < E; k0 += R::L) {
    typename R::V r[R::L];
    for (int l = 0; l < R::L; ++l) r[l] = R::load(q + l * K + k0);
    R::transpose(r);
    for (int j = 0; j < R::L; ++j) packs[k0 + j].x = reinterpret_cast<typename P::v&>(r[j]);
  }
}

// whether a full access of L entries from entry e of row l, of L rows of K entries, stays inside the L rows (the
// partial block's loads and stores below)
constexpr bool fits_in_rows(int l, int e, int K, int L) { return l * K + e + L <= L * K; }

// The partial block's n = K − E entries of L rows of K, as packs E to K − 1, loaded as packs_to_rows below stores
// them: a full load per row, reading on into the next rows' entries, which the transpose leaves out, and a
// masked load (no read past the L rows; unlike the masked stores, fast on AMD and Intel alike) for the rows
// whose full load would pass their end
template <int E, int K, typename P>
TORCHLIE_INLINE void partial_rows_to_packs(const typename Real<P>::type* q, P* packs) {
  using R = Rows<P>;
  constexpr int L = R::L, n = K - E;
  typename R::V r[L];
  for (int l = 0; l < L; ++l) r[l] = fits_in_rows(l, E, K, L) ? R::load(q + l * K + E) : R::load_first(q + l * K + E, n);
  R::transpose(r);
  for (int j = 0; j < n; ++j) packs[E + j].x = reinterpret_cast<typename P::v&>(r[j]);
}

// The partial block (the last K − whole entries of each row, fewer than L) is stored first, each row by a full
// store of L entries that runs on into the next rows' first entries, which the later stores overwrite (the
// whole blocks' stores, and for K < L the next rows' own); only the rows whose store would pass the end of the
// L rows are stored entry by entry. No masked stores: AMD's (Zen 2's vmaskmovps) cost tens of cycles each. A partial
// block of one entry (a 3 × 3 output) is stored lane by lane instead: L scalar stores, not a transpose of L packs
// for one (so3_angle_backward at 10⁵ elements in float32: ~7 % less time, so3.exp ~7 %)
template <int K, typename P>
TORCHLIE_INLINE void partial_packs_to_rows(const P* packs, typename Real<P>::type* o) {
  using R = Rows<P>;
  using S = typename Real<P>::type;
  constexpr int L = R::L, whole = K / L * L, n = K - whole;
  if constexpr (n == 1) {  // one entry per row: its L lanes stored one by one, not a transpose of L packs
    for (int l = 0; l < L; ++l) o[l * K + whole] = packs[whole].x[l];
  } else if constexpr (n > 0) {
    typename R::V r[L];
    for (int j = 0; j < L; ++j)
      r[j] = j < n ? reinterpret_cast<const typename R::V&>(packs[whole + j].x) : typename R::V{};
    R::transpose(r);
    for (int l = 0; l < L; ++l) {
      S* q = o + l * K + whole;
      if (fits_in_rows(l, whole, K, L)) {
        R::store(q, r[l]);
      } else {
        alignas(32) S t[L];
        R::store(t, r[l]);
        for (int e = 0; e < n; ++e) q[e] = t[e];
      }
    }
  }
}

template <int K, typename P>
TORCHLIE_INLINE void packs_to_rows(const P* packs, typename Real<P>::type* o) {
  using R = Rows<P>;
  constexpr int L = R::L, whole = K / L * L;
  partial_packs_to_rows<K, P>(packs, o);
  for (int k0 = 0; k0 < whole; k0 += L) {
    typename R::V r[L];
    for (int j = 0; j < L; ++j) r[j] = reinterpret_cast<const typename R::V&>(packs[k0 + j].x);
    R::transpose(r);
    for (int l = 0; l < L; ++l) R::store(o + l * K + k0, r[l]);
  }
}

#ifdef TORCHLIE_AVX512_PACKS
// 16 rows' whole blocks of 8 floats at once: register l holds rows l and l + 8 of a block, one per 256-bit half,
// and transpose8's steps run in both halves together (in-lane unpacks and shuffles, then one two-source permute
// for the step across 128-bit lanes), so that register j comes out as entry j of the 16 rows: a FloatPack
TORCHLIE_INLINE void transpose8_halves(__m512* r) {
  __m512 t[8], u[8];
  for (int j = 0; j < 8; j += 2) {
    t[j] = _mm512_unpacklo_ps(r[j], r[j + 1]);
    t[j + 1] = _mm512_unpackhi_ps(r[j], r[j + 1]);
  }
  for (int j = 0; j < 8; j += 4) {
    u[j] = _mm512_shuffle_ps(t[j], t[j + 2], _MM_SHUFFLE(1, 0, 1, 0));
    u[j + 1] = _mm512_shuffle_ps(t[j], t[j + 2], _MM_SHUFFLE(3, 2, 3, 2));
    u[j + 2] = _mm512_shuffle_ps(t[j + 1], t[j + 3], _MM_SHUFFLE(1, 0, 1, 0));
    u[j + 3] = _mm512_shuffle_ps(t[j + 1], t[j + 3], _MM_SHUFFLE(3, 2, 3, 2));
  }
  const __m512i lo = _mm512_setr_epi32(0, 1, 2, 3, 16, 17, 18, 19, 8, 9, 10, 11, 24, 25, 26, 27);
  const __m512i hi = _mm512_setr_epi32(4, 5, 6, 7, 20, 21, 22, 23, 12, 13, 14, 15, 28, 29, 30, 31);
  for (int j = 0; j < 4; ++j) {
    r[j] = _mm512_permutex2var_ps(u[j], lo, u[j + 4]);
    r[j + 4] = _mm512_permutex2var_ps(u[j], hi, u[j + 4]);
  }
}

// the entries of rows of K that a P's loads and stores move as whole blocks of 8 floats of 16 rows at once
template <typename P, int K>
constexpr int kWideEntries = std::is_same_v<typename Real<P>::type, float> ? K / 8 * 8 : 0;

template <int E, int K>
TORCHLIE_INLINE void wide_rows_to_packs(const float* q, FloatPack* packs) {
  for (int k0 = 0; k0 < E; k0 += 8) {
    __m512 r[8];
    for (int l = 0; l < 8; ++l)
      r[l] = _mm512_insertf32x8(_mm512_castps256_ps512(_mm256_loadu_ps(q + l * K + k0)),
                                _mm256_loadu_ps(q + (l + 8) * K + k0), 1);
    transpose8_halves(r);
    for (int j = 0; j < 8; ++j) packs[k0 + j].x = reinterpret_cast<FloatPack::v&>(r[j]);
  }
}

template <int E, int K>
TORCHLIE_INLINE void wide_packs_to_rows(const FloatPack* packs, float* o) {
  for (int k0 = 0; k0 < E; k0 += 8) {
    __m512 r[8];
    for (int j = 0; j < 8; ++j) r[j] = reinterpret_cast<const __m512&>(packs[k0 + j].x);
    transpose8_halves(r);
    for (int l = 0; l < 8; ++l) {
      _mm256_storeu_ps(o + l * K + k0, _mm512_castps512_ps256(r[l]));
      _mm256_storeu_ps(o + (l + 8) * K + k0, _mm512_extractf32x8_ps(r[l], 1));
    }
  }
}
#endif

#endif

// The entries past the whole blocks of L contiguous rows of K (L = H's lanes), as packs H: transposed in
// registers where there are enough of them to pay for a transpose (at least 3 of 8 floats, 2 of 4 doubles: each
// gathered costs L loads and inserts), else gathered
template <int K, typename H>
TORCHLIE_INLINE void contiguous_tail_to_packs(const typename Real<H>::type* q, H* packs) {
  constexpr int L = kLanes<H>;
#ifdef __AVX2__
  constexpr int whole = K / L * L;
  if constexpr (K - whole >= (L == 8 ? 3 : 2)) {
    partial_rows_to_packs<whole, K, H>(q, packs);
    return;
  }
#else
  constexpr int whole = 0;
#endif
  for (int k = whole; k < K; ++k)
    for (int l = 0; l < L; ++l) packs[k].x[l] = q[l * K + k];
}

// The K entries of L contiguous rows (L = H's lanes), as K packs H: whole blocks of L by register transposes, then
// the tail
template <int K, typename H>
TORCHLIE_INLINE void contiguous_rows_to_packs(const typename Real<H>::type* q, H* packs) {
#ifdef __AVX2__
  constexpr int whole = K / kLanes<H> * kLanes<H>;
  if constexpr (whole > 0) rows_to_packs<whole, K, H>(q, packs);
#endif
  contiguous_tail_to_packs<K, H>(q, packs);
}

// lanes l < m of pack k are entry k of elements i + l (the rest repeat element i, so stay finite)
template <int K, typename P>
TORCHLIE_INLINE void load_packs(const Arg& a, int64_t i, int m, P* packs) {
  using S = typename Real<P>::type;
  constexpr int L = kLanes<P>;
  if constexpr (K == 0) return;
  const S* p = static_cast<const S*>(a.ptr);
  if (m == L && a.s1 == 1 && a.s0 == K) {  // contiguous
    const S* q = p + i * K;
#ifdef TORCHLIE_AVX512_PACKS
    // float: whole blocks of 8 entries of the 16 rows at once (wide_rows_to_packs); the rest (double: every
    // entry) per half of the rows as AVX2 does them, the halves joined
    using H = RowPack<P>;
    constexpr int LH = kLanes<H>, wide = kWideEntries<P, K>;
    H lo[K > 0 ? K : 1], hi[K > 0 ? K : 1];  // K = 0 returned above; no zero-length arrays either way
    if constexpr (wide > 0) {
      wide_rows_to_packs<wide, K>(q, packs);
      contiguous_tail_to_packs<K, H>(q, lo);
      contiguous_tail_to_packs<K, H>(q + LH * K, hi);
    } else {
      contiguous_rows_to_packs<K, H>(q, lo);
      contiguous_rows_to_packs<K, H>(q + LH * K, hi);
    }
    for (int k = wide; k < K; ++k) packs[k].x = join_halves(lo[k].x, hi[k].x);
#else
    contiguous_rows_to_packs<K, P>(q, packs);
#endif
    return;
  }
  if (a.s0 == 0) {  // one element for the whole batch (an expanded gradient): its entries in every lane
    for (int k = 0; k < K; ++k) packs[k] = P(p[k * a.s1]);
    return;
  }
  for (int l = 0; l < L; ++l) {
    const int64_t e = i + (l < m ? l : 0);
    for (int k = 0; k < K; ++k) packs[k].x[l] = p[e * a.s0 + k * a.s1];
  }
}

// lanes l < m of the K packs y as the rows of K entries of elements i + l, at o
template <int K, typename P>
TORCHLIE_INLINE void store_packs(const P* y, int m, typename Real<P>::type* o) {
  constexpr int L = kLanes<P>;
  if (m == L) {
#ifdef __AVX2__
    if constexpr (K > 1) {
#ifdef TORCHLIE_AVX512_PACKS
      // as load_packs: the tail (double: every entry) per half first, then float's whole blocks at once
      using H = RowPack<P>;
      constexpr int LH = kLanes<H>, wide = kWideEntries<P, K>;
      H lo[K], hi[K];
      for (int k = wide; k < K; ++k) {
        lo[k].x = lower_half(y[k].x);
        hi[k].x = upper_half(y[k].x);
      }
      if constexpr (wide > 0) {
        partial_packs_to_rows<K, H>(lo, o);
        partial_packs_to_rows<K, H>(hi, o + LH * K);
        wide_packs_to_rows<wide, K>(y, o);
      } else {
        packs_to_rows<K, H>(lo, o);
        packs_to_rows<K, H>(hi, o + LH * K);
      }
#else
      packs_to_rows<K, P>(y, o);
#endif
      return;
    }
#endif
    for (int l = 0; l < L; ++l)
      for (int k = 0; k < K; ++k) o[l * K + k] = y[k].x[l];
  } else {
    for (int l = 0; l < m; ++l)
      for (int k = 0; k < K; ++k) o[l * K + k] = y[k].x[l];
  }
}

template <typename Op, typename P>
void cpu_loop_simd(int64_t n, const Arg* args, void* out_) {
  constexpr int L = kLanes<P>;
  constexpr int K1 = Outputs<Op>::k1, K2 = Outputs<Op>::k2, K3 = Outputs<Op>::k3;
  using S = typename Real<P>::type;
  const auto outs = output_ptrs<Op, S>(out_);
  at::parallel_for(0, n, kGrain, [&](int64_t begin, int64_t end) {
    P x0[Op::k0 > 0 ? Op::k0 : 1], x1[Op::k1 > 0 ? Op::k1 : 1], x2[Op::k2 > 0 ? Op::k2 : 1], y[Op::kout];
    for (int64_t i = begin; i < end; i += L) {
      const int m = static_cast<int>(end - i < L ? end - i : L);
      load_packs<Op::k0>(args[0], i, m, x0);
      load_packs<(Op::nin > 1 ? Op::k1 : 0)>(args[1], i, m, x1);
      load_packs<(Op::nin > 2 ? Op::k2 : 0)>(args[2], i, m, x2);
      Op::template apply<P>(x0, x1, x2, y);
      store_packs<K1, P>(y, m, outs[0] + i * K1);
      if constexpr (K2 > 0) store_packs<K2, P>(y + K1, m, outs[1] + i * K2);  // two or three outputs (Outputs)
      if constexpr (K3 > 0) store_packs<K3, P>(y + K1 + K2, m, outs[2] + i * K3);
    }
  });
}
#endif

template <typename Op>
void cpu_kernel(int64_t n, const Arg* args, void* out, at::ScalarType dtype) {
#ifdef TORCHLIE_HAVE_SIMD
  // both dtypes run on packs only: no scalar instantiation of the maths
  if (dtype == at::kFloat) return cpu_loop_simd<Op, FloatPack>(n, args, out);
  TORCH_CHECK(dtype == at::kDouble, "torchlie_cpu: unsupported dtype ", dtype);
  cpu_loop_simd<Op, DoublePack>(n, args, out);
#else
  AT_DISPATCH_FLOATING_TYPES(dtype, "torchlie_cpu", [&] { cpu_loop<Op, scalar_t>(n, args, out); });
#endif
}

}  // namespace cpu
}  // namespace torchlie
