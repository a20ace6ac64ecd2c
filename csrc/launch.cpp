#include "launch.h"

#include <cmath>

#include <c10/core/DeviceGuard.h>
#include <c10/util/SmallVector.h>

namespace torchlie {

at::Tensor launch(const char* name, int dof, int n, Kind kind, std::initializer_list<at::Tensor> inputs,
                  Kernel kernel) {
  // trailing shape of each input and of the output: a tangent (dof) or a matrix (n, n)
  const Trailing T{1, {dof, 0, 0}}, M{2, {n, n, 0}};
  switch (kind) {
    case Kind::Exp: { const Trailing in[1] = {T}; return launch_shapes(name, inputs, in, M, kernel); }
    case Kind::Log: { const Trailing in[1] = {M}; return launch_shapes(name, inputs, in, T, kernel); }
    case Kind::ExpBackward: { const Trailing in[2] = {M, T}; return launch_shapes(name, inputs, in, T, kernel); }
    case Kind::ExpJvp: { const Trailing in[2] = {T, T}; return launch_shapes(name, inputs, in, M, kernel); }
    case Kind::LogJvp: { const Trailing in[3] = {M, T, M}; return launch_shapes(name, inputs, in, T, kernel); }
    case Kind::LogBackward: break;
  }
  const Trailing in[3] = {T, M, T};
  return launch_shapes(name, inputs, in, M, kernel);
}

namespace {

// An op's inputs checked against their trailing shapes: one floating dtype (computed in `compute`: float32 for the
// half types), one device, input 0's batch shape for all
struct Checked {
  at::ScalarType dtype, compute;
  bool half;
  c10::SmallVector<int64_t, 8> batch;
  int64_t N;
};

Checked check_inputs(const char* name, const at::Tensor* ins, size_t count, const Trailing* in) {
  TORCH_CHECK(count >= 1 && count <= 3, "torchlie::", name, ": expected 1 to 3 inputs");
  at::IntArrayRef trailing[3];
  for (size_t j = 0; j < count; ++j) trailing[j] = at::IntArrayRef(in[j].d, in[j].rank);
  const at::Tensor& first = ins[0];
  const auto dtype = first.scalar_type();
  TORCH_CHECK(at::isFloatingType(dtype), "torchlie::", name, ": expected a floating dtype, got ", dtype);
  const int64_t nbatch = first.dim() - static_cast<int64_t>(trailing[0].size());
  TORCH_CHECK(nbatch >= 0, "torchlie::", name, ": input 0 has too few dimensions: ", first.sizes());
  const auto batch = first.sizes().slice(0, nbatch);
  for (size_t j = 0; j < count; ++j) {
    const at::Tensor& t = ins[j];
    TORCH_CHECK(t.scalar_type() == dtype, "torchlie::", name, ": inputs must have one dtype, got ", dtype,
                " and ", t.scalar_type());
    TORCH_CHECK(j == 0 || t.device() == first.device(), "torchlie::", name, ": inputs must be on one device");
    const int64_t k = static_cast<int64_t>(trailing[j].size());
    TORCH_CHECK(t.dim() == nbatch + k && t.sizes().slice(0, nbatch) == batch && t.sizes().slice(nbatch) == trailing[j],
                "torchlie::", name, ": input ", j, " must have shape ", batch, " + ", trailing[j], ", got ", t.sizes());
  }
  const bool half = dtype == at::kHalf || dtype == at::kBFloat16;
  const auto compute = half ? at::kFloat : dtype;
  TORCH_CHECK(compute == at::kFloat || compute == at::kDouble, "torchlie::", name, ": unsupported dtype ", dtype);
  return {dtype, compute, half, c10::SmallVector<int64_t, 8>(batch.begin(), batch.end()), c10::multiply_integers(batch)};
}

// A new tensor of the batch shape + o, in the compute dtype, on input 0's device
at::Tensor batch_output(const Checked& c, const at::Tensor& first, Trailing o) {
  c10::SmallVector<int64_t, 8> shape(c.batch.begin(), c.batch.end());
  shape.append(o.d, o.d + o.rank);
  return new_tensor(shape, first, c.compute);
}

// Input t (the compute dtype, trailing shape in) as an (N, K) Arg, K its trailing entries: its data where
// contiguous, else a view where possible (zero-stride expanded gradients stay unmaterialised) or a copy, kept alive
// in keep
Arg as_arg(const at::Tensor& t, int64_t N, Trailing in, at::Tensor& keep) {
  const int64_t K = c10::multiply_integers(at::IntArrayRef(in.d, in.rank));
  if (t.is_contiguous()) return {t.const_data_ptr(), K, 1};
  keep = t.reshape({N, K});
  return {keep.const_data_ptr(), keep.stride(0), keep.stride(1)};
}

}  // namespace

std::array<at::Tensor, 3> launch_outputs(const char* name, std::initializer_list<at::Tensor> inputs,
                                         const Trailing* in, std::initializer_list<Trailing> outs, Kernel kernel) {
  const size_t count = inputs.size();
  const size_t nout = outs.size();
  TORCH_CHECK(nout >= 1 && nout <= 3, "torchlie::", name, ": expected 1 to 3 outputs");
  const at::Tensor* ins = inputs.begin();
  const at::Tensor& first = ins[0];
  const Checked c = check_inputs(name, ins, count, in);

  c10::OptionalDeviceGuard guard;
  if (!first.is_cpu()) guard.reset_device(first.device());
  std::array<at::Tensor, 3> out;
  for (size_t k = 0; k < nout; ++k) out[k] = batch_output(c, first, outs.begin()[k]);
  const auto result = [&] {
    if (c.half)
      for (size_t k = 0; k < nout; ++k) out[k] = out[k].to(c.dtype);
    return out;
  };
  if (c.N == 0) return result();

  at::Tensor keep[3], converted[3];  // converted or reshaped inputs, alive until the kernel returns
  Arg args[3] = {{nullptr, 0, 0}, {nullptr, 0, 0}, {nullptr, 0, 0}};
  for (size_t j = 0; j < count; ++j) {
    const at::Tensor* t = &ins[j];
    if (c.half) {
      converted[j] = t->to(c.compute);
      t = &converted[j];
    }
    args[j] = as_arg(*t, c.N, in[j], keep[j]);
  }
  void* ptrs[3] = {out[0].data_ptr(), nout > 1 ? out[1].data_ptr() : nullptr, nout > 2 ? out[2].data_ptr() : nullptr};
  kernel(c.N, args, nout > 1 ? static_cast<void*>(ptrs) : ptrs[0], c.compute);
  return result();
}

std::array<at::Tensor, 3> reduce_loss(const char* name, const at::Tensor& X, const at::Tensor& Y, bool mean,
                                      int grads, const Trailing* in, const Trailing* with_unit_in, Trailing value,
                                      Kernel kernel) {
  const at::Tensor inputs[2] = {X, Y};
  const Checked c = check_inputs(name, inputs, 2, in);
  if (!(X.is_cpu() && !c.half && c.N > 0 && c.N <= kSummedHere)) {
    std::array<at::Tensor, 3> out;
    if (grads == 0) {
      out[0] = reduce_losses(launch_shapes(name, {X, Y}, in, value, kernel), mean);
      return out;
    }
    const at::Tensor unit = unit_cotangent(X, in[0], mean);
    const auto per = grads == 1 ? launch_outputs(name, {unit, X, Y}, with_unit_in, {in[0], value}, kernel)
                                : launch_outputs(name, {unit, X, Y}, with_unit_in, {in[0], in[1], value}, kernel);
    out[0] = reduce_losses(per[grads], mean);
    for (int k = 0; k < grads; ++k) out[1 + k] = per[k];
    return out;
  }
  // a small float or double CPU batch: the unit cotangent a zero-stride Arg and the per-element values a buffer
  // here instead of tensors, summed as reduce_losses sums them (the aten calls cost as much as the loss at 256)
  std::array<at::Tensor, 3> out;
  out[0] = new_tensor({}, X, X.scalar_type());
  for (int k = 0; k < grads; ++k) out[1 + k] = batch_output(c, inputs[k], in[k]);
  const double unit = unit_cotangent_value(c.N, c.dtype, mean);
  const float unit_float = static_cast<float>(unit);
  double per[kSummedHere];  // the values, as float or double
  at::Tensor keep[2];
  Arg args[3] = {{nullptr, 0, 0}, {nullptr, 0, 0}, {nullptr, 0, 0}};
  const int first = grads == 0 ? 0 : 1;
  if (grads > 0) args[0] = {c.dtype == at::kFloat ? static_cast<const void*>(&unit_float) : &unit, 0, 0};
  for (int j = 0; j < 2; ++j) args[first + j] = as_arg(inputs[j], c.N, in[j], keep[j]);
  void* ptrs[3] = {static_cast<void*>(per), nullptr, nullptr};
  for (int k = 0; k < grads; ++k) ptrs[k] = out[1 + k].data_ptr();
  if (grads > 0) ptrs[grads] = per;
  kernel(c.N, args, grads > 0 ? static_cast<void*>(ptrs) : ptrs[0], c.dtype);
  AT_DISPATCH_FLOATING_TYPES(c.dtype, "reduce_loss", [&] {
    *out[0].data_ptr<scalar_t>() = static_cast<scalar_t>(sum_losses(reinterpret_cast<const scalar_t*>(per), c.N, mean));
  });
  return out;
}

std::array<at::Tensor, 2> value_and_grad(const char* name, const at::Tensor& X, const Trailing* in,
                                         const Trailing* with_unit_in, Trailing value, Kernel kernel) {
  const Checked c = check_inputs(name, &X, 1, in);  // X's errors as the op's input 0, not the cotangent's input 1
  if (!(X.is_cpu() && !c.half)) {
    const at::Tensor unit = unit_cotangent(X, in[0], false);
    const auto out = launch_outputs(name, {unit, X}, with_unit_in, {in[0], value}, kernel);
    return {out[1], out[0]};
  }
  // a float or double CPU batch: the cotangent of ones a zero-stride Arg instead of a tensor, as in reduce_loss
  std::array<at::Tensor, 2> out = {batch_output(c, X, value), batch_output(c, X, in[0])};
  if (c.N == 0) return out;
  const double one = 1.0;
  const float one_float = 1.0f;
  at::Tensor keep;
  const Arg args[3] = {{c.dtype == at::kFloat ? static_cast<const void*>(&one_float) : &one, 0, 0},
                       as_arg(X, c.N, in[0], keep), {nullptr, 0, 0}};
  void* ptrs[3] = {out[1].data_ptr(), out[0].data_ptr(), nullptr};
  kernel(c.N, args, static_cast<void*>(ptrs), c.dtype);
  return out;
}

at::Tensor launch_shapes(const char* name, std::initializer_list<at::Tensor> inputs, const Trailing* in,
                         Trailing out, Kernel kernel) {
  return launch_outputs(name, inputs, in, {out}, kernel)[0];
}

at::Tensor unit_cotangent(const at::Tensor& X, Trailing in, bool mean) {
  const int64_t nbatch = std::max<int64_t>(X.dim() - in.rank, 0);
  const auto batch = X.sizes().slice(0, nbatch);
  // the kernels take one dtype: the inputs', computing half types in float32 (launch_shapes converts them)
  const double v = unit_cotangent_value(c10::multiply_integers(batch), X.scalar_type(), mean);
  return at::full({}, v, X.options()).expand(batch);
}

double unit_cotangent_value(int64_t N, at::ScalarType dtype, bool mean) {
  if (!mean) return 1.0;
  return dtype == at::kFloat ? 1.0f / static_cast<float>(N) : 1.0 / static_cast<double>(N);
}

template <typename T>
double sum_losses(const T* p, int64_t N, bool mean) {
  CompensatedSum sum;
  for (int64_t i = 0; i < N; ++i) sum.add(static_cast<double>(p[i]));
  const double r = sum.value();
  return mean ? r / static_cast<double>(N) : r;
}
template double sum_losses<float>(const float*, int64_t, bool);
template double sum_losses<double>(const double*, int64_t, bool);

at::Tensor reduce_losses(const at::Tensor& per, bool mean) {
  const auto dtype = per.scalar_type();
  const int64_t N = per.numel();
  if (!per.is_cpu() || N > kSummedHere || !per.is_contiguous() || (dtype != at::kFloat && dtype != at::kDouble))
    return mean ? per.mean() : per.sum();
  at::Tensor out = new_tensor({}, per, dtype);
  AT_DISPATCH_FLOATING_TYPES(dtype, "reduce_losses", [&] {
    *out.data_ptr<scalar_t>() = static_cast<scalar_t>(sum_losses(per.const_data_ptr<scalar_t>(), N, mean));
  });
  return out;
}

}  // namespace torchlie
