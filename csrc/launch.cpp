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

std::array<at::Tensor, 3> launch_outputs(const char* name, std::initializer_list<at::Tensor> inputs,
                                         const Trailing* in, std::initializer_list<Trailing> outs, Kernel kernel) {
  const size_t count = inputs.size();
  TORCH_CHECK(count >= 1 && count <= 3, "torchlie::", name, ": expected 1 to 3 inputs");
  at::IntArrayRef trailing[3];
  for (size_t j = 0; j < count; ++j) trailing[j] = at::IntArrayRef(in[j].d, in[j].rank);
  const size_t nout = outs.size();
  TORCH_CHECK(nout >= 1 && nout <= 3, "torchlie::", name, ": expected 1 to 3 outputs");
  const at::Tensor* ins = inputs.begin();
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

  c10::OptionalDeviceGuard guard;
  if (!first.is_cpu()) guard.reset_device(first.device());
  const int64_t N = c10::multiply_integers(batch);
  std::array<at::Tensor, 3> out;
  for (size_t k = 0; k < nout; ++k) {
    const Trailing& o = outs.begin()[k];
    c10::SmallVector<int64_t, 8> shape(batch.begin(), batch.end());
    shape.append(o.d, o.d + o.rank);
    out[k] = at::empty(shape, first.options().dtype(compute));
  }
  const auto result = [&] {
    if (half)
      for (size_t k = 0; k < nout; ++k) out[k] = out[k].to(dtype);
    return out;
  };
  if (N == 0) return result();

  at::Tensor keep[3];  // converted or reshaped inputs, alive until the kernel returns
  Arg args[3] = {{nullptr, 0, 0}, {nullptr, 0, 0}, {nullptr, 0, 0}};
  for (size_t j = 0; j < count; ++j) {
    const int64_t K = c10::multiply_integers(trailing[j]);
    const at::Tensor* t = &ins[j];
    if (half) {
      keep[j] = t->to(compute);
      t = &keep[j];
    }
    if (t->is_contiguous()) {
      args[j] = {t->const_data_ptr(), K, 1};
    } else {  // a view where possible (zero-stride expanded gradients stay unmaterialised)
      keep[j] = t->reshape({N, K});
      args[j] = {keep[j].const_data_ptr(), keep[j].stride(0), keep[j].stride(1)};
    }
  }
  void* ptrs[3] = {out[0].data_ptr(), nout > 1 ? out[1].data_ptr() : nullptr, nout > 2 ? out[2].data_ptr() : nullptr};
  kernel(N, args, nout > 1 ? static_cast<void*>(ptrs) : ptrs[0], compute);
  return result();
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

at::Tensor reduce_losses(const at::Tensor& per, bool mean) {
  constexpr int64_t kLoop = 4096;  // the largest batch summed here
  const auto dtype = per.scalar_type();
  const int64_t N = per.numel();
  if (!per.is_cpu() || N > kLoop || !per.is_contiguous() || (dtype != at::kFloat && dtype != at::kDouble))
    return mean ? per.mean() : per.sum();
  at::Tensor out = at::empty({}, per.options());
  AT_DISPATCH_FLOATING_TYPES(dtype, "reduce_losses", [&] {
    const scalar_t* p = per.const_data_ptr<scalar_t>();
    CompensatedSum sum;
    for (int64_t i = 0; i < N; ++i) sum.add(static_cast<double>(p[i]));
    double r = sum.value();
    if (mean) r /= static_cast<double>(N);
    *out.data_ptr<scalar_t>() = static_cast<scalar_t>(r);
  });
  return out;
}

}  // namespace torchlie
