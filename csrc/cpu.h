// CPU kernels: one pass over memory per op, the batch split across threads with at::parallel_for.
// float32 runs 8 batch elements at a time through lie.h's maths instantiated on the SIMD pack F8
// (simd.h); float64 runs one element at a time (lie.h on double, libm's sin, cos, atan2, exp, expm1, log).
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
// lanes l < m of pack k are entry k of elements i + l (the rest repeat element i, so stay finite)
template <int K>
inline void load_packs(const Arg& a, int64_t i, int m, F8* packs) {
  if (K == 0) return;
  const float* p = static_cast<const float*>(a.ptr);
  if (m == 8 && a.s1 == 1 && a.s0 == K) {  // contiguous: fixed strides, so the transpose vectorises
    const float* q = p + i * K;
    for (int k = 0; k < K; ++k)
      for (int l = 0; l < 8; ++l) packs[k].x[l] = q[l * K + k];
    return;
  }
  for (int l = 0; l < 8; ++l) {
    const int64_t e = i + (l < m ? l : 0);
    for (int k = 0; k < K; ++k) packs[k].x[l] = p[e * a.s0 + k * a.s1];
  }
}

template <typename Op>
void cpu_loop_simd(int64_t n, const Arg* args, float* out) {
  at::parallel_for(0, n, kGrain, [&](int64_t begin, int64_t end) {
    F8 x0[Op::k0 > 0 ? Op::k0 : 1], x1[Op::k1 > 0 ? Op::k1 : 1], x2[Op::k2 > 0 ? Op::k2 : 1], y[Op::kout];
    for (int64_t i = begin; i < end; i += 8) {
      const int m = static_cast<int>(end - i < 8 ? end - i : 8);
      load_packs<Op::k0>(args[0], i, m, x0);
      load_packs<(Op::nin > 1 ? Op::k1 : 0)>(args[1], i, m, x1);
      load_packs<(Op::nin > 2 ? Op::k2 : 0)>(args[2], i, m, x2);
      Op::template apply<F8>(x0, x1, x2, y);
      float* o = out + i * Op::kout;
      if (m == 8) {
        for (int l = 0; l < 8; ++l)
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
  // float32 runs on the packs only: no scalar float instantiation (a third less to compile)
  if (dtype == at::kFloat) return cpu_loop_simd<Op>(n, args, static_cast<float*>(out));
  TORCH_CHECK(dtype == at::kDouble, "torchlie_cpu: unsupported dtype ", dtype);
  cpu_loop<Op, double>(n, args, static_cast<double*>(out));
#else
  AT_DISPATCH_FLOATING_TYPES(dtype, "torchlie_cpu", [&] { cpu_loop<Op, scalar_t>(n, args, static_cast<scalar_t*>(out)); });
#endif
}

}  // namespace cpu
}  // namespace torchlie
