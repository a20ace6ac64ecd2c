"""Marks torchlie's ``constant_result`` functions with ``torch.compiler.assume_constant_result``.

Imported on the first call of one of them under ``torch.compile`` (see ``_common.constant_result``), never
by ``import torchlie``: marking imports ``torch._dynamo``.
"""

import torch

from ._common import CONSTANT_RESULT

for _fn in CONSTANT_RESULT:
    torch.compiler.assume_constant_result(_fn)
