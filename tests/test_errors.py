"""Bad input: clear errors naming the function, the expected and the received shape; set_checks."""

import pytest
import torch

import torchlie as tl
from helpers import each_group, name


@each_group()
def test_wrong_trailing_shape(g):
    n = name(g)
    bad = torch.zeros(4, g.DOF + 1, dtype=torch.float64)
    with pytest.raises(ValueError, match=rf"torchlie\.{n}\.exp: xi|torchlie\.{n}\.exp: omega|torchlie\.{n}\.exp: theta"):
        g.exp(bad)
    with pytest.raises(ValueError, match=r"must have shape \(\.\.\., \d+\), got \(4, \d+\)"):
        g.jac_right(bad)
    m = g.MATRIX_SHAPE[0]
    with pytest.raises(ValueError, match=rf"torchlie\.{n}\.log: .* must have shape \(\.\.\., {m}, {m}\), got \(2, {m + 1}, {m + 1}\)"):
        g.log(torch.zeros(2, m + 1, m + 1, dtype=torch.float64))
    with pytest.raises(ValueError, match=rf"{n}\.log"):
        g.log(torch.zeros(m, dtype=torch.float64))
    with pytest.raises(ValueError, match=rf"{n}\.act: p"):
        g.act(g.identity(dtype=torch.float64), torch.zeros(5, dtype=torch.float64))


@pytest.mark.parametrize("dtype", [torch.int64, torch.bool, torch.complex64])
@each_group()
def test_bad_dtype(g, dtype):
    with pytest.raises(TypeError, match=rf"torchlie\.{name(g)}\.exp: .* real floating dtype .* got {dtype}"):
        g.exp(torch.zeros(3, g.DOF, dtype=dtype))
    m = g.MATRIX_SHAPE[0]
    with pytest.raises(TypeError, match=rf"{name(g)}\.log"):
        g.log(torch.zeros(m, m, dtype=dtype))


@each_group()
def test_not_a_tensor(g):
    with pytest.raises(TypeError, match="must be a torch.Tensor, got list"):
        g.exp([0.0] * g.DOF)


@each_group()
def test_non_broadcastable_batches(g):
    X = g.rand(3, dtype=torch.float64)
    Y = g.rand(4, dtype=torch.float64)
    with pytest.raises(ValueError, match=rf"torchlie\.{name(g)}\.compose: batch shapes \(3,\), \(4,\) do not broadcast"):
        g.compose(X, Y)
    k = g.MATRIX_SHAPE[0] - (1 if name(g).startswith("se") else 0)
    with pytest.raises(ValueError, match=rf"{name(g)}\.act: batch shapes"):
        g.act(X, torch.zeros(4, k, dtype=torch.float64))


@each_group()
def test_set_checks_validates_group_elements(g):
    X = g.rand(3, dtype=torch.float64)
    bad = X.clone()
    bad[1] *= 2.0
    assert not tl.get_checks()
    g.log(bad)  # off by default: no data-dependent check
    tl.set_checks(True)
    try:
        assert tl.get_checks()
        with pytest.raises(ValueError, match=rf"torchlie\.{name(g)}\.log: R? ?.*is not .*flat batch indices \[1\]"):
            g.log(bad)
        with pytest.raises(ValueError, match=r"compose"):
            g.compose(X, bad)
        g.log(X)  # valid input passes
    finally:
        tl.set_checks(False)
