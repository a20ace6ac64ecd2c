// Device-agnostic part of every torchlie op: input checks, dtype handling, (N, K) views and the output.
#pragma once

#include <ATen/ATen.h>

#include "constants.h"

#include <c10/util/SmallVector.h>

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

// Loops Op::apply over N batch elements of dtype float or double; out is (N, Op::kout) contiguous, or for an op
// with two outputs (Op::kfirst, FirstOutput below) an array of the data pointers of the two, (N, kfirst) and
// (N, kout - kfirst) contiguous (output_ptrs).
using Kernel = void (*)(int64_t n, const Arg* args, void* out, at::ScalarType dtype);

// The entries per element of an op's first output: Op::kfirst where it has two (a loss's gradient and value,
// rotation.h: TORCHLIE_EOP_VALUE_AND_FIRST), else all of Op::kout
template <typename Op, typename = void>
struct FirstOutput {
  static constexpr int k = Op::kout;
};
template <typename Op>
struct FirstOutput<Op, std::void_t<decltype(Op::kfirst)>> {
  static constexpr int k = Op::kfirst;
};

// A kernel's output pointers: out itself (and null), or the two that out points to for an op with two outputs
template <typename Op, typename T>
inline std::pair<T*, T*> output_ptrs(void* out) {
  if constexpr (FirstOutput<Op>::k == Op::kout) {
    return {static_cast<T*>(out), nullptr};
  } else {
    void* const* two = static_cast<void* const*>(out);
    return {static_cast<T*>(two[0]), static_cast<T*>(two[1])};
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
// The same with two outputs of trailing shapes out1 and out2 (an op with Op::kfirst)
std::tuple<at::Tensor, at::Tensor> launch_shapes2(const char* name, std::initializer_list<at::Tensor> inputs,
                                                  const Trailing* in, Trailing out1, Trailing out2, Kernel kernel);

// A loss's mean (or sum) of its per-element values (the <op>_reduce ops): a small float or double batch on the CPU
// summed here, in double with compensation (aten::mean costs ~8 µs at batch 256, as much as the loss itself);
// larger batches and other devices and dtypes by aten. An empty batch's mean is NaN, its sum 0, as aten's.
at::Tensor reduce_losses(const at::Tensor& per, bool mean);
// The cotangent of each element's loss when the loss is the mean (mean) or the sum over X's batch: 1/N or 1, one
// 0-dim value in X's dtype expanded to X's batch shape (X's trailing shape: in)
at::Tensor unit_cotangent(const at::Tensor& X, Trailing in, bool mean);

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

// m.impl of a loss's reduction (the element op, then its mean or sum) and of the gradient of its first input
#define TORCHLIE_IMPL_LOSS(op, Name, m, KERNEL)                                                           \
  m.impl(#op "_reduce", [](const at::Tensor& a, const at::Tensor& b, bool mean) {                        \
    const at::Tensor per = launch_shapes(#op "_reduce", {a, b}, Name##Shapes::in, Name##Shapes::out,     \
                                         &KERNEL<Name##Op>);                                             \
    return reduce_losses(per, mean);                                                                     \
  });                                                                                                    \
  m.impl(#op "_backward_first", [](const at::Tensor& g, const at::Tensor& a, const at::Tensor& b) {      \
    return launch_shapes(#op "_backward_first", {g, a, b}, Name##Shapes::backward_in, Name##Shapes::in[0], \
                         &KERNEL<Name##BackwardFirstOp>);                                                \
  });                                                                                                    \
  m.impl(#op "_reduce_and_grad", [](const at::Tensor& a, const at::Tensor& b, bool mean) {               \
    const auto [grad, per] = launch_shapes2(#op "_reduce_and_grad", {unit_cotangent(a, Name##Shapes::in[0], mean), \
                                            a, b}, Name##Shapes::backward_in, Name##Shapes::in[0],         \
                                            Name##Shapes::out, &KERNEL<Name##ValueAndFirstOp>);            \
    return std::make_tuple(reduce_losses(per, mean), grad);                                              \
  });

// the ops of every group (csrc/constants.h: TORCHLIE_GROUPS) and every element op, for one device
#define TORCHLIE_IMPL_ALL(m, KERNEL)                     \
  TORCHLIE_GROUPS(TORCHLIE_IMPL_GROUP, m, KERNEL)        \
  TORCHLIE_ELEMENT_OPS1(TORCHLIE_IMPL_ELEMENT1, m, KERNEL) \
  TORCHLIE_ELEMENT_OPS2(TORCHLIE_IMPL_ELEMENT2, m, KERNEL) \
  TORCHLIE_LOSS_OPS(TORCHLIE_IMPL_LOSS, m, KERNEL)        \
  TORCHLIE_JVP_OPS1(TORCHLIE_IMPL_JVP1, m, KERNEL)        \
  TORCHLIE_JVP_OPS2(TORCHLIE_IMPL_JVP2, m, KERNEL)

}  // namespace torchlie
