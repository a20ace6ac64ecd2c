// CUDA kernels: one thread per batch element, on the current stream of the input's device. Built only
// when torch is a CUDA build and nvcc is found (torchlie/_cpp.py); shares lie.h with the CPU kernels.
#include <ATen/Dispatch.h>
#include <c10/cuda/CUDAStream.h>
#include <c10/cuda/CUDAException.h>
#include <torch/library.h>

#include "launch.h"
#include "lie.h"
#include "rotation.h"

namespace torchlie {
namespace {

template <typename Op, typename T>
__global__ void cuda_loop(int64_t n, Arg a0, Arg a1, Arg a2, T* out) {
  const int64_t i = blockIdx.x * static_cast<int64_t>(blockDim.x) + threadIdx.x;
  if (i >= n) return;
  T b0[Op::k0 > 0 ? Op::k0 : 1], b1[Op::k1 > 0 ? Op::k1 : 1], b2[Op::k2 > 0 ? Op::k2 : 1];
  const T* x0 = element<T, Op::k0>(a0, i, b0);
  const T* x1 = Op::nin > 1 ? element<T, Op::k1>(a1, i, b1) : nullptr;
  const T* x2 = Op::nin > 2 ? element<T, Op::k2>(a2, i, b2) : nullptr;
  Op::template apply<T>(x0, x1, x2, out + i * Op::kout);
}

template <typename Op>
void cuda_kernel(int64_t n, const Arg* args, void* out, at::ScalarType dtype) {
  AT_DISPATCH_FLOATING_TYPES(dtype, "torchlie_cuda", [&] {
    constexpr int threads = 128;
    const int64_t blocks = (n + threads - 1) / threads;
    cuda_loop<Op, scalar_t><<<blocks, threads, 0, c10::cuda::getCurrentCUDAStream()>>>(
        n, args[0], args[1], args[2], static_cast<scalar_t*>(out));
    C10_CUDA_KERNEL_LAUNCH_CHECK();
  });
}

}  // namespace

TORCH_LIBRARY_IMPL(torchlie, CUDA, m) { TORCHLIE_IMPL_ALL(m, cuda_kernel) }

}  // namespace torchlie
