"""torch.export with a dynamic batch dimension: every public function exports once (no specialisation of
the batch, which export reports as "Constraints violated") and the program gives eager results at other
batch sizes, under both backends."""

import pytest
import torch

import public_api as api
from helpers import GROUP_IDS, GROUPS, has_cpp_kernels

BACKENDS = ["cpp", "python"]


class _Module(torch.nn.Module):
    def __init__(self, fn):
        super().__init__()
        self.fn = fn

    def forward(self, *args):
        return tuple(self.fn(*args))


@pytest.mark.parametrize("torchlie_backend", BACKENDS, indirect=True)
@pytest.mark.parametrize("case_id", api.CASE_IDS)
def test_export_with_dynamic_batch(case_id, torchlie_backend):
    if case_id == "linalg" and torchlie_backend == "cpp":
        pytest.skip("torchlie.linalg does not depend on the backend")
    c = api.case(case_id, torchlie_backend)  # under "cpp", cut to what differs by backend (api._maps_fn)
    args = c.make(5)
    batch = torch.export.Dim("batch")
    ep = torch.export.export(_Module(c.fn), args, dynamic_shapes=(tuple({0: batch} for _ in args),))
    targets = {str(node.target) for node in ep.graph.nodes if node.op == "call_function"}
    if case_id in GROUP_IDS:  # exp and log are the C++ ops under the C++ backend (for a group with kernels), the
        # Python formulas otherwise
        cpp = torchlie_backend == "cpp" and has_cpp_kernels(GROUPS[GROUP_IDS.index(case_id)])
        assert any(t.startswith("torchlie.") for t in targets) == cpp, sorted(targets)
    program = ep.module()
    for n in (7, 12):
        inputs = c.make(n)
        api.assert_same(list(program(*inputs)), c.fn(*inputs))
