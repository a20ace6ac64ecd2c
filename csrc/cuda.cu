// CUDA kernels: one thread per batch element, on the current stream of the input's device. Built only
// when torch is a CUDA build and nvcc is found (torchlie/_cpp.py); shares lie.h with the CPU kernels.
#include <ATen/Dispatch.h>
#include <c10/cuda/CUDAStream.h>
#include <c10/cuda/CUDAException.h>
#include <c10/cuda/CUDAGuard.h>
#include <torch/library.h>

#include "kinematics.h"
#include "launch.h"
#include "lie.h"
#include "group_ops.h"
#include "rotation.h"

namespace torchlie {
namespace {

template <typename Op, typename T>
__global__ void cuda_loop(int64_t n, Arg a0, Arg a1, Arg a2, T* out, T* out2, T* out3) {
  const int64_t i = blockIdx.x * static_cast<int64_t>(blockDim.x) + threadIdx.x;
  if (i >= n) return;
  T b0[Op::k0 > 0 ? Op::k0 : 1], b1[Op::k1 > 0 ? Op::k1 : 1], b2[Op::k2 > 0 ? Op::k2 : 1];
  const T* x0 = element<T, Op::k0>(a0, i, b0);
  const T* x1 = Op::nin > 1 ? element<T, Op::k1>(a1, i, b1) : nullptr;
  const T* x2 = Op::nin > 2 ? element<T, Op::k2>(a2, i, b2) : nullptr;
  apply_element<Op>(x0, x1, x2, i, out, out2, out3);
}

template <typename Op>
void cuda_kernel(int64_t n, const Arg* args, void* out, at::ScalarType dtype) {
  AT_DISPATCH_FLOATING_TYPES(dtype, "torchlie_cuda", [&] {
    constexpr int threads = 128;
    const int64_t blocks = (n + threads - 1) / threads;
    const auto outs = output_ptrs<Op, scalar_t>(out);
    cuda_loop<Op, scalar_t><<<blocks, threads, 0, c10::cuda::getCurrentCUDAStream()>>>(
        n, args[0], args[1], args[2], outs[0], outs[1], outs[2]);
    C10_CUDA_KERNEL_LAUNCH_CHECK();
  });
}


// ---- the kinematics ops (csrc/kinematics.h): one thread per batch element; the chain's tree is copied to
// the device on each call (3 ints per frame), the per-element work space is a scratch tensor
namespace kinematics_cuda {

template <typename T>
__global__ void fk_loop(int64_t N, int64_t n, int64_t F, const T* q, const T* terms, const int64_t* tree, T* out) {
  const int64_t i = blockIdx.x * static_cast<int64_t>(blockDim.x) + threadIdx.x;
  if (i < N) kin::fk_frames(q + i * n, terms, tree, F, F, out + i * 16 * F);
}

template <typename T>
__global__ void fk_backward_loop(int64_t N, int64_t n, int64_t F, const T* G, const T* Tw, const T* screws,
                                 const int64_t* tree, T* work, T* out) {
  const int64_t i = blockIdx.x * static_cast<int64_t>(blockDim.x) + threadIdx.x;
  if (i < N) kin::fk_backward_element(G + i * 16 * F, Tw + i * 16 * F, screws, tree, F, n, work + i * 6 * F, out + i * n);
}

template <typename T>
__global__ void fk_jacobian_loop(int64_t N, int64_t n, int64_t F, const T* q, const T* terms, const T* screws,
                                 const int64_t* tree, int64_t frame, int64_t kind, T* work, T* out) {
  const int64_t i = blockIdx.x * static_cast<int64_t>(blockDim.x) + threadIdx.x;
  if (i < N)
    kin::fk_jacobian_element(q + i * n, terms, screws, tree, F, n, frame, kind, work + i * 16 * (frame + 1),
                             out + i * 6 * n);
}

template <typename T>
__global__ void ik_terms_loop(int64_t N, int64_t n, int64_t F, const T* q, const T* terms, const T* screws,
                              const int64_t* tree, int64_t frame, const T* Tt, T w_pos, T w_rot, T* work, T* e, T* H,
                              T* g) {
  const int64_t i = blockIdx.x * static_cast<int64_t>(blockDim.x) + threadIdx.x;
  if (i < N)
    kin::ik_terms_element(q + i * n, terms, screws, tree, F, n, frame, Tt + 16 * i, w_pos, w_rot,
                          work + i * (16 * (frame + 1) + 6 * n), e + 6 * i, H + i * n * n, g + i * n);
}

constexpr int kThreads = 128;
inline int64_t blocks(int64_t N) { return (N + kThreads - 1) / kThreads; }

at::Tensor device_tree(at::IntArrayRef tree, const at::Tensor& like) {
  return at::tensor(tree, at::kLong).to(like.device());
}

at::Tensor fk(const at::Tensor& q, const at::Tensor& terms, const at::Tensor& screws, at::IntArrayRef tree) {
  const ChainCall c = check_fk("fk", q, terms, screws, tree);
  c10::cuda::CUDAGuard guard(q.device());
  auto shape = c.batch;
  shape.append({c.F, 4, 4});
  at::Tensor out = at::empty(shape, q.options());
  if (c.N == 0) return out;
  const at::Tensor qc = q.contiguous(), tc = terms.contiguous(), t = device_tree(tree, q);
  AT_DISPATCH_FLOATING_TYPES(q.scalar_type(), "torchlie_fk_cuda", [&] {
    fk_loop<scalar_t><<<blocks(c.N), kThreads, 0, c10::cuda::getCurrentCUDAStream()>>>(
        c.N, c.n, c.F, qc.const_data_ptr<scalar_t>(), tc.const_data_ptr<scalar_t>(), t.const_data_ptr<int64_t>(),
        out.data_ptr<scalar_t>());
    C10_CUDA_KERNEL_LAUNCH_CHECK();
  });
  return out;
}

at::Tensor fk_backward(const at::Tensor& grad, const at::Tensor& T, const at::Tensor& screws, at::IntArrayRef tree) {
  const ChainCall c = check_fk_backward(grad, T, screws, tree);
  c10::cuda::CUDAGuard guard(T.device());
  auto shape = c.batch;
  shape.push_back(c.n);
  at::Tensor out = at::empty(shape, T.options());
  if (c.N == 0) return out;
  const at::Tensor gc = grad.contiguous(), Tc = T.contiguous(), sc = screws.contiguous(), t = device_tree(tree, T);
  at::Tensor work = at::empty({c.N, 6 * c.F}, T.options());
  AT_DISPATCH_FLOATING_TYPES(T.scalar_type(), "torchlie_fk_backward_cuda", [&] {
    fk_backward_loop<scalar_t><<<blocks(c.N), kThreads, 0, c10::cuda::getCurrentCUDAStream()>>>(
        c.N, c.n, c.F, gc.const_data_ptr<scalar_t>(), Tc.const_data_ptr<scalar_t>(), sc.const_data_ptr<scalar_t>(),
        t.const_data_ptr<int64_t>(), work.data_ptr<scalar_t>(), out.data_ptr<scalar_t>());
    C10_CUDA_KERNEL_LAUNCH_CHECK();
  });
  return out;
}

at::Tensor fk_jacobian(const at::Tensor& q, const at::Tensor& terms, const at::Tensor& screws, at::IntArrayRef tree,
                       int64_t frame, int64_t kind) {
  const ChainCall c = check_fk("fk_jacobian", q, terms, screws, tree);
  check_jacobian_args(c, frame, kind);
  c10::cuda::CUDAGuard guard(q.device());
  auto shape = c.batch;
  shape.append({6, c.n});
  at::Tensor out = at::empty(shape, q.options());
  if (c.N == 0) return out;
  const at::Tensor qc = q.contiguous(), tc = terms.contiguous(), sc = screws.contiguous(), t = device_tree(tree, q);
  at::Tensor work = at::empty({c.N, 16 * (frame + 1)}, q.options());
  AT_DISPATCH_FLOATING_TYPES(q.scalar_type(), "torchlie_fk_jacobian_cuda", [&] {
    fk_jacobian_loop<scalar_t><<<blocks(c.N), kThreads, 0, c10::cuda::getCurrentCUDAStream()>>>(
        c.N, c.n, c.F, qc.const_data_ptr<scalar_t>(), tc.const_data_ptr<scalar_t>(), sc.const_data_ptr<scalar_t>(),
        t.const_data_ptr<int64_t>(), frame, kind, work.data_ptr<scalar_t>(), out.data_ptr<scalar_t>());
    C10_CUDA_KERNEL_LAUNCH_CHECK();
  });
  return out;
}

std::tuple<at::Tensor, at::Tensor, at::Tensor> ik_terms(const at::Tensor& q, const at::Tensor& terms,
                                                        const at::Tensor& screws, at::IntArrayRef tree,
                                                        const at::Tensor& T_target, int64_t frame, double w_pos,
                                                        double w_rot) {
  c10::cuda::CUDAGuard guard(q.device());
  IkTermsCall call = ik_terms_outputs(q, terms, screws, tree, T_target, frame);
  const ChainCall& c = call.c;  // (references, not structured bindings: C++17 lambdas cannot capture those)
  at::Tensor &e = call.e, &H = call.H, &g = call.g;
  if (c.N == 0) return {e, H, g};
  const at::Tensor qc = q.contiguous(), tc = terms.contiguous(), sc = screws.contiguous(), Tt = T_target.contiguous();
  const at::Tensor t = device_tree(tree, q);
  at::Tensor work = at::empty({c.N, 16 * (frame + 1) + 6 * c.n}, q.options());
  AT_DISPATCH_FLOATING_TYPES(q.scalar_type(), "torchlie_ik_terms_cuda", [&] {
    ik_terms_loop<scalar_t><<<blocks(c.N), kThreads, 0, c10::cuda::getCurrentCUDAStream()>>>(
        c.N, c.n, c.F, qc.const_data_ptr<scalar_t>(), tc.const_data_ptr<scalar_t>(), sc.const_data_ptr<scalar_t>(),
        t.const_data_ptr<int64_t>(), frame, Tt.const_data_ptr<scalar_t>(), static_cast<scalar_t>(w_pos),
        static_cast<scalar_t>(w_rot), work.data_ptr<scalar_t>(), e.data_ptr<scalar_t>(), H.data_ptr<scalar_t>(),
        g.data_ptr<scalar_t>());
    C10_CUDA_KERNEL_LAUNCH_CHECK();
  });
  return {e, H, g};
}

}  // namespace kinematics_cuda

}  // namespace

TORCH_LIBRARY_IMPL(torchlie, CUDA, m) {
  TORCHLIE_IMPL_ALL(m, cuda_kernel)
  m.impl("fk", &kinematics_cuda::fk);
  m.impl("fk_backward", &kinematics_cuda::fk_backward);
  m.impl("fk_jacobian", &kinematics_cuda::fk_jacobian);
  m.impl("ik_terms", &kinematics_cuda::ik_terms);
}

}  // namespace torchlie
