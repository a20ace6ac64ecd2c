// The kinematics ops (csrc/kinematics.h; torchlie/kinematics.py): schemas, input checks, the CPU kernels
// and the autograd kernels.
//
//   fk(q (..., n), terms (3, F, 3, 4), screws (n, 6), tree) -> (..., F, 4, 4)    every frame's world transform
//   fk_backward(grad (..., F, 4, 4), T (..., F, 4, 4), screws, tree) -> (..., n)  the vector-Jacobian product
//   fk_backward_vjp(grad_out, grad, T, screws, tree) -> (grad_grad, grad_T)       its derivatives (Python)
//   fk_jacobian(q, terms, screws, tree, frame, kind) -> (..., 6, n)              a frame's geometric Jacobian
//   ik_terms(q, terms, screws, tree, T_target, frame, w_pos, w_rot) -> (e (..., 6), H (..., n, n), g (..., n))
//                                                          one IK target's error and normal-equation terms
//
// fk has a C++ autograd kernel whose backward is fk_backward, which has one too (its backward is
// fk_backward_vjp, implemented in Python from the Python formulas: CompositeImplicitAutograd, so every
// order). fk_jacobian and ik_terms are not differentiable here: torchlie/kinematics.py calls it only when no gradient
// is recorded. Fake kernels are registered from Python (torchlie/_cpp.py).
#include <ATen/Parallel.h>
#include <torch/autograd.h>
#include <torch/library.h>

#include <algorithm>
#include <atomic>
#include <vector>

#include "constants.h"
#include "kinematics.h"
#include "launch.h"

namespace torchlie {

static ChainCall check_chain(const char* name, const at::Tensor& x, int64_t trailing, const at::Tensor& screws,
                      at::IntArrayRef tree, const at::Tensor* terms) {
  TORCH_CHECK(tree.size() % 3 == 0 && !tree.empty(), "torchlie::", name,
              ": tree must hold [parent, joint, type] for each frame, got ", tree.size(), " ints");
  const int64_t F = static_cast<int64_t>(tree.size()) / 3;
  const auto dtype = x.scalar_type();
  TORCH_CHECK(dtype == at::kFloat || dtype == at::kDouble, "torchlie::", name,
              ": expected float32 or float64, got ", dtype);
  TORCH_CHECK(screws.dim() == 2 && screws.size(1) == 6 && screws.scalar_type() == dtype && screws.device() == x.device(),
              "torchlie::", name, ": screws must be (n_joints, 6) of the input's dtype and device, got ", screws.sizes(),
              " ", screws.scalar_type());
  const int64_t n = screws.size(0);
  if (terms != nullptr) {
    TORCH_CHECK(terms->dim() == 4 && terms->size(0) == 3 && terms->size(1) == F && terms->size(2) == 3 &&
                    terms->size(3) == 4 && terms->scalar_type() == dtype && terms->device() == x.device(),
                "torchlie::", name, ": terms must be (3, ", F, ", 3, 4) of the input's dtype and device, got ",
                terms->sizes(), " ", terms->scalar_type());
  }
  for (int64_t f = 0; f < F; ++f) {
    const int64_t parent = tree[3 * f], j = tree[3 * f + 1], type = tree[3 * f + 2];
    TORCH_CHECK(parent >= -1 && parent < f, "torchlie::", name, ": frame ", f, " has parent ", parent,
                "; a parent must come before its child (or be -1)");
    TORCH_CHECK(type >= kin::kFixed && type <= kin::kPrismatic, "torchlie::", name, ": frame ", f, " has joint type ",
                type, "; expected 0 (fixed), 1 (revolute) or 2 (prismatic)");
    TORCH_CHECK(type == kin::kFixed ? j == -1 : (j >= 0 && j < n), "torchlie::", name, ": frame ", f,
                " has joint index ", j, "; expected -1 for a fixed frame, else 0 … ", n - 1);
  }
  TORCH_CHECK(x.dim() >= trailing, "torchlie::", name, ": input 0 has too few dimensions: ", x.sizes());
  ChainCall call;
  call.F = F;
  call.n = n;
  const auto batch = x.sizes().slice(0, x.dim() - trailing);
  call.batch.assign(batch.begin(), batch.end());
  call.N = c10::multiply_integers(batch);
  return call;
}

ChainCall check_fk(const char* name, const at::Tensor& q, const at::Tensor& terms, const at::Tensor& screws,
                   at::IntArrayRef tree) {
  ChainCall c = check_chain(name, q, 1, screws, tree, &terms);
  TORCH_CHECK(q.size(-1) == c.n, "torchlie::", name, ": q must have shape (..., ", c.n, "), got ", q.sizes());
  return c;
}

static void check_frames_input(const char* name, const char* what, const at::Tensor& x, const ChainCall& c,
                        const at::Tensor& like) {
  TORCH_CHECK(x.scalar_type() == like.scalar_type() && x.device() == like.device(), "torchlie::", name, ": ", what,
              " must have the dtype and device of T");
  TORCH_CHECK(x.dim() == static_cast<int64_t>(c.batch.size()) + 3 && x.sizes().slice(0, c.batch.size()) == at::IntArrayRef(c.batch) &&
                  x.size(-3) == c.F && x.size(-2) == 4 && x.size(-1) == 4,
              "torchlie::", name, ": ", what, " must have shape ", at::IntArrayRef(c.batch), " + (", c.F, ", 4, 4), got ",
              x.sizes());
}

ChainCall check_fk_backward(const at::Tensor& grad, const at::Tensor& T, const at::Tensor& screws, at::IntArrayRef tree) {
  ChainCall c = check_chain("fk_backward", T, 3, screws, tree, nullptr);
  check_frames_input("fk_backward", "T", T, c, T);
  check_frames_input("fk_backward", "grad", grad, c, T);
  return c;
}

void check_jacobian_args(const ChainCall& c, int64_t frame, int64_t kind) {
  TORCH_CHECK(frame >= 0 && frame < c.F, "torchlie::fk_jacobian: frame must be 0 … ", c.F - 1, ", got ", frame);
  TORCH_CHECK(kind >= kin::kSpace && kind <= kin::kPk, "torchlie::fk_jacobian: kind must be 0 (space), 1 (body) or 2 (pk), got ",
              kind);
}

IkTermsCall ik_terms_outputs(const at::Tensor& q, const at::Tensor& terms, const at::Tensor& screws,
                             at::IntArrayRef tree, const at::Tensor& T_target, int64_t frame) {
  IkTermsCall out{check_fk("ik_terms", q, terms, screws, tree), {}, {}, {}};
  const ChainCall& c = out.c;
  check_jacobian_args(c, frame, kin::kPk);
  TORCH_CHECK(T_target.scalar_type() == q.scalar_type() && T_target.device() == q.device(),
              "torchlie::ik_terms: T_target must have q's dtype and device");
  TORCH_CHECK(T_target.dim() == static_cast<int64_t>(c.batch.size()) + 2 &&
                  T_target.sizes().slice(0, c.batch.size()) == at::IntArrayRef(c.batch) && T_target.size(-2) == 4 &&
                  T_target.size(-1) == 4,
              "torchlie::ik_terms: T_target must have shape ", at::IntArrayRef(c.batch), " + (4, 4), got ", T_target.sizes());
  auto se = c.batch, sH = c.batch, sg = c.batch;
  se.push_back(6);
  sH.append({c.n, c.n});
  sg.push_back(c.n);
  out.e = new_tensor(se, q, q.scalar_type());
  out.H = new_tensor(sH, q, q.scalar_type());
  out.g = new_tensor(sg, q, q.scalar_type());
  return out;
}

namespace {

using torch::autograd::AutogradContext;
using torch::autograd::variable_list;

c10::OperatorHandle find(const char* name) { return c10::Dispatcher::singleton().findSchemaOrThrow(name, ""); }

// Runs body(begin, end) over chunks of the batch, each taken by whichever thread is free next: a thread
// slowed by another process on its core delays only its current chunk, not half the batch.
template <typename Body>
void parallel_chunks(int64_t N, int64_t cost, const Body& body) {
  const int64_t chunk = std::max<int64_t>(1, 32768 / std::max<int64_t>(cost, 1));
  const int64_t chunks = (N + chunk - 1) / chunk;
  const int64_t threads = std::min<int64_t>(at::get_num_threads(), chunks);
  if (threads <= 1 || at::in_parallel_region()) {
    body(0, N);
    return;
  }
  std::atomic<int64_t> next{0};
  at::parallel_for(0, threads, 1, [&](int64_t, int64_t) {
    for (int64_t c = next.fetch_add(1); c < chunks; c = next.fetch_add(1))
      body(c * chunk, std::min(N, (c + 1) * chunk));
  });
}

at::Tensor fk_cpu(const at::Tensor& q, const at::Tensor& terms, const at::Tensor& screws, at::IntArrayRef tree) {
  const ChainCall c = check_fk("fk", q, terms, screws, tree);
  auto shape = c.batch;
  shape.append({c.F, 4, 4});
  at::Tensor out = new_tensor(shape, q, q.scalar_type());
  if (c.N == 0) return out;
  const at::Tensor qc = q.contiguous(), tc = terms.contiguous();
  const int64_t* t = tree.data();
  AT_DISPATCH_FLOATING_TYPES(q.scalar_type(), "torchlie_fk", [&] {
    const scalar_t* qp = qc.const_data_ptr<scalar_t>();
    const scalar_t* L = tc.const_data_ptr<scalar_t>();
    scalar_t* o = out.data_ptr<scalar_t>();
    parallel_chunks(c.N, 64 * c.F, [&](int64_t begin, int64_t end) {
      for (int64_t i = begin; i < end; ++i) kin::fk_frames(qp + i * c.n, L, t, c.F, c.F, o + i * 16 * c.F);
    });
  });
  return out;
}

at::Tensor fk_backward_cpu(const at::Tensor& grad, const at::Tensor& T, const at::Tensor& screws, at::IntArrayRef tree) {
  const ChainCall c = check_fk_backward(grad, T, screws, tree);
  auto shape = c.batch;
  shape.push_back(c.n);
  at::Tensor out = new_tensor(shape, T, T.scalar_type());
  if (c.N == 0) return out;
  // grad as (N, 16F), a view where possible: the expanded gradient of a sum stays unmaterialised (at 10⁵
  // elements, materialising it took as long as the backward itself)
  const at::Tensor g2 = grad.reshape({c.N, 16 * c.F}), Tc = T.contiguous(), sc = screws.contiguous();
  const int64_t gs0 = g2.stride(0), gs1 = g2.stride(1);
  const int64_t* t = tree.data();
  AT_DISPATCH_FLOATING_TYPES(T.scalar_type(), "torchlie_fk_backward", [&] {
    const scalar_t* gp = g2.const_data_ptr<scalar_t>();
    const scalar_t* Tp = Tc.const_data_ptr<scalar_t>();
    const scalar_t* s = sc.const_data_ptr<scalar_t>();
    scalar_t* o = out.data_ptr<scalar_t>();
    parallel_chunks(c.N, 96 * c.F, [&](int64_t begin, int64_t end) {
      std::vector<scalar_t> work(6 * c.F), gbuf(gs1 == 1 ? 0 : 16 * c.F);
      for (int64_t i = begin; i < end; ++i) {
        const scalar_t* g = gp + i * gs0;
        if (gs1 != 1) {
          for (int64_t k = 0; k < 16 * c.F; ++k) gbuf[k] = g[k * gs1];
          g = gbuf.data();
        }
        kin::fk_backward_element(g, Tp + i * 16 * c.F, s, t, c.F, c.n, work.data(), o + i * c.n);
      }
    });
  });
  return out;
}

at::Tensor fk_jacobian_cpu(const at::Tensor& q, const at::Tensor& terms, const at::Tensor& screws, at::IntArrayRef tree,
                           int64_t frame, int64_t kind) {
  const ChainCall c = check_fk("fk_jacobian", q, terms, screws, tree);
  check_jacobian_args(c, frame, kind);
  auto shape = c.batch;
  shape.append({6, c.n});
  at::Tensor out = new_tensor(shape, q, q.scalar_type());
  if (c.N == 0) return out;
  const at::Tensor qc = q.contiguous(), tc = terms.contiguous(), sc = screws.contiguous();
  const int64_t* t = tree.data();
  AT_DISPATCH_FLOATING_TYPES(q.scalar_type(), "torchlie_fk_jacobian", [&] {
    const scalar_t* qp = qc.const_data_ptr<scalar_t>();
    const scalar_t* L = tc.const_data_ptr<scalar_t>();
    const scalar_t* s = sc.const_data_ptr<scalar_t>();
    scalar_t* o = out.data_ptr<scalar_t>();
    parallel_chunks(c.N, 64 * (frame + 1) + 12 * c.n, [&](int64_t begin, int64_t end) {
      std::vector<scalar_t> work(16 * (frame + 1));
      for (int64_t i = begin; i < end; ++i)
        kin::fk_jacobian_element(qp + i * c.n, L, s, t, c.F, c.n, frame, kind, work.data(), o + i * 6 * c.n);
    });
  });
  return out;
}

std::tuple<at::Tensor, at::Tensor, at::Tensor> ik_terms_cpu(const at::Tensor& q, const at::Tensor& terms,
                                                            const at::Tensor& screws, at::IntArrayRef tree,
                                                            const at::Tensor& T_target, int64_t frame, double w_pos,
                                                            double w_rot) {
  IkTermsCall call = ik_terms_outputs(q, terms, screws, tree, T_target, frame);
  const ChainCall& c = call.c;  // (references, not structured bindings: C++17 lambdas cannot capture those)
  at::Tensor &e = call.e, &H = call.H, &g = call.g;
  if (c.N == 0) return {e, H, g};
  const at::Tensor qc = q.contiguous(), tc = terms.contiguous(), sc = screws.contiguous(), Tt = T_target.contiguous();
  const int64_t* t = tree.data();
  AT_DISPATCH_FLOATING_TYPES(q.scalar_type(), "torchlie_ik_terms", [&] {
    const scalar_t* qp = qc.const_data_ptr<scalar_t>();
    const scalar_t* L = tc.const_data_ptr<scalar_t>();
    const scalar_t* s = sc.const_data_ptr<scalar_t>();
    const scalar_t* Tp = Tt.const_data_ptr<scalar_t>();
    scalar_t *ep = e.data_ptr<scalar_t>(), *Hp = H.data_ptr<scalar_t>(), *gp = g.data_ptr<scalar_t>();
    const scalar_t wp = static_cast<scalar_t>(w_pos), wr = static_cast<scalar_t>(w_rot);
    parallel_chunks(c.N, 64 * (frame + 1) + 24 * c.n * c.n, [&](int64_t begin, int64_t end) {
      std::vector<scalar_t> work(16 * (frame + 1) + 6 * c.n);
      for (int64_t i = begin; i < end; ++i)
        kin::ik_terms_element(qp + i * c.n, L, s, t, c.F, c.n, frame, Tp + 16 * i, wp, wr, work.data(), ep + 6 * i,
                              Hp + i * c.n * c.n, gp + i * c.n);
    });
  });
  return {e, H, g};
}

// ---- autograd ------------------------------------------------------------------------------------
using Tree = at::IntArrayRef;

struct FkFunction : public torch::autograd::Function<FkFunction> {
  static at::Tensor forward(AutogradContext* ctx, const at::Tensor& q, const at::Tensor& terms, const at::Tensor& screws,
                            Tree tree) {
    static auto op = find("torchlie::fk").typed<at::Tensor(const at::Tensor&, const at::Tensor&, const at::Tensor&, Tree)>();
    at::AutoDispatchBelowADInplaceOrView guard;
    at::Tensor T = op.call(q, terms, screws, tree);
    ctx->save_for_backward({T, screws});
    ctx->saved_data["tree"] = tree.vec();
    return T;
  }
  static variable_list backward(AutogradContext* ctx, variable_list grads) {
    static auto op = find("torchlie::fk_backward")
                         .typed<at::Tensor(const at::Tensor&, const at::Tensor&, const at::Tensor&, Tree)>();
    const auto saved = ctx->get_saved_variables();
    const auto tree = ctx->saved_data["tree"].toIntVector();
    return {op.call(grads[0], saved[0], saved[1], tree), at::Tensor(), at::Tensor(), at::Tensor()};
  }
};

struct FkBackwardFunction : public torch::autograd::Function<FkBackwardFunction> {
  static at::Tensor forward(AutogradContext* ctx, const at::Tensor& grad, const at::Tensor& T, const at::Tensor& screws,
                            Tree tree) {
    static auto op = find("torchlie::fk_backward")
                         .typed<at::Tensor(const at::Tensor&, const at::Tensor&, const at::Tensor&, Tree)>();
    at::AutoDispatchBelowADInplaceOrView guard;
    ctx->save_for_backward({grad, T, screws});
    ctx->saved_data["tree"] = tree.vec();
    return op.call(grad, T, screws, tree);
  }
  static variable_list backward(AutogradContext* ctx, variable_list grads) {
    static auto op = find("torchlie::fk_backward_vjp")
                         .typed<std::tuple<at::Tensor, at::Tensor>(const at::Tensor&, const at::Tensor&, const at::Tensor&,
                                                                   const at::Tensor&, Tree)>();
    const auto saved = ctx->get_saved_variables();
    const auto tree = ctx->saved_data["tree"].toIntVector();
    auto out = op.call(grads[0], saved[0], saved[1], saved[2], tree);
    return {std::get<0>(out), std::get<1>(out), at::Tensor(), at::Tensor()};
  }
};

}  // namespace

TORCH_LIBRARY_FRAGMENT(torchlie, m) {
  m.def("fk" TORCHLIE_SCHEMA_fk);
  m.def("fk_backward" TORCHLIE_SCHEMA_fk_backward);
  m.def("fk_backward_vjp" TORCHLIE_SCHEMA_fk_backward_vjp);
  m.def("fk_jacobian" TORCHLIE_SCHEMA_fk_jacobian);
  m.def("ik_terms" TORCHLIE_SCHEMA_ik_terms);
}

TORCH_LIBRARY_IMPL(torchlie, CPU, m) {
  m.impl("fk", &fk_cpu);
  m.impl("fk_backward", &fk_backward_cpu);
  m.impl("fk_jacobian", &fk_jacobian_cpu);
  m.impl("ik_terms", &ik_terms_cpu);
}

// Without a gradient to record, the Function (a graph node, saved tensors) is skipped, as in ops.cpp.
TORCH_LIBRARY_IMPL(torchlie, Autograd, m) {
  m.impl("fk", [](const at::Tensor& q, const at::Tensor& terms, const at::Tensor& screws, Tree tree) {
    const bool grad_mode = at::GradMode::is_enabled();
    TORCH_CHECK(!(grad_mode && (terms.requires_grad() || screws.requires_grad())),
                "torchlie::fk is differentiable in q only; terms and screws must not require grad");
    if (!(grad_mode && q.requires_grad())) {
      static auto op = find("torchlie::fk").typed<at::Tensor(const at::Tensor&, const at::Tensor&, const at::Tensor&, Tree)>();
      at::AutoDispatchBelowADInplaceOrView guard;
      return op.call(q, terms, screws, tree);
    }
    return FkFunction::apply(q, terms, screws, tree);
  });
  m.impl("fk_backward", [](const at::Tensor& grad, const at::Tensor& T, const at::Tensor& screws, Tree tree) {
    if (!(at::GradMode::is_enabled() && (grad.requires_grad() || T.requires_grad()))) {
      static auto op = find("torchlie::fk_backward")
                           .typed<at::Tensor(const at::Tensor&, const at::Tensor&, const at::Tensor&, Tree)>();
      at::AutoDispatchBelowADInplaceOrView guard;
      return op.call(grad, T, screws, tree);
    }
    return FkBackwardFunction::apply(grad, T, screws, tree);
  });
  m.impl("fk_jacobian", [](const at::Tensor& q, const at::Tensor& terms, const at::Tensor& screws, Tree tree, int64_t frame,
                           int64_t kind) {
    TORCH_CHECK(!(at::GradMode::is_enabled() && (q.requires_grad() || terms.requires_grad() || screws.requires_grad())),
                "torchlie::fk_jacobian is not differentiable (ForwardKinematics.jacobian differentiates through fk)");
    static auto op = find("torchlie::fk_jacobian")
                         .typed<at::Tensor(const at::Tensor&, const at::Tensor&, const at::Tensor&, Tree, int64_t, int64_t)>();
    at::AutoDispatchBelowADInplaceOrView guard;
    return op.call(q, terms, screws, tree, frame, kind);
  });
  m.impl("ik_terms", [](const at::Tensor& q, const at::Tensor& terms, const at::Tensor& screws, Tree tree,
                        const at::Tensor& T_target, int64_t frame, double w_pos, double w_rot) {
    TORCH_CHECK(!(at::GradMode::is_enabled() && (q.requires_grad() || T_target.requires_grad() || terms.requires_grad() ||
                                                 screws.requires_grad())),
                "torchlie::ik_terms is not differentiable (it serves solve_ik, which runs without gradients)");
    static auto op = find("torchlie::ik_terms")
                         .typed<std::tuple<at::Tensor, at::Tensor, at::Tensor>(const at::Tensor&, const at::Tensor&,
                                                                               const at::Tensor&, Tree, const at::Tensor&,
                                                                               int64_t, double, double)>();
    at::AutoDispatchBelowADInplaceOrView guard;
    return op.call(q, terms, screws, tree, T_target, frame, w_pos, w_rot);
  });
}

}  // namespace torchlie
