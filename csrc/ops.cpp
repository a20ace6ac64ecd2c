// Op schemas (TORCH_LIBRARY) and the autograd kernels of the forward ops.
//
// Each group has four ops: <g>_exp, <g>_log and their backward passes <g>_exp_backward and
// <g>_log_backward, each its own op so that torch.compile captures it. The forward ops get a C++ autograd
// kernel (torch::autograd::Function) rather than torch.library.register_autograd from Python: at batch 1
// the Python autograd wrapper costs ~100 µs per forward+backward (benchmarks/lie_bench.py), more than the
// rest of the call. The backward ops have a C++ autograd kernel too (a Python one would be reached on
// every first-order backward, even with nothing to record); their own derivatives (double backward and
// higher) are the ops <g>_exp_backward_vjp and <g>_log_backward_vjp, implemented in Python from the
// Python backend's formulas (CompositeImplicitAutograd, so differentiable to any order; torchlie/_cpp.py).
// Fake (meta) kernels are registered from Python with register_fake.
#include <torch/autograd.h>
#include <torch/library.h>

#include "constants.h"

namespace torchlie {
namespace {

using torch::autograd::AutogradContext;
using torch::autograd::variable_list;

c10::OperatorHandle find(const char* name) { return c10::Dispatcher::singleton().findSchemaOrThrow(name, ""); }

template <typename Names>
struct ExpFunction : public torch::autograd::Function<ExpFunction<Names>> {
  static at::Tensor forward(AutogradContext* ctx, const at::Tensor& x) {
    static auto op = find(Names::exp).template typed<at::Tensor(const at::Tensor&)>();
    at::AutoDispatchBelowADInplaceOrView guard;
    ctx->save_for_backward({x});
    return op.call(x);
  }
  static variable_list backward(AutogradContext* ctx, variable_list grads) {
    static auto op = find(Names::exp_backward).template typed<at::Tensor(const at::Tensor&, const at::Tensor&)>();
    const auto saved = ctx->get_saved_variables();
    return {op.call(grads[0], saved[0])};
  }
};

template <typename Names>
struct LogFunction : public torch::autograd::Function<LogFunction<Names>> {
  static at::Tensor forward(AutogradContext* ctx, const at::Tensor& X) {
    static auto op = find(Names::log).template typed<at::Tensor(const at::Tensor&)>();
    at::AutoDispatchBelowADInplaceOrView guard;
    at::Tensor xi = op.call(X);
    ctx->save_for_backward({X, xi});
    return xi;
  }
  static variable_list backward(AutogradContext* ctx, variable_list grads) {
    static auto op = find(Names::log_backward)
                         .template typed<at::Tensor(const at::Tensor&, const at::Tensor&, const at::Tensor&)>();
    const auto saved = ctx->get_saved_variables();
    return {op.call(grads[0], saved[0], saved[1])};
  }
};

template <typename Names>
struct ExpBackwardFunction : public torch::autograd::Function<ExpBackwardFunction<Names>> {
  static at::Tensor forward(AutogradContext* ctx, const at::Tensor& grad, const at::Tensor& x) {
    static auto op = find(Names::exp_backward).template typed<at::Tensor(const at::Tensor&, const at::Tensor&)>();
    at::AutoDispatchBelowADInplaceOrView guard;
    ctx->save_for_backward({grad, x});
    return op.call(grad, x);
  }
  static variable_list backward(AutogradContext* ctx, variable_list grads) {
    static auto op = find(Names::exp_backward_vjp)
                         .template typed<std::tuple<at::Tensor, at::Tensor>(const at::Tensor&, const at::Tensor&,
                                                                             const at::Tensor&)>();
    const auto saved = ctx->get_saved_variables();
    auto out = op.call(grads[0], saved[0], saved[1]);
    return {std::get<0>(out), std::get<1>(out)};
  }
};

template <typename Names>
struct LogBackwardFunction : public torch::autograd::Function<LogBackwardFunction<Names>> {
  static at::Tensor forward(AutogradContext* ctx, const at::Tensor& grad, const at::Tensor& X, const at::Tensor& xi) {
    static auto op = find(Names::log_backward)
                         .template typed<at::Tensor(const at::Tensor&, const at::Tensor&, const at::Tensor&)>();
    at::AutoDispatchBelowADInplaceOrView guard;
    ctx->save_for_backward({grad, X, xi});
    return op.call(grad, X, xi);
  }
  static variable_list backward(AutogradContext* ctx, variable_list grads) {
    static auto op = find(Names::log_backward_vjp)
                         .template typed<std::tuple<at::Tensor, at::Tensor, at::Tensor>(
                             const at::Tensor&, const at::Tensor&, const at::Tensor&, const at::Tensor&)>();
    const auto saved = ctx->get_saved_variables();
    auto out = op.call(grads[0], saved[0], saved[1], saved[2]);
    return {std::get<0>(out), std::get<1>(out), std::get<2>(out)};
  }
};

// Without a gradient to record, the Function (a graph node, saved tensors) is skipped: at batch 1 it is
// a third of the call.
template <typename Fn, typename... Args>
at::Tensor autograd_kernel(const char* name, const Args&... args) {
  if (!(at::GradMode::is_enabled() && (args.requires_grad() || ...))) {
    static auto op = find(name).template typed<at::Tensor(const Args&...)>();
    at::AutoDispatchBelowADInplaceOrView guard;
    return op.call(args...);
  }
  return Fn::apply(args...);
}

#define TORCHLIE_NAMES(grp, Grp, DOF, N, READ, ...)                                       \
  struct Grp##Names {                                                                      \
    static constexpr const char* exp = "torchlie::" #grp "_exp";                           \
    static constexpr const char* log = "torchlie::" #grp "_log";                           \
    static constexpr const char* exp_backward = "torchlie::" #grp "_exp_backward";         \
    static constexpr const char* log_backward = "torchlie::" #grp "_log_backward";         \
    static constexpr const char* exp_backward_vjp = "torchlie::" #grp "_exp_backward_vjp"; \
    static constexpr const char* log_backward_vjp = "torchlie::" #grp "_log_backward_vjp"; \
  };
TORCHLIE_GROUPS(TORCHLIE_NAMES, _)

}  // namespace

// the schemas are generated from torchlie/_cpp.py SCHEMAS (csrc/constants.h)
#define TORCHLIE_DEF_GROUP(grp, Grp, DOF, N, READ, m)                    \
  m.def(#grp "_exp" TORCHLIE_SCHEMA_exp);                                 \
  m.def(#grp "_log" TORCHLIE_SCHEMA_log);                                 \
  m.def(#grp "_exp_backward" TORCHLIE_SCHEMA_exp_backward);               \
  m.def(#grp "_log_backward" TORCHLIE_SCHEMA_log_backward);               \
  m.def(#grp "_exp_backward_vjp" TORCHLIE_SCHEMA_exp_backward_vjp);       \
  m.def(#grp "_log_backward_vjp" TORCHLIE_SCHEMA_log_backward_vjp);

TORCH_LIBRARY(torchlie, m) { TORCHLIE_GROUPS(TORCHLIE_DEF_GROUP, m) }

#define TORCHLIE_AUTOGRAD_GROUP(grp, Grp, DOF, N, READ, m)                                                 \
  m.impl(#grp "_exp", [](const at::Tensor& x) {                                                           \
    return autograd_kernel<ExpFunction<Grp##Names>>(Grp##Names::exp, x);                                  \
  });                                                                                                     \
  m.impl(#grp "_log", [](const at::Tensor& X) {                                                           \
    return autograd_kernel<LogFunction<Grp##Names>>(Grp##Names::log, X);                                  \
  });                                                                                                     \
  m.impl(#grp "_exp_backward", [](const at::Tensor& g, const at::Tensor& x) {                             \
    return autograd_kernel<ExpBackwardFunction<Grp##Names>>(Grp##Names::exp_backward, g, x);              \
  });                                                                                                     \
  m.impl(#grp "_log_backward", [](const at::Tensor& g, const at::Tensor& X, const at::Tensor& xi) {       \
    return autograd_kernel<LogBackwardFunction<Grp##Names>>(Grp##Names::log_backward, g, X, xi);          \
  });

TORCH_LIBRARY_IMPL(torchlie, Autograd, m) { TORCHLIE_GROUPS(TORCHLIE_AUTOGRAD_GROUP, m) }

}  // namespace torchlie
