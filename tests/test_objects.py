"""The object API (torchlie.SO2, SO3, SE2, SE3, Sim3): every method is its functional counterpart exactly, errors
name the call and both classes, batch behaviour follows tensors, and the classes are pytree nodes that
torch.compile (static and one dynamic graph), vmap, jacrev/grad, torch.export, deepcopy and pickle accept."""

import copy
import io
import itertools
import pickle

import pytest
import torch
import torch.utils._pytree as pytree
from torch._dynamo.backends.registry import lookup_backend

import torchlie as tl
from helpers import sample_tangent

pytestmark = pytest.mark.both_backends

CLASSES = [tl.SO2, tl.SO3, tl.SE2, tl.SE3, tl.Sim3]
IDS = ["SO2", "SO3", "SE2", "SE3", "Sim3"]
each_class = pytest.mark.parametrize("cls", CLASSES, ids=IDS)
SE_CLASSES = pytest.mark.parametrize("cls", [tl.SE2, tl.SE3], ids=["SE2", "SE3"])


def sample(cls, shape=(4,), seed=0, kind="random"):
    """An object of batch ``shape`` (float64) and its matrix."""
    X = cls.functional.exp(sample_tangent(cls.functional, shape, kind, seed=seed))
    return cls(X), X


def points(cls, shape=(4,), seed=0):
    return torch.randn(*shape, cls.point_dim, generator=torch.Generator().manual_seed(seed), dtype=torch.float64)


def tangent(cls, shape=(4,), seed=0):
    return sample_tangent(cls.functional, shape, "random", seed=seed)


def assert_object(obj, cls, matrix):
    assert type(obj) is cls
    assert torch.equal(obj.matrix, matrix)


@pytest.fixture(autouse=True)
def _fresh_dynamo():
    torch._dynamo.reset()
    yield
    torch._dynamo.reset()


# ------------------------------------------------------------------------------------------------
# every method equals its functional counterpart, bit for bit
# ------------------------------------------------------------------------------------------------
@each_class
@pytest.mark.parametrize("shape", [(), (5,), (2, 3)], ids=str)
def test_unary_methods_equal_functional(cls, shape):
    g = cls.functional
    X, M = sample(cls, shape, kind="near_pi")
    assert torch.equal(X.log(), g.log(M))
    assert_object(X.inverse(), cls, g.inverse(M))
    assert torch.equal(X.adjoint(), g.adjoint(M))
    assert torch.equal(X.check(), g.check(M)) and bool(X.check().all())
    assert torch.equal(X.check(atol=1e-30), g.check(M, 1e-30))


@each_class
def test_binary_methods_equal_functional(cls):
    g = cls.functional
    (X, A), (Y, B) = sample(cls, (4,), seed=1), sample(cls, (4,), seed=2, kind="near_pi")
    p, d = points(cls, (4,)), tangent(cls, (4,), seed=3)
    assert_object(X.compose(Y), cls, g.compose(A, B))
    assert_object(X @ Y, cls, g.compose(A, B))
    assert torch.equal(X.act(p), g.act(A, p))
    assert torch.equal(X @ p, g.act(A, p))
    assert torch.equal(X @ p[1], g.act(A, p[1]))  # broadcasting as the functional call does
    assert_object(X.plus(d), cls, g.plus(A, d))
    assert torch.equal(Y.minus(X), g.minus(B, A))
    assert_object(X.interpolate(Y, 0.3), cls, g.interpolate(A, B, 0.3))
    t = torch.rand(4, dtype=torch.float64)
    assert_object(X.interpolate(Y, t), cls, g.interpolate(A, B, t))


@each_class
def test_constructors_equal_functional(cls):
    g = cls.functional
    xi = tangent(cls, (3,))
    assert_object(cls.exp(xi), cls, g.exp(xi))
    assert_object(cls.identity(2, 3, dtype=torch.float64), cls, g.identity(2, 3, dtype=torch.float64))
    assert_object(cls.identity((2, 3)), cls, g.identity(2, 3))
    assert cls.identity().shape == () and cls.identity().dtype == torch.get_default_dtype()
    R = cls.rand(5, generator=torch.Generator().manual_seed(7), dtype=torch.float64)
    assert_object(R, cls, g.rand(5, generator=torch.Generator().manual_seed(7), dtype=torch.float64))
    _, M = sample(cls, (3,))
    assert cls(M).matrix is M  # the raw constructor wraps, never copies
    assert cls.from_matrix(M).matrix is M
    noisy = M + 1e-3
    assert_object(cls.from_matrix(noisy, project=True), cls, g.project(noisy))


@each_class
def test_static_jacobians_are_the_functional_ones(cls):
    g = cls.functional
    xi = tangent(cls, (3,))
    for fn in ("jac_right", "jac_left", "jac_right_inv", "jac_left_inv", "hat"):
        assert torch.equal(getattr(cls, fn)(xi), getattr(g, fn)(xi)), fn
        assert getattr(cls, fn) is getattr(g, fn)  # bound as static methods: no wrapper, the same docstring
    assert torch.equal(cls.vee(g.hat(xi)), g.vee(g.hat(xi)))
    X, _ = sample(cls, (3,))
    assert torch.equal(X.jac_right(xi), g.jac_right(xi))  # static: callable on an instance too


def test_quaternions_equal_functional():
    R, M = sample(tl.SO3, (5,), kind="near_pi")
    q = tl.so3.to_quaternion(M)
    assert torch.equal(R.to_quaternion(), q)
    assert_object(tl.SO3.from_quaternion(q), tl.SO3, tl.so3.from_quaternion(q))
    T, N = sample(tl.SE3, (5,), kind="near_pi")
    assert torch.equal(T.to_quaternion(), tl.so3.to_quaternion(N[..., :3, :3]))
    t = points(tl.SE3, (5,))
    T2 = tl.SE3.from_quaternion(q, t)
    assert torch.equal(T2.rotation().matrix, tl.so3.from_quaternion(q)) and torch.equal(T2.translation(), t)
    T0 = tl.SE3.from_quaternion(q)
    assert torch.equal(T0.translation(), torch.zeros_like(t)) and bool(T0.check().all())
    assert not hasattr(tl.SO2, "to_quaternion") and not hasattr(tl.SE2, "from_quaternion")


@SE_CLASSES
def test_rotation_translation_and_from_rt(cls):
    T, M = sample(cls, (4,))
    n = cls.point_dim
    R = T.rotation()
    assert_object(R, cls.rotation_class, M[..., :n, :n])
    assert torch.equal(T.translation(), M[..., :n, n])
    assert_object(cls.from_rt(R, T.translation()), cls, M)
    assert_object(cls.from_rt(R.matrix, T.translation()), cls, M)
    one = cls.from_rt(R[0], points(cls, (3, 1)))  # batch dims broadcast: () with (3, 1)
    assert one.shape == (3, 1) and bool(one.check().all())


def test_sim3_scale_rotation_and_translation():
    # Sim3 is not an SE class: its rotation() is block/s (a new tensor, not a view), and there is no from_rt
    X, M = sample(tl.Sim3, (4,))
    s = X.scale()
    assert s.shape == (4,)
    torch.testing.assert_close(s, tl.sim3.log(M)[..., 6].exp(), atol=1e-14, rtol=0)
    R = X.rotation()
    assert type(R) is tl.SO3 and bool(R.check().all())
    torch.testing.assert_close(s[..., None, None] * R.matrix, M[..., :3, :3], atol=1e-14, rtol=0)
    torch.testing.assert_close(R.matrix, tl.so3.exp(tl.sim3.log(M)[..., 3:6]), atol=1e-13, rtol=0)
    assert torch.equal(X.translation(), M[..., :3, 3]) and X.translation().data_ptr() == M[..., :3, 3].data_ptr()
    assert not isinstance(X, tl._objects.SEBase) and not hasattr(tl.Sim3, "from_rt")
    # SE(3) is the subgroup s = 1: an SE3 matrix is a Sim3 element (not the other way round, at s ≠ 1)
    T = tl.se3.rand(3, dtype=torch.float64)
    torch.testing.assert_close(tl.Sim3.from_matrix(T).scale(), torch.ones(3, dtype=torch.float64), atol=1e-15, rtol=0)
    want = r"torchlie\.SE3\.from_matrix: matrix is not a SE3 element \(flat batch indices \[0, 1, 2, 3\]\)"
    with pytest.raises(ValueError, match=want):
        tl.SE3.from_matrix(M)


@pytest.mark.parametrize("cls", [tl.SO2, tl.SO3], ids=["SO2", "SO3"])
def test_rotation_of_a_rotation_is_itself_and_it_has_no_translation(cls):
    X, _ = sample(cls)
    assert X.rotation() is X
    assert not hasattr(X, "translation") and not hasattr(cls, "from_rt")


def test_rotation_classes_and_dims():
    assert tl.SE2.rotation_class is tl.SO2 and tl.SE3.rotation_class is tl.SO3
    dims = [(c.tangent_dim, c.point_dim, c.matrix_dim) for c in CLASSES]
    assert dims == [(1, 2, 2), (3, 3, 3), (3, 2, 3), (6, 3, 4), (7, 3, 4)]
    assert [c.functional for c in CLASSES] == [tl.so2, tl.so3, tl.se2, tl.se3, tl.sim3]


def test_a_new_group_class_is_its_module_and_dims():
    class Rotation3(tl._objects.SOBase):  # as a new group's class is (Sim3 too): the module, the tangent and point dims
        __slots__ = ()
        functional = tl.so3
        tangent_dim = 3
        point_dim = 3

    xi = tangent(tl.SO3, (2,))
    X = Rotation3.exp(xi)
    assert_object(X, Rotation3, tl.so3.exp(xi))
    assert Rotation3.matrix_dim == 3 and Rotation3.jac_right is tl.so3.jac_right
    assert_object(pytree.tree_map(lambda t: t, X), Rotation3, X.matrix)
    assert torch.equal(X.minus(Rotation3.identity(2, dtype=torch.float64)), tl.so3.log(X.matrix))
    with pytest.raises(TypeError, match="tangent_dim 4 but torchlie.so3.DOF is 3"):
        type("Bad", (tl._objects.SOBase,), {"__slots__": (), "functional": tl.so3, "tangent_dim": 4, "point_dim": 3})


# ------------------------------------------------------------------------------------------------
# errors
# ------------------------------------------------------------------------------------------------
PAIRS = [(a, b) for a, b in itertools.permutations(CLASSES, 2)]


@pytest.mark.parametrize("A,B", PAIRS, ids=[f"{a.__name__}-{b.__name__}" for a, b in PAIRS])
def test_mixing_groups_raises_type_error_naming_both(A, B):
    X, _ = sample(A, (2,))
    Y, _ = sample(B, (2,))
    calls = {
        "compose": lambda: X @ Y, "compose ": lambda: X.compose(Y), "minus": lambda: X.minus(Y),
        "interpolate": lambda: X.interpolate(Y, 0.5), "act": lambda: X.act(Y), "plus": lambda: X.plus(Y),
        "__init__": lambda: A(Y),
    }
    for fn, call in calls.items():
        with pytest.raises(TypeError) as e:
            call()
        msg = str(e.value)
        assert f"{A.__name__}.{fn.strip()}" in msg and B.__name__ in msg, (fn, msg)


@each_class
def test_group_methods_take_objects_not_matrices(cls):
    X, M = sample(cls, (2,))
    for call in (lambda: X.compose(M), lambda: X.minus(M), lambda: X.interpolate(M, 0.5)):
        with pytest.raises(TypeError, match=rf"{cls.__name__}\.\w+: expected {cls.__name__} .*got Tensor"):
            call()
    with pytest.raises(TypeError, match="points go on the right"):
        points(cls, (2,)) @ X
    with pytest.raises(TypeError, match="unsupported operand"):
        X @ 2.0


@each_class
def test_raw_constructor_checks_type_and_trailing_shape_only(cls):
    n = cls.matrix_dim
    with pytest.raises(TypeError, match=rf"torchlie\.{cls.__name__}\.__init__: expected a torch\.Tensor"):
        cls([[1.0]])
    want = rf"torchlie\.{cls.__name__}\.__init__: matrix must have shape \(\.\.\., {n}, {n}\)"
    for bad in (torch.zeros(n, n + 1), torch.zeros(n), torch.zeros(())):
        with pytest.raises(ValueError, match=want):
            cls(bad)
    assert cls(torch.full((2, n, n), 5.0)).shape == (2,)  # no data read: not a member, accepted


def test_same_shape_other_group_passes_the_constructor_and_from_matrix_catches_it():
    R = tl.so3.rand(4, dtype=torch.float64)  # 3×3 like an SE(2) matrix
    assert tl.SE2(R).shape == (4,)
    want = r"torchlie\.SE2\.from_matrix: matrix is not a SE2 element \(flat batch indices \[0, 1, 2, 3\]\)"
    with pytest.raises(ValueError, match=want):
        tl.SE2.from_matrix(R)
    T = tl.se2.rand(3, dtype=torch.float64)
    with pytest.raises(ValueError, match=r"torchlie\.SO3\.from_matrix: .*indices \[0, 1, 2\]"):
        tl.SO3.from_matrix(T)


@each_class
def test_from_matrix_validates(cls):
    n = cls.matrix_dim
    _, M = sample(cls, (3,))
    with pytest.raises(TypeError, match=rf"torchlie\.{cls.__name__}\.from_matrix: .*floating dtype, got torch\.int64"):
        cls.from_matrix(M.long())
    with pytest.raises(TypeError, match=rf"torchlie\.{cls.__name__}\.from_matrix: expected a torch\.Tensor"):
        cls.from_matrix(M.tolist())
    want = rf"torchlie\.{cls.__name__}\.from_matrix: matrix must have shape \(\.\.\., {n}, {n}\)"
    with pytest.raises(ValueError, match=want):
        cls.from_matrix(M[..., :-1])
    bad = M.clone()
    bad[1] *= 2.0
    want = r"from_matrix: matrix is not a \w+ element \(flat batch indices \[1\]\); .*project=True"
    with pytest.raises(ValueError, match=want):
        cls.from_matrix(bad)
    assert bool(cls.from_matrix(bad, project=True).check().all())
    assert cls.from_matrix(torch.empty(2, n, n, device="meta")).shape == (2,)  # no data to check


@SE_CLASSES
def test_from_rt_validates(cls):
    n = cls.point_dim
    other = tl.SO3 if cls is tl.SE2 else tl.SO2
    R, t = tl.so3.rand(2) if n == 3 else tl.so2.rand(2), torch.zeros(2, n)
    want = rf"{cls.__name__}\.from_rt: expected R as a tensor or a {cls.rotation_class.__name__}, got {other.__name__}"
    with pytest.raises(TypeError, match=want):
        cls.from_rt(other.identity(2), t)
    with pytest.raises(TypeError, match=rf"{cls.__name__}\.from_rt: expected t as a tensor .*got SO"):
        cls.from_rt(R, cls.rotation_class(R))
    with pytest.raises(ValueError, match=rf"{cls.__name__}\.from_rt: R must have shape"):
        cls.from_rt(R[..., :-1], t)
    with pytest.raises(ValueError, match=rf"{cls.__name__}\.from_rt: t must have shape"):
        cls.from_rt(R, t[..., :-1])
    with pytest.raises(TypeError, match=rf"{cls.__name__}\.from_rt: R and t must have one real floating dtype"):
        cls.from_rt(R, t.double())
    with pytest.raises(ValueError, match=rf"{cls.__name__}\.from_rt: batch shapes \(2,\) and \(3,\) do not broadcast"):
        cls.from_rt(R, torch.zeros(3, n))


@each_class
def test_functional_errors_come_through_naming_the_functional_call(cls):
    X, _ = sample(cls, (2,))
    g = cls.functional.__name__.split(".")[-1]
    with pytest.raises(ValueError, match=rf"torchlie\.{g}\.act: p must have shape"):
        X.act(torch.zeros(2, cls.point_dim + 1, dtype=torch.float64))
    with pytest.raises(TypeError, match=rf"torchlie\.{g}\.compose: inputs must have one dtype"):
        X @ X.to(torch.float32)
    with pytest.raises(ValueError, match=rf"torchlie\.{g}\.exp: omega|torchlie\.{g}\.exp: \w+ must have shape"):
        cls.exp(torch.zeros(2, cls.tangent_dim + 1))


# ------------------------------------------------------------------------------------------------
# batch behaviour
# ------------------------------------------------------------------------------------------------
@each_class
def test_shape_len_indexing_iteration(cls):
    X, M = sample(cls, (4, 3))
    assert X.shape == (4, 3) and len(X) == 4 and X.dtype == torch.float64 and X.device == M.device
    mask = torch.tensor([True, False, True, False])
    cases = [(1, M[1]), (-1, M[3]), (slice(1, 3), M[1:3]), ((1, 2), M[1, 2]), ((..., 0), M[:, 0]),
             ((None, 1), M[None, 1]), (torch.tensor([0, 2]), M[[0, 2]]), ([0, 3], M[[0, 3]]), (mask, M[mask]),
             ((), M), (..., M)]
    for index, ref in cases:
        assert_object(X[index], cls, ref)
    assert [Xi.shape for Xi in X] == [(3,)] * 4 and all(torch.equal(Xi.matrix, M[i]) for i, Xi in enumerate(X))
    with pytest.raises(IndexError):
        X[0, 0, 0]  # the matrix dims are not indexable through the object
    E = X[0, 0]
    assert E.shape == ()
    with pytest.raises(TypeError, match="len"):
        len(E)
    with pytest.raises(TypeError, match="iteration"):
        iter(E)
    with pytest.raises(IndexError):
        E[0]
    assert bool(E) and bool(X[:0]) and len(X[:0]) == 0


@each_class
def test_reshape_to_detach_clone_requires_grad(cls):
    X, M = sample(cls, (4, 3))
    n = cls.matrix_dim
    assert_object(X.reshape(12), cls, M.reshape(12, n, n))
    assert_object(X.reshape(2, -1), cls, M.reshape(2, 6, n, n))
    assert_object(X.reshape((3, 4)), cls, M.reshape(3, 4, n, n))
    assert X[:1, :1].reshape(()).shape == ()
    with pytest.raises(TypeError, match="reshape: batch sizes must be ints"):
        X.reshape(2.0, 6)
    assert X.to(torch.float64) is X
    Y = X.to(torch.float32)
    assert_object(Y, cls, M.float())
    assert X.to("cpu", torch.float32).dtype == torch.float32
    with pytest.raises(TypeError, match=rf"{cls.__name__}\.to: dtype must be real floating, got torch.int32"):
        X.to(torch.int32)
    C = X.clone()
    assert type(C) is cls and torch.equal(C.matrix, M) and C.matrix.data_ptr() != M.data_ptr()
    L = X.clone().requires_grad_()
    assert L.requires_grad and L.matrix.is_leaf
    D = L.inverse().detach()
    assert type(D) is cls and not D.requires_grad
    assert L.requires_grad_(False) is L and not L.requires_grad


@each_class
def test_repr_is_short_and_equality_is_identity(cls):
    X, _ = sample(cls, (5,))
    assert repr(X) == f"{cls.__name__}(shape=(5,), dtype=torch.float64)"
    assert repr(X.clone().requires_grad_()) == f"{cls.__name__}(shape=(5,), dtype=torch.float64, requires_grad=True)"
    assert X == X and X != X.clone()  # == is Python's identity, not elementwise
    assert not hasattr(X, "__dict__")  # __slots__: construction allocates no instance dict
    with pytest.raises(AttributeError):
        X.other = 1


# ------------------------------------------------------------------------------------------------
# pytree, copies, pickling
# ------------------------------------------------------------------------------------------------
@each_class
def test_pytree_round_trip(cls):
    X, M = sample(cls, (3,))
    leaves, spec = pytree.tree_flatten(X)
    assert len(leaves) == 1 and leaves[0] is M
    assert_object(pytree.tree_unflatten(leaves, spec), cls, M)
    tree = {"a": [X, X.inverse()], "b": (points(cls, (3,)),)}
    leaves, spec = pytree.tree_flatten(tree)
    assert len(leaves) == 3
    back = pytree.tree_unflatten(leaves, spec)
    assert_object(back["a"][0], cls, M)
    assert type(back["a"][1]) is cls
    doubled = pytree.tree_map(lambda t: 2 * t, X)
    assert_object(doubled, cls, 2 * M)
    (path, leaf), = pytree.tree_flatten_with_path(X)[0]
    assert leaf is M and pytree.keystr(path) == ".matrix"
    spec = pytree.tree_structure([X])
    assert pytree.treespec_loads(pytree.treespec_dumps(spec)) == spec
    assert f'"torchlie.{cls.__name__}"' in pytree.treespec_dumps(spec)


@each_class
def test_deepcopy_pickle_and_torch_save(cls):
    X, M = sample(cls, (3,))
    for Y in (copy.deepcopy(X), pickle.loads(pickle.dumps(X)), copy.copy(X)):
        assert type(Y) is cls and torch.equal(Y.matrix, M)
    assert copy.deepcopy(X).matrix.data_ptr() != M.data_ptr()
    buf = io.BytesIO()
    torch.save({"X": X}, buf)
    buf.seek(0)
    Y = torch.load(buf)  # weights_only=True, the default: the classes are registered safe globals
    assert_object(Y["X"], cls, M)


# ------------------------------------------------------------------------------------------------
# autograd, torch.func
# ------------------------------------------------------------------------------------------------
@each_class
def test_autograd_through_objects_equals_functional(cls):
    g = cls.functional
    xi = tangent(cls, (3,)).requires_grad_()
    Y, B = sample(cls, (3,), seed=5)
    p = points(cls, (3,))
    loss = (cls.exp(xi) @ Y).log().square().sum() + (cls.exp(xi) @ p).sum()
    ref = g.log(g.compose(g.exp(xi), B)).square().sum() + g.act(g.exp(xi), p).sum()
    (grad,), (ref_grad,) = torch.autograd.grad(loss, xi), torch.autograd.grad(ref, xi)
    assert torch.equal(loss, ref) and torch.equal(grad, ref_grad)


@each_class
def test_vmap_objects_in_and_out(cls):
    g = cls.functional
    (X, A), (Y, B) = sample(cls, (5,), seed=1), sample(cls, (5,), seed=2)
    p = points(cls, (5,))

    def f(X, Y, p):
        Z = X.compose(Y)
        return Z, Z.log(), Z.act(p)

    def f_ref(A, B, p):
        C = g.compose(A, B)
        return C, g.log(C), g.act(C, p)

    Z, w, q = torch.func.vmap(f)(X, Y, p)
    C, w_ref, q_ref = torch.func.vmap(f_ref)(A, B, p)
    assert_object(Z, cls, C)
    assert torch.equal(w, w_ref) and torch.equal(q, q_ref)
    Z0, w0, _ = torch.func.vmap(f, in_dims=(0, None, 0))(X, Y[0], p)  # an unbatched object
    assert_object(Z0, cls, torch.func.vmap(f_ref, in_dims=(0, None, 0))(A, B[0], p)[0])
    assert torch.equal(torch.func.vmap(lambda X: X.matrix.sum())(X), A.sum((-1, -2)))


@each_class
def test_jacrev_and_grad_with_objects(cls):
    g = cls.functional
    X, A = sample(cls, (), seed=3)
    J = torch.func.jacrev(lambda X: X.log())(X)  # the Jacobian w.r.t. an object comes back as that class
    assert_object(J, cls, torch.func.jacrev(g.log)(A))
    assert J.matrix.shape == (cls.tangent_dim, cls.matrix_dim, cls.matrix_dim)
    G = torch.func.grad(lambda X: X.log().square().sum())(X)
    assert_object(G, cls, torch.func.grad(lambda A: g.log(A).square().sum())(A))
    xi = tangent(cls, ())
    assert_object(torch.func.jacrev(cls.exp)(xi), cls, torch.func.jacrev(g.exp)(xi))  # an object out
    Y, B = sample(cls, (), seed=4)
    G_X, G_Y = torch.func.grad(lambda X, Y: X.minus(Y).square().sum(), argnums=(0, 1))(X, Y)
    ref = torch.func.grad(lambda A, B: g.minus(A, B).square().sum(), argnums=(0, 1))(A, B)
    assert_object(G_X, cls, ref[0])
    assert_object(G_Y, cls, ref[1])


# ------------------------------------------------------------------------------------------------
# torch.compile
# ------------------------------------------------------------------------------------------------
class GraphCounter:
    def __init__(self, backend="eager"):
        self.inner, self.graphs = lookup_backend(backend), 0

    def __call__(self, gm, example_inputs):
        self.graphs += 1
        return self.inner(gm, example_inputs)


def _everything(cls):
    """A function of objects returning objects, through the methods (minus and interpolate: the static test;
    compose/act, not ``@``, under fullgraph: a Dynamo limitation, see test_matmul_operator_under_fullgraph)."""

    def fn(X, Y, xi, p):
        Z = X.compose(Y).plus(xi)
        out = [Z, Z.inverse(), Z[1:], Z.reshape(1, -1), cls.exp(xi), cls.identity(X.shape, dtype=X.dtype),
               cls(Z.matrix)]
        tensors = [Z.log(), Z.act(p), Z.adjoint(), Z.check()]  # the static Jacobians are the functional ones
        if issubclass(cls, tl._objects.SEBase):
            R = Z.rotation()
            out += [R, cls.from_rt(R, Z.translation())]
        if hasattr(cls, "scale"):  # Sim3: rotation() divides the block by the scale
            out.append(Z.rotation())
            tensors += [Z.scale(), Z.translation()]
        if hasattr(cls, "to_quaternion"):
            q = Z.to_quaternion()
            out.append(cls.from_quaternion(q))
        return out, tensors

    return fn


def _assert_same(out, ref):
    objs, tensors = out
    ref_objs, ref_tensors = ref
    assert [type(o) for o in objs] == [type(o) for o in ref_objs]
    for a, b in zip(objs + tensors, ref_objs + ref_tensors):
        a = a.matrix if isinstance(a, tl._objects.LieGroup) else a
        b = b.matrix if isinstance(b, tl._objects.LieGroup) else b
        assert a.shape == b.shape and torch.allclose(a, b, atol=1e-12, rtol=0), (a - b).abs().max()


def _args(cls, n, seed=0):
    X, Y = sample(cls, (n,), seed)[0], sample(cls, (n,), seed + 1, "near_pi")[0]
    return X, Y, tangent(cls, (n,), seed + 2), points(cls, (n,), seed + 3)


@each_class
def test_compile_fullgraph_static_objects_in_and_out(cls):
    def fn(X, Y, xi, p):  # the dynamic test below goes through the other methods
        Z = X.compose(Y)
        return [Z, X.interpolate(Y, 0.25)], [Z.minus(X)]

    counter = GraphCounter()
    compiled = torch.compile(fn, fullgraph=True, dynamic=False, backend=counter)
    args = _args(cls, 5)
    _assert_same(compiled(*args), fn(*args))
    assert counter.graphs == 1


@each_class
def test_compile_fullgraph_dynamic_one_graph_for_several_batch_sizes(cls):
    fn = _everything(cls)
    counter = GraphCounter()
    compiled = torch.compile(fn, fullgraph=True, dynamic=True, backend=counter)
    with torch._dynamo.config.patch(error_on_recompile=True):
        for n in (5, 7, 10):
            args = _args(cls, n, seed=n)
            _assert_same(compiled(*args), fn(*args))
    assert counter.graphs == 1


def test_compile_backward_through_objects_aot_eager():
    def loss(X, xi, p):
        Z = X.plus(xi)
        return Z.log().square().sum() + Z.act(p).sum() + Z.inverse().matrix.sum()

    X, _ = sample(tl.SE3, (5,), kind="near_pi")
    xi, p = tangent(tl.SE3, (5,)).requires_grad_(), points(tl.SE3, (5,))
    out = torch.compile(loss, fullgraph=True, backend="aot_eager")(X, xi, p)
    ref = loss(X, xi, p)
    (grad,), (ref_grad,) = torch.autograd.grad(out, xi), torch.autograd.grad(ref, xi)
    assert torch.allclose(out, ref, atol=1e-12) and torch.allclose(grad, ref_grad, atol=1e-12)


@pytest.mark.xfail(raises=torch._dynamo.exc.Unsupported, strict=True,
                   reason="torch 2.13's Dynamo traces no operator.matmul on user-defined objects (no "
                          "nb_matrix_multiply slot, pytorch/pytorch#189585): inside a fullgraph region write "
                          "X.compose(Y) / X.act(p); a pass of this test means the README limitation can go")
def test_matmul_operator_under_fullgraph():
    X, Y = tl.SO3.rand(3), tl.SO3.rand(3)
    torch.compile(lambda X, Y: (X @ Y).matrix, fullgraph=True, backend="eager")(X, Y)


def test_matmul_operator_compiles_with_a_graph_break():
    (X, A), (Y, B) = sample(tl.SO3, (3,)), sample(tl.SO3, (3,), seed=1)
    p = points(tl.SO3, (3,))
    out = torch.compile(lambda X, Y, p: ((X @ Y).matrix, X @ p), backend="eager")(X, Y, p)
    assert torch.allclose(out[0], tl.so3.compose(A, B), atol=1e-12)
    assert torch.allclose(out[1], tl.so3.act(A, p), atol=1e-12)


# ------------------------------------------------------------------------------------------------
# torch.export
# ------------------------------------------------------------------------------------------------
class _Tensors(torch.nn.Module):
    """Tensors in and out, objects built inside."""

    def __init__(self, cls):
        super().__init__()
        self.cls = cls

    def forward(self, xi, M, p):
        Z = self.cls.exp(xi).compose(self.cls(M))
        return Z.matrix, Z.log(), Z.act(p), Z.inverse().matrix


class _Objects(torch.nn.Module):
    """Objects in and out (pytree nodes)."""

    def forward(self, X, p):
        Y = X.inverse()
        return Y, Y.act(p)


@each_class
def test_export_tensors_in_and_out_dynamic_batch(cls):
    batch = torch.export.Dim("batch")
    make = lambda n: (tangent(cls, (n,), n), sample(cls, (n,), n + 1)[1], points(cls, (n,), n + 2))  # noqa: E731
    ep = torch.export.export(_Tensors(cls), make(5), dynamic_shapes=tuple({0: batch} for _ in range(3)))
    program = ep.module()
    for n in (7, 12):
        args = make(n)
        for a, b in zip(program(*args), _Tensors(cls)(*args)):
            assert torch.allclose(a, b, atol=1e-12, rtol=0)


def test_export_objects_in_and_out_save_and_load():
    batch = torch.export.Dim("batch")
    X, p = sample(tl.SE3, (5,))[0], points(tl.SE3, (5,))
    ep = torch.export.export(_Objects(), (X, p), dynamic_shapes=([{0: batch}], {0: batch}))
    buf = io.BytesIO()
    torch.export.save(ep, buf)
    buf.seek(0)
    loaded = torch.export.load(buf)
    X7, p7 = sample(tl.SE3, (7,), seed=7)[0], points(tl.SE3, (7,), seed=7)
    for program in (ep.module(), loaded.module()):
        Y, q = program(X7, p7)
        assert type(Y) is tl.SE3 and torch.allclose(Y.matrix, X7.inverse().matrix, atol=1e-12)
        assert torch.allclose(q, X7.inverse().act(p7), atol=1e-12)
