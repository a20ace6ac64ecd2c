// The CPU kernels of the element ops (csrc/rotation.h, csrc/group_ops.h) and their forward-mode derivatives
// (csrc/jet.h: JvpOp); the groups' are in cpu.cpp (csrc/cpu.h has the loops both use).
#include <torch/library.h>

#include "cpu.h"

namespace torchlie {

TORCH_LIBRARY_IMPL(torchlie, CPU, m) {
  TORCHLIE_ELEMENT_OPS1(TORCHLIE_IMPL_ELEMENT1, m, cpu::cpu_kernel)
  TORCHLIE_ELEMENT_OPS2(TORCHLIE_IMPL_ELEMENT2, m, cpu::cpu_kernel)
  TORCHLIE_VALUE_OPS(TORCHLIE_IMPL_VALUE, m, cpu::cpu_kernel)
  TORCHLIE_JVP_OPS1(TORCHLIE_IMPL_JVP1, m, cpu::cpu_kernel)
  TORCHLIE_JVP_OPS2(TORCHLIE_IMPL_JVP2, m, cpu::cpu_kernel)
}

}  // namespace torchlie
