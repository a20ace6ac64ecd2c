// CPU kernels: one pass over memory per op, the batch split across threads with at::parallel_for.
#include <ATen/Dispatch.h>
#include <ATen/Parallel.h>
#include <torch/library.h>

#include "launch.h"
#include "lie.h"

namespace torchlie {
namespace {

// element i of an (N, K) input: a pointer into the tensor when contiguous, else gathered into buf
template <typename T, int K>
inline const T* element(const Arg& a, int64_t i, T* buf) {
  const T* p = static_cast<const T*>(a.ptr);
  if (a.s1 == 1 && a.s0 == K) return p + i * K;
  for (int k = 0; k < K; ++k) buf[k] = p[i * a.s0 + k * a.s1];
  return buf;
}

template <typename Op, typename T>
void cpu_loop(int64_t n, const Arg* args, T* out) {
  // ~20–200 ns per element: split into chunks of 1024 elements
  at::parallel_for(0, n, 1024, [&](int64_t begin, int64_t end) {
    T b0[Op::k0 > 0 ? Op::k0 : 1], b1[Op::k1 > 0 ? Op::k1 : 1], b2[Op::k2 > 0 ? Op::k2 : 1];
    for (int64_t i = begin; i < end; ++i) {
      const T* x0 = element<T, Op::k0>(args[0], i, b0);
      const T* x1 = Op::nin > 1 ? element<T, Op::k1>(args[1], i, b1) : nullptr;
      const T* x2 = Op::nin > 2 ? element<T, Op::k2>(args[2], i, b2) : nullptr;
      Op::template apply<T>(x0, x1, x2, out + i * Op::kout);
    }
  });
}

template <typename Op>
void cpu_kernel(int64_t n, const Arg* args, void* out, at::ScalarType dtype) {
  AT_DISPATCH_FLOATING_TYPES(dtype, "torchlie_cpu", [&] { cpu_loop<Op, scalar_t>(n, args, static_cast<scalar_t*>(out)); });
}

}  // namespace

TORCH_LIBRARY_IMPL(torchlie, CPU, m) {
  TORCHLIE_IMPL_GROUP(m, so2, SO2, 1, 2, cpu_kernel)
  TORCHLIE_IMPL_GROUP(m, so3, SO3, 3, 3, cpu_kernel)
  TORCHLIE_IMPL_GROUP(m, se2, SE2, 3, 3, cpu_kernel)
  TORCHLIE_IMPL_GROUP(m, se3, SE3, 6, 4, cpu_kernel)
}

}  // namespace torchlie
