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
// Fake (meta) kernels are registered from Python with register_fake. The element ops (csrc/rotation.h)
// follow the same pattern: <op>, <op>_backward and <op>_backward_vjp.
#include <ATen/Dispatch.h>
#include <ATen/TensorSubclassLikeUtils.h>
#include <torch/autograd.h>
#include <torch/csrc/autograd/graph_task.h>
#include <torch/library.h>

#include "constants.h"
#include "launch.h"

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
inline bool records(const at::Tensor& t) { return t.requires_grad(); }
inline bool records(bool) { return false; }
// an argument's type in an op's signature: tensors by const reference, flags by value
template <typename A>
struct Param {
  using type = const A&;
};
template <>
struct Param<bool> {
  using type = bool;
};

// The op `name` (returning Result) below autograd where no argument records a gradient, else with_grad(). The op's
// handle is a static of each instantiation: every caller passes a with_grad of its own type, one per op.
template <typename Result, typename WithGrad, typename... Args>
Result unless_recorded(const char* name, const WithGrad& with_grad, const Args&... args) {
  if (!(at::GradMode::is_enabled() && (records(args) || ...))) {
    static auto op = find(name).template typed<Result(typename Param<Args>::type...)>();
    at::AutoDispatchBelowADInplaceOrView guard;
    return op.call(args...);
  }
  return with_grad();
}

template <typename Fn, typename... Args>
at::Tensor autograd_kernel(const char* name, const Args&... args) {
  return unless_recorded<at::Tensor>(name, [&] { return Fn::apply(args...); }, args...);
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

// The element ops (csrc/rotation.h; torchlie/_elementwise.py), with one or two inputs: the same pattern.
// The backward op of a two-input op returns both gradients stacked before the trailing dims when the inputs
// have one trailing shape, else flattened and concatenated along the last dim; split here.
template <typename Names>
variable_list split_gradients(const at::Tensor& g) {
  using S = typename Names::Shapes;
  if constexpr (S::backward_out.rank == S::in[0].rank + 1) {
    const int64_t dim = g.dim() - Names::rank - 1;
    return {g.select(dim, 0), g.select(dim, 1)};
  } else {
    variable_list out;
    int64_t start = 0;
    for (int j = 0; j < 2; ++j) {
      const Trailing& t = S::in[j];
      int64_t k = 1;
      c10::SmallVector<c10::SymInt, 8> shape(g.sym_sizes().begin(), g.sym_sizes().end() - 1);
      for (int r = 0; r < t.rank; ++r) {
        k *= t.d[r];
        shape.push_back(t.d[r]);
      }
      out.push_back(g.narrow(-1, start, k).reshape_symint(shape));
      start += k;
    }
    return out;
  }
}

template <typename Names, typename... Args>
struct ElementFunction : public torch::autograd::Function<ElementFunction<Names, Args...>> {
  static at::Tensor forward(AutogradContext* ctx, const Args&... args) {
    static auto op = find(Names::forward).template typed<at::Tensor(const Args&...)>();
    at::AutoDispatchBelowADInplaceOrView guard;
    ctx->save_for_backward({args...});
    return op.call(args...);
  }
  static variable_list backward(AutogradContext* ctx, variable_list grads) {
    static auto op = find(Names::backward).template typed<at::Tensor(const at::Tensor&, const Args&...)>();
    const auto saved = ctx->get_saved_variables();
    if constexpr (sizeof...(Args) == 1) {
      return {op.call(grads[0], saved[0])};
    } else {
      return split_gradients<Names>(op.call(grads[0], saved[0], saved[1]));
    }
  }
};

template <typename Names, typename... Args>
struct ElementBackwardFunction : public torch::autograd::Function<ElementBackwardFunction<Names, Args...>> {
  static at::Tensor forward(AutogradContext* ctx, const at::Tensor& grad, const Args&... args) {
    static auto op = find(Names::backward).template typed<at::Tensor(const at::Tensor&, const Args&...)>();
    at::AutoDispatchBelowADInplaceOrView guard;
    ctx->save_for_backward({grad, args...});
    return op.call(grad, args...);
  }
  static variable_list backward(AutogradContext* ctx, variable_list grads) {
    const auto saved = ctx->get_saved_variables();
    if constexpr (sizeof...(Args) == 1) {
      static auto op = find(Names::backward_vjp)
                           .template typed<std::tuple<at::Tensor, at::Tensor>(const at::Tensor&, const at::Tensor&,
                                                                               const at::Tensor&)>();
      auto out = op.call(grads[0], saved[0], saved[1]);
      return {std::get<0>(out), std::get<1>(out)};
    } else {
      static auto op = find(Names::backward_vjp)
                           .template typed<std::tuple<at::Tensor, at::Tensor, at::Tensor>(
                               const at::Tensor&, const at::Tensor&, const at::Tensor&, const at::Tensor&)>();
      auto out = op.call(grads[0], saved[0], saved[1], saved[2]);
      return {std::get<0>(out), std::get<1>(out), std::get<2>(out)};
    }
  }
};

// g / count, a mean's gradient: a plain CPU float or double scalar with a known count divided here (aten::div
// costs ~4 µs at batch 256, more than the loss's backward kernel), the same division as aten's; anything else
// (other devices, symbolic sizes, fake or wrapped tensors, a g that is itself differentiated) by aten::div
inline at::Tensor divided(const at::Tensor& g, const c10::SymInt& count) {
  const auto n = count.maybe_as_int();
  const auto dtype = g.scalar_type();
  if (n && g.dim() == 0 && g.is_cpu() && !g.requires_grad() && !at::isTensorSubclassLike(g) &&
      (dtype == at::kFloat || dtype == at::kDouble)) {
    at::Tensor out = new_tensor({}, g, dtype);
    AT_DISPATCH_FLOATING_TYPES(dtype, "divided", [&] {
      *out.data_ptr<scalar_t>() = *g.const_data_ptr<scalar_t>() / static_cast<scalar_t>(*n);
    });
    return out;
  }
  return g.div(c10::Scalar(count));
}

// The cotangent of each element's loss from the reduction's g: g / N (mean) or g, expanded to the batch (symbolic
// sizes: under torch.compile(dynamic=True) plain sizes() would specialise it; an empty batch divides by 0 a
// gradient expanded to nothing)
inline at::Tensor per_element(const at::Tensor& g, c10::SymIntArrayRef batch, bool mean) {
  if (!mean) return g.expand_symint(batch);
  c10::SymInt count = 1;
  for (const auto& b : batch) count = count * b;
  return divided(g, count).expand_symint(batch);
}

// Whether the forward's gradient `grad` (saved, computed for a unit cotangent) may be handed over or scaled in place
// by the incoming gradient g: both plain CPU float or double tensors of one dtype, g not differentiated, and the graph
// freed after this backward (so nothing else sees the saved tensor again)
inline bool reusable(const at::Tensor& grad, const at::Tensor& g) {
  const auto dtype = g.scalar_type();
  return g.is_cpu() && grad.is_cpu() && !g.requires_grad() && !at::isTensorSubclassLike(g) &&
         !at::isTensorSubclassLike(grad) && dtype == grad.scalar_type() &&
         (dtype == at::kFloat || dtype == at::kDouble) && !torch::autograd::get_current_graph_task_keep_graph();
}

// The forward's gradient for a unit cotangent times the incoming scalar g: the saved tensor itself when g is a plain
// CPU 1, scaled in place when g is another plain CPU scalar (both where reusable), else a new product
inline at::Tensor scaled(at::Tensor grad, const at::Tensor& g) {
  if (g.dim() != 0 || !reusable(grad, g)) return grad.mul(g);
  const double v = g.scalar_type() == at::kFloat ? *g.const_data_ptr<float>() : *g.const_data_ptr<double>();
  if (v == 1.0) return grad;
  return grad.mul_(g);
}

// The same for the gradients (batch..., trailing) of an op with one value per element, and g (batch...): g one
// value for every element (zero strides: a sum's cotangent, expanded) as in scaled; else, where reusable, each
// element's entries scaled in place by its g (scale_per_element on the CPU: aten's broadcasting mul takes ~3× as
// long for 9 entries), else a new product
inline at::Tensor scaled_per_element(at::Tensor grad, const at::Tensor& g) {
  if (!at::isTensorSubclassLike(g) && g.numel() > 0) {  // (a vmapped or traced g: strides not its own)
    bool one = true;  // every element the same entry: zero strides but along dims of size 1
    for (int64_t d = 0; d < g.dim(); ++d) one = one && (g.stride(d) == 0 || g.size(d) == 1);
    if (one) return scaled(std::move(grad), g.as_strided({}, {}));
  }
  if (reusable(grad, g) && scale_per_element(grad, g)) return grad;
  // (symbolic sizes: under torch.compile(dynamic=True) plain sizes() would specialise the graph)
  c10::SmallVector<c10::SymInt, 8> shape(g.sym_sizes().begin(), g.sym_sizes().end());
  shape.append(grad.dim() - g.dim(), 1);
  return grad.mul(g.reshape_symint(shape));
}

// A loss's <op>_reduce(X, Y, mean): the mean or sum over the batch, one graph node. Its forward also computes
// the gradients of the inputs that require grad, in the same pass over the inputs (<op>_reduce_and_grad for one: X's,
// else Y's, the loss being symmetric; <op>_reduce_and_grads for both), so that its backward only scales them by the
// incoming scalar. Every gradient taken with create_graph (the higher orders) comes from the element backward ops
// on the expanded (and, for the mean, scaled) gradient. Under tracing (torch.compile) with both inputs requiring
// grad the forward computes the loss alone: AOTAutograd's backward computes every input's gradient, which the
// stacked backward op does in one pass.
template <typename Names>
struct ReduceFunction : public torch::autograd::Function<ReduceFunction<Names>> {
  static at::Tensor forward(AutogradContext* ctx, const at::Tensor& X, const at::Tensor& Y, bool mean) {
    static auto op = find(Names::reduce).template typed<at::Tensor(const at::Tensor&, const at::Tensor&, bool)>();
    static auto op_fused = find(Names::reduce_and_grad)
                               .template typed<std::tuple<at::Tensor, at::Tensor>(const at::Tensor&, const at::Tensor&, bool)>();
    static auto op_both = find(Names::reduce_and_grads)
                              .template typed<std::tuple<at::Tensor, at::Tensor, at::Tensor>(const at::Tensor&,
                                                                                             const at::Tensor&, bool)>();
    // the gradients the forward computes: -1 none, 0 X's, 1 Y's, 2 both (at least one input requires grad: the
    // autograd kernel's test)
    const bool traced = at::isTensorSubclassLike(X) || at::isTensorSubclassLike(Y);
    const bool both = X.requires_grad() && Y.requires_grad();
    const int held = both ? (traced ? -1 : 2) : X.requires_grad() ? 0 : 1;
    at::AutoDispatchBelowADInplaceOrView guard;
    ctx->saved_data["mean"] = mean;
    ctx->saved_data["held"] = held;
    if (held < 0) {
      ctx->save_for_backward({X, Y});
      return op.call(X, Y, mean);
    }
    if (held == 2) {
      auto [value, gX, gY] = op_both.call(X, Y, mean);
      ctx->save_for_backward({X, Y, gX, gY});
      return value;
    }
    auto [value, grad] = held == 1 ? op_fused.call(Y, X, mean) : op_fused.call(X, Y, mean);
    ctx->save_for_backward({X, Y, grad});
    return value;
  }
  static variable_list backward(AutogradContext* ctx, variable_list grads) {
    static auto op = find(Names::backward)
                         .template typed<at::Tensor(const at::Tensor&, const at::Tensor&, const at::Tensor&)>();
    static auto op_first = find(Names::backward_first)
                               .template typed<at::Tensor(const at::Tensor&, const at::Tensor&, const at::Tensor&)>();
    auto saved = ctx->get_saved_variables();
    const at::Tensor& X = saved[0];
    const at::Tensor& Y = saved[1];
    const bool need[2] = {ctx->needs_input_grad(0), ctx->needs_input_grad(1)};
    variable_list out(3);
    // with create_graph, every gradient through the differentiable ops
    const int held = at::GradMode::is_enabled() ? -1 : static_cast<int>(ctx->saved_data["held"].toInt());
    if (held == 2) {
      for (int k = 0; k < 2; ++k)
        if (need[k]) out[k] = scaled(std::move(saved[2 + k]), grads[0]);
      return out;
    }
    if (held >= 0 && need[held]) out[held] = scaled(std::move(saved[2]), grads[0]);
    // the gradients still to compute: both in one op, or one alone (the loss is symmetric, so one op serves either)
    const bool want[2] = {need[0] && held != 0, need[1] && held != 1};
    if (!want[0] && !want[1]) return out;
    const at::Tensor G = per_element(grads[0], X.sym_sizes().slice(0, X.dim() - Names::rank),
                                     ctx->saved_data["mean"].toBool());
    if (want[0] && want[1]) {
      const at::Tensor both = op.call(G, X, Y);
      const int64_t dim = both.dim() - Names::rank - 1;
      out[0] = both.select(dim, 0);
      out[1] = both.select(dim, 1);
    } else {
      out[want[0] ? 0 : 1] = want[0] ? op_first.call(G, X, Y) : op_first.call(G, Y, X);
    }
    return out;
  }

};

// A loss's <op>_reduce_and_grad(X, Y, mean) called directly (the reduction's forward calls it below autograd):
// where a gradient is needed, the two ops it fuses, each with its own derivatives: the reduction, and
// <op>_backward_first of the unit cotangent (1/N or 1, csrc/launch.cpp's unit_cotangent, differentiable)
template <typename Names>
std::tuple<at::Tensor, at::Tensor> reduce_and_grad_kernel(const at::Tensor& X, const at::Tensor& Y, bool mean) {
  return unless_recorded<std::tuple<at::Tensor, at::Tensor>>(Names::reduce_and_grad, [&] {
    static auto reduce = find(Names::reduce).template typed<at::Tensor(const at::Tensor&, const at::Tensor&, bool)>();
    static auto first = find(Names::backward_first)
                            .template typed<at::Tensor(const at::Tensor&, const at::Tensor&, const at::Tensor&)>();
    const at::Tensor unit = per_element(at::ones({}, X.options()), X.sym_sizes().slice(0, X.dim() - Names::rank), mean);
    return std::make_tuple(reduce.call(X, Y, mean), first.call(unit, X, Y));
  }, X, Y, mean);
}

// A loss's <op>_reduce_and_grads(X, Y, mean) called directly, the same: the reduction and the two halves of the
// stacked backward op of the unit cotangent
template <typename Names>
std::tuple<at::Tensor, at::Tensor, at::Tensor> reduce_and_grads_kernel(const at::Tensor& X, const at::Tensor& Y,
                                                                       bool mean) {
  return unless_recorded<std::tuple<at::Tensor, at::Tensor, at::Tensor>>(Names::reduce_and_grads, [&] {
    static auto reduce = find(Names::reduce).template typed<at::Tensor(const at::Tensor&, const at::Tensor&, bool)>();
    static auto backward = find(Names::backward)
                               .template typed<at::Tensor(const at::Tensor&, const at::Tensor&, const at::Tensor&)>();
    const at::Tensor unit = per_element(at::ones({}, X.options()), X.sym_sizes().slice(0, X.dim() - Names::rank), mean);
    const at::Tensor both = backward.call(unit, X, Y);
    const int64_t dim = both.dim() - Names::rank - 1;
    return std::make_tuple(reduce.call(X, Y, mean), both.select(dim, 0), both.select(dim, 1));
  }, X, Y, mean);
}

// An op of one input and one value per element (csrc/constants.h: TORCHLIE_VALUE_OPS): where X requires grad, the
// forward computes the values and their gradient in one pass (<op>_value_and_grad) and the backward only scales that
// gradient by the incoming one (scaled_per_element; traced by torch.compile, a multiply that inductor generates).
// With create_graph, the backward op (its derivatives of every order).
template <typename Names>
struct ValueFunction : public torch::autograd::Function<ValueFunction<Names>> {
  static at::Tensor forward(AutogradContext* ctx, const at::Tensor& X) {
    static auto fused = find(Names::value_and_grad)
                            .template typed<std::tuple<at::Tensor, at::Tensor>(const at::Tensor&)>();
    at::AutoDispatchBelowADInplaceOrView guard;
    auto [value, grad] = fused.call(X);
    ctx->save_for_backward({X, grad});
    return value;
  }
  static variable_list backward(AutogradContext* ctx, variable_list grads) {
    static auto op = find(Names::backward).template typed<at::Tensor(const at::Tensor&, const at::Tensor&)>();
    auto saved = ctx->get_saved_variables();
    if (at::GradMode::is_enabled()) return {op.call(grads[0], saved[0])};
    return {scaled_per_element(std::move(saved[1]), grads[0])};
  }
};

// A scalar op's <op>_value_and_grad(X) called directly: where a gradient is needed, the two ops it fuses, each with
// its own derivatives: the op, and its backward for a cotangent of ones
template <typename Names>
std::tuple<at::Tensor, at::Tensor> value_and_grad_kernel(const at::Tensor& X) {
  return unless_recorded<std::tuple<at::Tensor, at::Tensor>>(Names::value_and_grad, [&] {
    static auto op = find(Names::forward).template typed<at::Tensor(const at::Tensor&)>();
    static auto backward = find(Names::backward).template typed<at::Tensor(const at::Tensor&, const at::Tensor&)>();
    const at::Tensor unit =
        per_element(at::ones({}, X.options()), X.sym_sizes().slice(0, X.dim() - Names::rank), false);
    return std::make_tuple(op.call(X), backward.call(unit, X));
  }, X);
}

// A loss's <op>_backward_first(grad, X, Y), the gradient of X alone; its derivative is that of the stacked
// backward op with a zero cotangent for Y's gradient (the _backward_vjp op)
template <typename Names>
struct BackwardFirstFunction : public torch::autograd::Function<BackwardFirstFunction<Names>> {
  static at::Tensor forward(AutogradContext* ctx, const at::Tensor& grad, const at::Tensor& X, const at::Tensor& Y) {
    static auto op = find(Names::backward_first)
                         .template typed<at::Tensor(const at::Tensor&, const at::Tensor&, const at::Tensor&)>();
    at::AutoDispatchBelowADInplaceOrView guard;
    ctx->save_for_backward({grad, X, Y});
    return op.call(grad, X, Y);
  }
  static variable_list backward(AutogradContext* ctx, variable_list grads) {
    static auto op = find(Names::backward_vjp)
                         .template typed<std::tuple<at::Tensor, at::Tensor, at::Tensor>(
                             const at::Tensor&, const at::Tensor&, const at::Tensor&, const at::Tensor&)>();
    const auto saved = ctx->get_saved_variables();
    const at::Tensor& go = grads[0];
    const at::Tensor both = at::stack({go, at::zeros_like(go)}, go.dim() - Names::rank);
    auto out = op.call(both, saved[0], saved[1], saved[2]);
    return {std::get<0>(out), std::get<1>(out), std::get<2>(out)};
  }
};

#define TORCHLIE_ELEMENT_NAMES(op, Name, ...)                                            \
  struct Name##Names {                                                                   \
    static constexpr const char* forward = "torchlie::" #op;                           \
    static constexpr const char* backward = "torchlie::" #op "_backward";              \
    static constexpr const char* backward_vjp = "torchlie::" #op "_backward_vjp";      \
    static constexpr const char* reduce = "torchlie::" #op "_reduce";                  \
    static constexpr const char* backward_first = "torchlie::" #op "_backward_first";  \
    static constexpr const char* reduce_and_grad = "torchlie::" #op "_reduce_and_grad"; \
    static constexpr const char* reduce_and_grads = "torchlie::" #op "_reduce_and_grads"; \
    static constexpr const char* value_and_grad = "torchlie::" #op "_value_and_grad";   \
    static constexpr int rank = Name##Shapes::in[0].rank;                                \
    static constexpr bool scalar = Name##Shapes::out.rank == 0;                          \
    using Shapes = Name##Shapes;                                                         \
  };
TORCHLIE_ELEMENT_OPS1(TORCHLIE_ELEMENT_NAMES, _)
TORCHLIE_ELEMENT_OPS2(TORCHLIE_ELEMENT_NAMES, _)

}  // namespace

// the schemas are generated from torchlie/_cpp.py SCHEMAS (csrc/constants.h)
#define TORCHLIE_DEF_GROUP(grp, Grp, DOF, N, READ, m)                    \
  m.def(#grp "_exp" TORCHLIE_SCHEMA_exp);                                 \
  m.def(#grp "_log" TORCHLIE_SCHEMA_log);                                 \
  m.def(#grp "_exp_backward" TORCHLIE_SCHEMA_exp_backward);               \
  m.def(#grp "_log_backward" TORCHLIE_SCHEMA_log_backward);               \
  m.def(#grp "_exp_backward_vjp" TORCHLIE_SCHEMA_exp_backward_vjp);       \
  m.def(#grp "_log_backward_vjp" TORCHLIE_SCHEMA_log_backward_vjp);       \
  m.def(#grp "_exp_jvp" TORCHLIE_SCHEMA_exp_jvp);                         \
  m.def(#grp "_log_jvp" TORCHLIE_SCHEMA_log_jvp);

#define TORCHLIE_DEF_ELEMENT(op, Name, m)                      \
  m.def(#op TORCHLIE_SCHEMA_##op);                            \
  m.def(#op "_backward" TORCHLIE_SCHEMA_##op##_backward);     \
  m.def(#op "_backward_vjp" TORCHLIE_SCHEMA_##op##_backward_vjp);

#define TORCHLIE_DEF_LOSS(op, Name, m)             \
  m.def(#op "_reduce" TORCHLIE_SCHEMA_##op##_reduce); \
  m.def(#op "_backward_first" TORCHLIE_SCHEMA_##op##_backward_first); \
  m.def(#op "_reduce_and_grad" TORCHLIE_SCHEMA_##op##_reduce_and_grad); \
  m.def(#op "_reduce_and_grads" TORCHLIE_SCHEMA_##op##_reduce_and_grads);
#define TORCHLIE_DEF_VALUE(op, Name, m) m.def(#op "_value_and_grad" TORCHLIE_SCHEMA_##op##_value_and_grad);
// an element op's forward-mode derivative: no C++ autograd kernel (its derivatives are the Python reference's,
// torchlie/_transforms.py)
#define TORCHLIE_DEF_JVP(op, Name, m) m.def(#op "_jvp" TORCHLIE_SCHEMA_##op##_jvp);

TORCH_LIBRARY(torchlie, m) {
  TORCHLIE_GROUPS(TORCHLIE_DEF_GROUP, m)
  TORCHLIE_ELEMENT_OPS1(TORCHLIE_DEF_ELEMENT, m)
  TORCHLIE_ELEMENT_OPS2(TORCHLIE_DEF_ELEMENT, m)
  TORCHLIE_LOSS_OPS(TORCHLIE_DEF_LOSS, m)
  TORCHLIE_VALUE_OPS(TORCHLIE_DEF_VALUE, m)
  TORCHLIE_JVP_OPS1(TORCHLIE_DEF_JVP, m)
  TORCHLIE_JVP_OPS2(TORCHLIE_DEF_JVP, m)
}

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

using T_ = at::Tensor;
#define TORCHLIE_AUTOGRAD_ELEMENT1(op, Name, m)                                                             \
  m.impl(#op, [](const T_& a) {                                                                           \
    using Fn = std::conditional_t<Name##Names::scalar, ValueFunction<Name##Names>, ElementFunction<Name##Names, T_>>; \
    return autograd_kernel<Fn>(Name##Names::forward, a);                                                  \
  });                                                                                                     \
  m.impl(#op "_backward", [](const T_& g, const T_& a) {                                                  \
    return autograd_kernel<ElementBackwardFunction<Name##Names, T_>>(Name##Names::backward, g, a);            \
  });
#define TORCHLIE_AUTOGRAD_ELEMENT2(op, Name, m)                                                             \
  m.impl(#op, [](const T_& a, const T_& b) {                                                              \
    return autograd_kernel<ElementFunction<Name##Names, T_, T_>>(Name##Names::forward, a, b);                 \
  });                                                                                                     \
  m.impl(#op "_backward", [](const T_& g, const T_& a, const T_& b) {                                     \
    return autograd_kernel<ElementBackwardFunction<Name##Names, T_, T_>>(Name##Names::backward, g, a, b);     \
  });

#define TORCHLIE_AUTOGRAD_LOSS(op, Name, m)                                                  \
  m.impl(#op "_reduce", [](const T_& a, const T_& b, bool mean) {                            \
    return unless_recorded<T_>(Name##Names::reduce, [&] { return ReduceFunction<Name##Names>::apply(a, b, mean); }, \
                               a, b, mean);                                                  \
  });                                                                                        \
  m.impl(#op "_backward_first", [](const T_& g, const T_& a, const T_& b) {                  \
    return autograd_kernel<BackwardFirstFunction<Name##Names>>(Name##Names::backward_first, g, a, b); \
  });                                                                                        \
  m.impl(#op "_reduce_and_grad", [](const T_& a, const T_& b, bool mean) {                   \
    return reduce_and_grad_kernel<Name##Names>(a, b, mean);                                  \
  });                                                                                        \
  m.impl(#op "_reduce_and_grads", [](const T_& a, const T_& b, bool mean) {                  \
    return reduce_and_grads_kernel<Name##Names>(a, b, mean);                                 \
  });

#define TORCHLIE_AUTOGRAD_VALUE(op, Name, m) \
  m.impl(#op "_value_and_grad", [](const T_& a) { return value_and_grad_kernel<Name##Names>(a); });

TORCH_LIBRARY_IMPL(torchlie, Autograd, m) {
  TORCHLIE_GROUPS(TORCHLIE_AUTOGRAD_GROUP, m)
  TORCHLIE_ELEMENT_OPS1(TORCHLIE_AUTOGRAD_ELEMENT1, m)
  TORCHLIE_ELEMENT_OPS2(TORCHLIE_AUTOGRAD_ELEMENT2, m)
  TORCHLIE_LOSS_OPS(TORCHLIE_AUTOGRAD_LOSS, m)
  TORCHLIE_VALUE_OPS(TORCHLIE_AUTOGRAD_VALUE, m)
}

}  // namespace torchlie
