// Op schemas (TORCH_LIBRARY) and the autograd kernels of the forward ops.
//
// Each group has four ops: <g>_exp, <g>_log and their backward passes <g>_exp_backward and
// <g>_log_backward, each its own op so that torch.compile captures it. The forward ops get a C++ autograd
// kernel (torch::autograd::Function) rather than torch.library.register_autograd from Python: at batch 1
// the Python autograd wrapper costs ~100 µs per forward+backward (benchmarks/lie_bench.py), more than the
// rest of the call. The backward ops' own derivatives (double backward) are registered from Python with
// register_autograd, from the Python backend's formulas (torchlie/_cpp.py). Fake (meta) kernels are
// registered from Python with register_fake.
#include <torch/autograd.h>
#include <torch/library.h>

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

#define TORCHLIE_NAMES(Grp, grp)                                            \
  struct Grp##Names {                                                       \
    static constexpr const char* exp = "torchlie::" #grp "_exp";            \
    static constexpr const char* log = "torchlie::" #grp "_log";            \
    static constexpr const char* exp_backward = "torchlie::" #grp "_exp_backward"; \
    static constexpr const char* log_backward = "torchlie::" #grp "_log_backward"; \
  };
TORCHLIE_NAMES(SO2, so2)
TORCHLIE_NAMES(SO3, so3)
TORCHLIE_NAMES(SE2, se2)
TORCHLIE_NAMES(SE3, se3)

}  // namespace

#define TORCHLIE_DEF_GROUP(m, grp)                                                        \
  m.def(#grp "_exp(Tensor x) -> Tensor");                                                 \
  m.def(#grp "_log(Tensor X) -> Tensor");                                                 \
  m.def(#grp "_exp_backward(Tensor grad, Tensor x) -> Tensor");                           \
  m.def(#grp "_log_backward(Tensor grad, Tensor X, Tensor xi) -> Tensor");

TORCH_LIBRARY(torchlie, m) {
  TORCHLIE_DEF_GROUP(m, so2)
  TORCHLIE_DEF_GROUP(m, so3)
  TORCHLIE_DEF_GROUP(m, se2)
  TORCHLIE_DEF_GROUP(m, se3)
}

#define TORCHLIE_AUTOGRAD_GROUP(m, grp, Grp)                                                          \
  m.impl(#grp "_exp", [](const at::Tensor& x) { return ExpFunction<Grp##Names>::apply(x); });       \
  m.impl(#grp "_log", [](const at::Tensor& X) { return LogFunction<Grp##Names>::apply(X); });

TORCH_LIBRARY_IMPL(torchlie, Autograd, m) {
  TORCHLIE_AUTOGRAD_GROUP(m, so2, SO2)
  TORCHLIE_AUTOGRAD_GROUP(m, so3, SO3)
  TORCHLIE_AUTOGRAD_GROUP(m, se2, SE2)
  TORCHLIE_AUTOGRAD_GROUP(m, se3, SE3)
}

}  // namespace torchlie
