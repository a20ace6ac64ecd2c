// Device-agnostic part of every torchlie op: input checks, dtype handling, (N, K) views and the output.
#pragma once

#include <ATen/ATen.h>
#include <ATen/EmptyTensor.h>

#include "constants.h"

#include <c10/util/SmallVector.h>

#include <array>
#include <cmath>
#include <initializer_list>
#include <tuple>
#include <type_traits>
#include <utility>

namespace torchlie {

// One input seen as an (N, K) matrix: element k of batch element i is ptr[i * s0 + k * s1].
struct Arg {
  const void* ptr;
  int64_t s0, s1;
};

// An uninitialised contiguous tensor of `shape` and `dtype` on like's device. On the CPU straight from the
// allocator, as aten's own CPU kernels make their outputs: at::empty dispatches once more, a tenth of the call of an op
// at batch 1.
inline at::Tensor new_tensor(at::IntArrayRef shape, const at::Tensor& like, at::ScalarType dtype) {
  if (like.is_cpu()) return at::detail::empty_cpu(shape, dtype, /*pin_memory=*/false, std::nullopt);
  return at::empty(shape, like.options().dtype(dtype));
}

// Loops Op::apply over N batch elements of dtype float or double; out is (N, Op::kout) contiguous, or for an op
// with two or three outputs (Op::kfirst and Op::ksecond: Outputs below) an array of their data pointers, each output
// (N, its entries) contiguous (output_ptrs).
using Kernel = void (*)(int64_t n, const Arg* args, void* out, at::ScalarType dtype);

// The entries per element of each of an op's outputs, k1, k2 and k3 (0: no such output): all of Op::kout in one,
// or for an op with Op::kfirst and Op::ksecond (a loss's gradients and value, rotation.h:
// TORCHLIE_EOP_VALUE_AND_GRADS) kfirst, ksecond, then the rest. Op::apply writes the Op::kout entries of all of them
// one after the other.
template <typename Op, typename = void>
struct Outputs {
  static constexpr int k1 = Op::kout, k2 = 0, k3 = 0, count = 1;
};
template <typename Op>
struct Outputs<Op, std::void_t<decltype(Op::kfirst), decltype(Op::ksecond)>> {
  static constexpr int k1 = Op::kfirst, k2 = Op::ksecond, k3 = Op::kout - k1 - k2;
  static constexpr int count = 2 + (k3 > 0);
  static_assert(k1 > 0 && k2 > 0 && k3 >= 0, "an op's outputs have entries");
};

// A kernel's output pointers: out itself (and nulls), or those that out points to for an op with several outputs
template <typename Op, typename T>
inline std::array<T*, 3> output_ptrs(void* out) {
  if constexpr (Outputs<Op>::count == 1) {
    return {static_cast<T*>(out), nullptr, nullptr};
  } else {
    void* const* p = static_cast<void* const*>(out);
    return {static_cast<T*>(p[0]), static_cast<T*>(p[1]), Outputs<Op>::count == 3 ? static_cast<T*>(p[2]) : nullptr};
  }
}

enum class Kind { Exp, Log, ExpBackward, LogBackward, ExpJvp, LogJvp };

// Runs `kernel` on the inputs of the op `name` of a group with `dof` tangent entries and n×n matrices:
//   exp(x (..., dof)) -> (..., n, n)                 log(X (..., n, n)) -> (..., dof)
//   exp_backward(grad (..., n, n), x (..., dof)) -> (..., dof)
//   log_backward(grad (..., dof), X (..., n, n), xi (..., dof)) -> (..., n, n)
//   exp_jvp(x (..., dof), t (..., dof)) -> (..., n, n)
//   log_jvp(X (..., n, n), xi (..., dof), dX (..., n, n)) -> (..., dof)
// float16/bfloat16 inputs are computed in float32 and the result cast back.
at::Tensor launch(const char* name, int dof, int n, Kind kind, std::initializer_list<at::Tensor> inputs,
                  Kernel kernel);

// The same for any op: input j has trailing shape in[j] and the batch shape of input 0; the output has
// trailing shape out (the element ops of rotation.h, with their shapes from csrc/constants.h)
at::Tensor launch_shapes(const char* name, std::initializer_list<at::Tensor> inputs, const Trailing* in,
                         Trailing out, Kernel kernel);
// The same with one output per trailing shape in outs (one to three, an op with Op::kfirst and Op::ksecond:
// Outputs above); the outputs past outs.size() are undefined tensors
std::array<at::Tensor, 3> launch_outputs(const char* name, std::initializer_list<at::Tensor> inputs,
                                         const Trailing* in, std::initializer_list<Trailing> outs, Kernel kernel);

// A loss's mean (or sum) of its per-element values (the <op>_reduce ops): a small float or double batch on the CPU
// (at most kSummedHere elements) summed here by sum_losses, in double with compensation (aten::mean costs ~8 µs at
// batch 256, as much as the loss itself); larger batches and other devices and dtypes by aten. An empty batch's
// mean is NaN, its sum 0, as aten's.
constexpr int64_t kSummedHere = 4096;
at::Tensor reduce_losses(const at::Tensor& per, bool mean);
template <typename T>
double sum_losses(const T* per, int64_t N, bool mean);
// A loss's <op>_reduce (grads 0: `kernel` the element op, inputs X and Y with trailing shapes in), <op>_reduce_and_grad
// (grads 1) or <op>_reduce_and_grads (grads 2: `kernel` the op computing the gradients of the first `grads` inputs
// for the unit cotangent g and the element's value from g, X, Y, trailing shapes with_unit_in): {the mean or sum,
// the gradients}. A small float or double CPU batch passes g as a zero-stride value and keeps the per-element
// values in a buffer (no tensors but the outputs); the rest build g (unit_cotangent) and sum with reduce_losses.
std::array<at::Tensor, 3> reduce_loss(const char* name, const at::Tensor& X, const at::Tensor& Y, bool mean,
                                      int grads, const Trailing* in, const Trailing* with_unit_in, Trailing value,
                                      Kernel kernel);
// An op of one input and one value per element, its <op>_value_and_grad (`kernel` the op computing the gradient for
// the cotangent g and the element's value from g and X, trailing shapes with_unit_in): {the values, the gradient of
// each element's value}, for a cotangent of ones (unit_cotangent)
std::array<at::Tensor, 2> value_and_grad(const char* name, const at::Tensor& X, const Trailing* in,
                                         const Trailing* with_unit_in, Trailing value, Kernel kernel);
// A loss computed over its inputs' entries instead of their elements, where the loss allows it (csrc/cpu.cpp: the
// chordal loss of contiguous float32/float64 CPU inputs of one shape): {the mean or sum, the gradients of the first
// `grads` inputs (0 to 2) for the unit cotangent}, the same values as the element kernels and reduce_losses give
// but for the summation's rounding; false (out untouched) where the op (`name`, e.g. "so3_chordal") has no such
// kernel or the inputs do not qualify.
bool flat_loss(const char* name, const at::Tensor& X, const at::Tensor& Y, bool mean, int grads,
               std::array<at::Tensor, 3>& out);
// grad (batch..., 9 entries, contiguous) scaled in place on the CPU, element i's entries by g[i] (g (batch...), of
// grad's dtype, float or double; csrc/cpu.cpp): the backward of an op with one value per element whose forward computed
// each value's gradient (csrc/ops.cpp: scaled_per_element). False (grad untouched) where they do not qualify.
bool scale_per_element(at::Tensor& grad, const at::Tensor& g);
// The cotangent of each element's loss when the loss is the mean (mean) or the sum over X's batch: 1/N or 1, one
// 0-dim value in X's dtype expanded to X's batch shape (X's trailing shape: in)
at::Tensor unit_cotangent(const at::Tensor& X, Trailing in, bool mean);
// Its value for N elements of dtype: aten's g / N of the mean's backward, the count converted to the dtype, then
// divided (float32: in float)
double unit_cotangent_value(int64_t N, at::ScalarType dtype, bool mean);

// Neumaier's compensated sum in double, terms added in order; ±Inf and NaN as the plain sum has them
struct CompensatedSum {
  double s = 0.0, c = 0.0;
  void add(double x) {
    const double t = s + x;
    c += std::abs(s) >= std::abs(x) ? (s - t) + x : (x - t) + s;
    s = t;
  }
  double value() const { return std::isfinite(s) ? s + c : s; }
};

// The kinematics ops (csrc/kinematics.cpp): a call's chain of F frames and n joints, checked (shapes,
// dtypes, devices, and the tree: parents before children, joint indices and types in range), and the batch
// shape: fk and fk_jacobian of q (..., n); fk_backward of grad and T (..., F, 4, 4); the frame and kind of
// fk_jacobian.
struct ChainCall {
  int64_t N, n, F;
  c10::SmallVector<int64_t, 8> batch;
};
ChainCall check_fk(const char* name, const at::Tensor& q, const at::Tensor& terms, const at::Tensor& screws,
                   at::IntArrayRef tree);
ChainCall check_fk_backward(const at::Tensor& grad, const at::Tensor& T, const at::Tensor& screws, at::IntArrayRef tree);
void check_jacobian_args(const ChainCall& c, int64_t frame, int64_t kind);
// ik_terms: the checked call and its outputs e (..., 6), H (..., n, n), g (..., n)
struct IkTermsCall {
  ChainCall c;
  at::Tensor e, H, g;
};
IkTermsCall ik_terms_outputs(const at::Tensor& q, const at::Tensor& terms, const at::Tensor& screws,
                             at::IntArrayRef tree, const at::Tensor& T_target, int64_t frame);

// m.impl of the six ops of a group, for one device; KERNEL is the device's kernel template
#define TORCHLIE_IMPL_GROUP(grp, Grp, DOF, N, READ, m, KERNEL)                                               \
  m.impl(#grp "_exp", [](const at::Tensor& x) {                                                              \
    return launch(#grp "_exp", DOF, N, Kind::Exp, {x}, &KERNEL<Grp##Exp>);                                   \
  });                                                                                                        \
  m.impl(#grp "_log", [](const at::Tensor& X) {                                                              \
    return launch(#grp "_log", DOF, N, Kind::Log, {X}, &KERNEL<Grp##Log>);                                   \
  });                                                                                                        \
  m.impl(#grp "_exp_backward", [](const at::Tensor& g, const at::Tensor& x) {                                \
    return launch(#grp "_exp_backward", DOF, N, Kind::ExpBackward, {g, x}, &KERNEL<Grp##ExpBackward>);       \
  });                                                                                                        \
  m.impl(#grp "_log_backward", [](const at::Tensor& g, const at::Tensor& X, const at::Tensor& xi) {          \
    return launch(#grp "_log_backward", DOF, N, Kind::LogBackward, {g, X, xi}, &KERNEL<Grp##LogBackward>);   \
  });                                                                                                        \
  m.impl(#grp "_exp_jvp", [](const at::Tensor& x, const at::Tensor& t) {                                     \
    return launch(#grp "_exp_jvp", DOF, N, Kind::ExpJvp, {x, t}, &KERNEL<Grp##ExpJvp>);                      \
  });                                                                                                        \
  m.impl(#grp "_log_jvp", [](const at::Tensor& X, const at::Tensor& xi, const at::Tensor& dX) {             \
    return launch(#grp "_log_jvp", DOF, N, Kind::LogJvp, {X, xi, dX}, &KERNEL<Grp##LogJvp>);                 \
  });

// element i of an (N, K) input: a pointer into the tensor when contiguous, else gathered into buf
template <typename T, int K>
C10_HOST_DEVICE inline const T* element(const Arg& a, int64_t i, T* buf) {
  const T* p = static_cast<const T*>(a.ptr);
  if (a.s1 == 1 && a.s0 == K) return p + i * K;
  for (int k = 0; k < K; ++k) buf[k] = p[i * a.s0 + k * a.s1];
  return buf;
}

// Op::apply on element i's inputs, its entries stored in the op's outputs (Outputs above, pointers from output_ptrs):
// written in place for one output, else computed into y and split
template <typename Op, typename T>
C10_HOST_DEVICE inline void apply_element(const T* x0, const T* x1, const T* x2, int64_t i, T* out, T* out2, T* out3) {
  constexpr int K1 = Outputs<Op>::k1, K2 = Outputs<Op>::k2, K3 = Outputs<Op>::k3;
  if constexpr (K2 == 0) {
    Op::template apply<T>(x0, x1, x2, out + i * Op::kout);
  } else {
    T y[Op::kout];
    Op::template apply<T>(x0, x1, x2, y);
    for (int k = 0; k < K1; ++k) out[i * K1 + k] = y[k];
    for (int k = 0; k < K2; ++k) out2[i * K2 + k] = y[K1 + k];
    for (int k = 0; k < K3; ++k) out3[i * K3 + k] = y[K1 + K2 + k];
  }
}

// m.impl of an element op and its backward (csrc/rotation.h), with one or two inputs, for one device
#define TORCHLIE_IMPL_ELEMENT1(op, Name, m, KERNEL)                                                         \
  m.impl(#op, [](const at::Tensor& a) {                                                                  \
    return launch_shapes(#op, {a}, Name##Shapes::in, Name##Shapes::out, &KERNEL<Name##Op>);                    \
  });                                                                                                    \
  m.impl(#op "_backward", [](const at::Tensor& g, const at::Tensor& a) {                                 \
    return launch_shapes(#op "_backward", {g, a}, Name##Shapes::backward_in, Name##Shapes::backward_out,     \
                         &KERNEL<Name##BackwardOp>);                                                       \
  });
#define TORCHLIE_IMPL_ELEMENT2(op, Name, m, KERNEL)                                                         \
  m.impl(#op, [](const at::Tensor& a, const at::Tensor& b) {                                             \
    return launch_shapes(#op, {a, b}, Name##Shapes::in, Name##Shapes::out, &KERNEL<Name##Op>);                 \
  });                                                                                                    \
  m.impl(#op "_backward", [](const at::Tensor& g, const at::Tensor& a, const at::Tensor& b) {            \
    return launch_shapes(#op "_backward", {g, a, b}, Name##Shapes::backward_in, Name##Shapes::backward_out,  \
                         &KERNEL<Name##BackwardOp>);                                                       \
  });

// m.impl of an element op's forward-mode derivative (csrc/jet.h: JvpOp), one or two inputs and the tangents
#define TORCHLIE_IMPL_JVP1(op, Name, m, KERNEL)                                                             \
  m.impl(#op "_jvp", [](const at::Tensor& a, const at::Tensor& t) {                                      \
    return launch_shapes(#op "_jvp", {a, t}, Name##Shapes::jvp_in, Name##Shapes::out, &KERNEL<JvpOp<Name##Op>>); \
  });
#define TORCHLIE_IMPL_JVP2(op, Name, m, KERNEL)                                                             \
  m.impl(#op "_jvp", [](const at::Tensor& a, const at::Tensor& b, const at::Tensor& t) {                 \
    return launch_shapes(#op "_jvp", {a, b, t}, Name##Shapes::jvp_in, Name##Shapes::out,                   \
                         &KERNEL<JvpOp<Name##Op>>);                                                        \
  });

// m.impl of a loss's reduction (the element op, then its mean or sum), of the gradient of its first input, and of
// the reduction fused with the gradients (launch.cpp: reduce_loss; flat_loss where the loss has a kernel over entries)
#define TORCHLIE_IMPL_LOSS(op, Name, m, KERNEL)                                                           \
  m.impl(#op "_reduce", [](const at::Tensor& a, const at::Tensor& b, bool mean) {                        \
    std::array<at::Tensor, 3> out;                                                                       \
    if (flat_loss(#op, a, b, mean, 0, out)) return out[0];                                               \
    return reduce_loss(#op "_reduce", a, b, mean, 0, Name##Shapes::in, Name##Shapes::backward_in,        \
                       Name##Shapes::out, &KERNEL<Name##Op>)[0];                                         \
  });                                                                                                    \
  m.impl(#op "_backward_first", [](const at::Tensor& g, const at::Tensor& a, const at::Tensor& b) {      \
    return launch_shapes(#op "_backward_first", {g, a, b}, Name##Shapes::backward_in, Name##Shapes::in[0], \
                         &KERNEL<Name##BackwardFirstOp>);                                                \
  });                                                                                                    \
  m.impl(#op "_reduce_and_grad", [](const at::Tensor& a, const at::Tensor& b, bool mean) {               \
    std::array<at::Tensor, 3> out;                                                                       \
    if (!flat_loss(#op, a, b, mean, 1, out))                                                             \
      out = reduce_loss(#op "_reduce_and_grad", a, b, mean, 1, Name##Shapes::in, Name##Shapes::backward_in, \
                        Name##Shapes::out, &KERNEL<Name##ValueAndFirstOp>);                              \
    return std::make_tuple(out[0], out[1]);                                                              \
  });                                                                                                    \
  m.impl(#op "_reduce_and_grads", [](const at::Tensor& a, const at::Tensor& b, bool mean) {              \
    std::array<at::Tensor, 3> out;                                                                       \
    if (!flat_loss(#op, a, b, mean, 2, out))                                                             \
      out = reduce_loss(#op "_reduce_and_grads", a, b, mean, 2, Name##Shapes::in, Name##Shapes::backward_in, \
                        Name##Shapes::out, &KERNEL<Name##ValueAndGradsOp>);                              \
    return std::make_tuple(out[0], out[1], out[2]);                                                      \
  });

// m.impl of the values fused with their gradient, of an op of one input and one value per element
#define TORCHLIE_IMPL_VALUE(op, Name, m, KERNEL)                                                           \
  m.impl(#op "_value_and_grad", [](const at::Tensor& a) {                                                \
    const auto out = value_and_grad(#op "_value_and_grad", a, Name##Shapes::in, Name##Shapes::backward_in, \
                                    Name##Shapes::out, &KERNEL<Name##ValueAndGradOp>);                   \
    return std::make_tuple(out[0], out[1]);                                                              \
  });

// the ops of every group (csrc/constants.h: TORCHLIE_GROUPS) and every element op, for one device
#define TORCHLIE_IMPL_ALL(m, KERNEL)                     \
  TORCHLIE_GROUPS(TORCHLIE_IMPL_GROUP, m, KERNEL)        \
  TORCHLIE_ELEMENT_OPS1(TORCHLIE_IMPL_ELEMENT1, m, KERNEL) \
  TORCHLIE_ELEMENT_OPS2(TORCHLIE_IMPL_ELEMENT2, m, KERNEL) \
  TORCHLIE_LOSS_OPS(TORCHLIE_IMPL_LOSS, m, KERNEL)        \
  TORCHLIE_VALUE_OPS(TORCHLIE_IMPL_VALUE, m, KERNEL)      \
  TORCHLIE_JVP_OPS1(TORCHLIE_IMPL_JVP1, m, KERNEL)        \
  TORCHLIE_JVP_OPS2(TORCHLIE_IMPL_JVP2, m, KERNEL)

}  // namespace torchlie
