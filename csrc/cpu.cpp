// The CPU kernels of every group's ops (exp, log, their backward and forward-mode derivatives) and of the
// losses' reductions; the element ops' are in cpu_element.cpp (csrc/cpu.h has the loops both use).
#include <torch/library.h>

#include "cpu.h"

namespace torchlie {

TORCH_LIBRARY_IMPL(torchlie, CPU, m) {
  TORCHLIE_GROUPS(TORCHLIE_IMPL_GROUP, m, cpu::cpu_kernel)
  TORCHLIE_LOSS_OPS(TORCHLIE_IMPL_LOSS, m, cpu::cpu_kernel)
}

}  // namespace torchlie
