#include "launch.h"

#include <c10/core/DeviceGuard.h>

#include <vector>

namespace torchlie {

at::Tensor launch(const char* name, int dof, int n, Kind kind, std::initializer_list<at::Tensor> inputs,
                  Kernel kernel) {
  const std::vector<int64_t> tangent{dof}, matrix{n, n};
  std::vector<std::vector<int64_t>> trailing;
  std::vector<int64_t> out_trailing;
  switch (kind) {
    case Kind::Exp: trailing = {tangent}; out_trailing = matrix; break;
    case Kind::Log: trailing = {matrix}; out_trailing = tangent; break;
    case Kind::ExpBackward: trailing = {matrix, tangent}; out_trailing = tangent; break;
    case Kind::LogBackward: trailing = {tangent, matrix, tangent}; out_trailing = matrix; break;
  }
  std::vector<at::Tensor> ins(inputs);
  TORCH_CHECK(ins.size() == trailing.size(), "torchlie::", name, ": expected ", trailing.size(), " inputs");
  const at::Tensor& first = ins[0];
  const auto dtype = first.scalar_type();
  TORCH_CHECK(at::isFloatingType(dtype), "torchlie::", name, ": expected a floating dtype, got ", dtype);
  const int64_t nbatch = first.dim() - static_cast<int64_t>(trailing[0].size());
  TORCH_CHECK(nbatch >= 0, "torchlie::", name, ": input 0 has too few dimensions: ", first.sizes());
  const auto batch = first.sizes().slice(0, nbatch);
  for (size_t j = 0; j < ins.size(); ++j) {
    const at::Tensor& t = ins[j];
    TORCH_CHECK(t.scalar_type() == dtype, "torchlie::", name, ": inputs must have one dtype, got ", dtype,
                " and ", t.scalar_type());
    TORCH_CHECK(t.device() == first.device(), "torchlie::", name, ": inputs must be on one device");
    const int64_t k = static_cast<int64_t>(trailing[j].size());
    TORCH_CHECK(t.dim() == nbatch + k && t.sizes().slice(0, nbatch) == batch &&
                    t.sizes().slice(nbatch) == at::IntArrayRef(trailing[j]),
                "torchlie::", name, ": input ", j, " must have shape ", batch, " + ", at::IntArrayRef(trailing[j]),
                ", got ", t.sizes());
  }
  const bool half = dtype == at::kHalf || dtype == at::kBFloat16;
  const auto compute = half ? at::kFloat : dtype;
  TORCH_CHECK(compute == at::kFloat || compute == at::kDouble, "torchlie::", name, ": unsupported dtype ", dtype);

  c10::OptionalDeviceGuard guard(first.device());
  std::vector<int64_t> out_shape(batch.begin(), batch.end());
  out_shape.insert(out_shape.end(), out_trailing.begin(), out_trailing.end());
  at::Tensor out = at::empty(out_shape, first.options().dtype(compute));
  const int64_t N = c10::multiply_integers(batch);
  if (N == 0) return half ? out.to(dtype) : out;

  std::vector<at::Tensor> keep;  // converted or reshaped inputs, alive until the kernel returns
  keep.reserve(ins.size());
  Arg args[3] = {{nullptr, 0, 0}, {nullptr, 0, 0}, {nullptr, 0, 0}};
  for (size_t j = 0; j < ins.size(); ++j) {
    at::Tensor t = half ? ins[j].to(compute) : ins[j];
    const int64_t K = c10::multiply_integers(trailing[j]);
    if (t.is_contiguous()) {
      args[j] = {t.data_ptr(), K, 1};
    } else {  // a view where possible (zero-stride expanded gradients stay unmaterialised)
      t = t.reshape({N, K});
      args[j] = {t.data_ptr(), t.stride(0), t.stride(1)};
    }
    keep.push_back(std::move(t));
  }
  kernel(N, args, out.data_ptr(), compute);
  return half ? out.to(dtype) : out;
}

}  // namespace torchlie
