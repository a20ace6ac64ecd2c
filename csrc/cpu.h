// CPU kernels: one pass over memory per op, the batch split across threads with at::parallel_for.
// float32 runs 8 batch elements at a time through lie.h's maths instantiated on the SIMD pack F8, float64 4
// at a time on D4 (simd.h); without SIMD (a compiler without vector extensions) one element at a time.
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

namespace torchlie {
namespace cpu {

constexpr int64_t kGrain = 1024;  // ~20–200 ns per element: chunks of 1024 elements per thread

template <typename Op, typename T>
void cpu_loop(int64_t n, const Arg* args, T* out) {
  at::parallel_for(0, n, kGrain, [&](int64_t begin, int64_t end) {
    T b0[Op::k0 > 0 ? Op::k0 : 1], b1[Op::k1 > 0 ? Op::k1 : 1], b2[Op::k2 > 0 ? Op::k2 : 1];
    for (int64_t i = begin; i < end; ++i) {
      const T* x0 = element<T, Op::k0>(args[0], i, b0);
      const T* x1 = Op::nin > 1 ? element<T, Op::k1>(args[1], i, b1) : nullptr;
      const T* x2 = Op::nin > 2 ? element<T, Op::k2>(args[2], i, b2) : nullptr;
      Op::template apply<T>(x0, x1, x2, out + i * Op::kout);
    }
  });
}

#ifdef TORCHLIE_HAVE_SIMD
template <typename P>
constexpr int kLanes = sizeof(P) / sizeof(typename Real<P>::type);

// lanes l < m of pack k are entry k of elements i + l (the rest repeat element i, so stay finite)
template <int K, typename P>
inline void load_packs(const Arg& a, int64_t i, int m, P* packs) {
  using S = typename Real<P>::type;
  constexpr int L = kLanes<P>;
  if (K == 0) return;
  const S* p = static_cast<const S*>(a.ptr);
  if (m == L && a.s1 == 1 && a.s0 == K) {  // contiguous: fixed strides, so the transpose vectorises
    const S* q = p + i * K;
    for (int k = 0; k < K; ++k)
      for (int l = 0; l < L; ++l) packs[k].x[l] = q[l * K + k];
    return;
  }
  for (int l = 0; l < L; ++l) {
    const int64_t e = i + (l < m ? l : 0);
    for (int k = 0; k < K; ++k) packs[k].x[l] = p[e * a.s0 + k * a.s1];
  }
}

template <typename Op, typename P>
void cpu_loop_simd(int64_t n, const Arg* args, typename Real<P>::type* out) {
  constexpr int L = kLanes<P>;
  at::parallel_for(0, n, kGrain, [&](int64_t begin, int64_t end) {
    P x0[Op::k0 > 0 ? Op::k0 : 1], x1[Op::k1 > 0 ? Op::k1 : 1], x2[Op::k2 > 0 ? Op::k2 : 1], y[Op::kout];
    for (int64_t i = begin; i < end; i += L) {
      const int m = static_cast<int>(end - i < L ? end - i : L);
      load_packs<Op::k0>(args[0], i, m, x0);
      load_packs<(Op::nin > 1 ? Op::k1 : 0)>(args[1], i, m, x1);
      load_packs<(Op::nin > 2 ? Op::k2 : 0)>(args[2], i, m, x2);
      Op::template apply<P>(x0, x1, x2, y);
      auto* o = out + i * Op::kout;
      if (m == L) {
        for (int l = 0; l < L; ++l)
          for (int k = 0; k < Op::kout; ++k) o[l * Op::kout + k] = y[k].x[l];
      } else {
        for (int l = 0; l < m; ++l)
          for (int k = 0; k < Op::kout; ++k) o[l * Op::kout + k] = y[k].x[l];
      }
    }
  });
}
#endif

template <typename Op>
void cpu_kernel(int64_t n, const Arg* args, void* out, at::ScalarType dtype) {
#ifdef TORCHLIE_HAVE_SIMD
  // both dtypes run on packs only: no scalar instantiation of the maths
  if (dtype == at::kFloat) return cpu_loop_simd<Op, F8>(n, args, static_cast<float*>(out));
  TORCH_CHECK(dtype == at::kDouble, "torchlie_cpu: unsupported dtype ", dtype);
  cpu_loop_simd<Op, D4>(n, args, static_cast<double*>(out));
#else
  AT_DISPATCH_FLOATING_TYPES(dtype, "torchlie_cpu", [&] { cpu_loop<Op, scalar_t>(n, args, static_cast<scalar_t*>(out)); });
#endif
}

}  // namespace cpu
}  // namespace torchlie
