#include "launch.h"

#include <c10/core/DeviceGuard.h>
#include <c10/util/SmallVector.h>

namespace torchlie {

at::Tensor launch(const char* name, int dof, int n, Kind kind, std::initializer_list<at::Tensor> inputs,
                  Kernel kernel) {
  // trailing shape of each input and of the output: a tangent (dof) or a matrix (n, n)
  const int64_t tangent[1] = {dof}, matrix[2] = {n, n};
  const at::IntArrayRef T(tangent), M(matrix);
  at::IntArrayRef trailing[3];
  at::IntArrayRef out_trailing;
  size_t count = 0;
  switch (kind) {
    case Kind::Exp: trailing[0] = T; out_trailing = M; count = 1; break;
    case Kind::Log: trailing[0] = M; out_trailing = T; count = 1; break;
    case Kind::ExpBackward: trailing[0] = M; trailing[1] = T; out_trailing = T; count = 2; break;
    case Kind::LogBackward: trailing[0] = T; trailing[1] = M; trailing[2] = T; out_trailing = M; count = 3; break;
  }
  TORCH_CHECK(inputs.size() == count, "torchlie::", name, ": expected ", count, " inputs");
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
  c10::SmallVector<int64_t, 8> out_shape(batch.begin(), batch.end());
  out_shape.append(out_trailing.begin(), out_trailing.end());
  at::Tensor out = at::empty(out_shape, first.options().dtype(compute));
  const int64_t N = c10::multiply_integers(batch);
  if (N == 0) return half ? out.to(dtype) : out;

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
  kernel(N, args, out.data_ptr(), compute);
  return half ? out.to(dtype) : out;
}

}  // namespace torchlie
