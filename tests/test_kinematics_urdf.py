"""ForwardKinematics.from_urdf: exact float64 offsets (against a direct evaluation of the URDF's formulas),
mimic joints (against pytorch-kinematics with the mimicked joints filled in), and its errors."""

import math
import os
import re

import pytest
import torch

pk = pytest.importorskip("pytorch_kinematics", reason="pytorch-kinematics is a test extra")
pybullet_data = pytest.importorskip("pybullet_data", reason="pybullet is a test extra")

import torchlie as tl  # noqa: E402
from torchlie import kinematics as kin  # noqa: E402
from test_kinematics import D, MODELS, random_q, urdf_bytes  # noqa: E402

pytestmark = pytest.mark.both_backends
PANDA = os.path.join(D, "franka_panda/panda.urdf")
XARM_GRIPPER = os.path.join(D, "xarm/xarm6_with_gripper.urdf")


def _direct_fk(robot, link, q_of):
    """The URDF's formulas evaluated directly in float64, root to ``link``: T = Π origin(xyz, rpy)·motion(q),
    a revolute motion from its unit quaternion (cos q/2, sin q/2·axis), not from torchlie's closed forms
    (nor torch.linalg.matrix_exp, which is off by ~1e-10 in float64 at angles near 0.04 on the CPU)."""
    child_of = {j.child: j for j in robot.joints}
    path = []
    while link in child_of:
        path.append(child_of[link])
        link = child_of[link].parent
    T = torch.eye(4, dtype=torch.float64)
    for j in reversed(path):
        x, y, z = j.origin.xyz if j.origin is not None and j.origin.xyz else (0.0, 0.0, 0.0)
        r, p, w = j.origin.rpy if j.origin is not None and j.origin.rpy else (0.0, 0.0, 0.0)
        Rx = torch.tensor([[1, 0, 0], [0, math.cos(r), -math.sin(r)], [0, math.sin(r), math.cos(r)]], dtype=torch.float64)
        Ry = torch.tensor([[math.cos(p), 0, math.sin(p)], [0, 1, 0], [-math.sin(p), 0, math.cos(p)]], dtype=torch.float64)
        Rz = torch.tensor([[math.cos(w), -math.sin(w), 0], [math.sin(w), math.cos(w), 0], [0, 0, 1]], dtype=torch.float64)
        S = torch.eye(4, dtype=torch.float64)
        S[:3, :3], S[:3, 3] = Rz @ Ry @ Rx, torch.tensor([x, y, z], dtype=torch.float64)
        motion = torch.eye(4, dtype=torch.float64)
        if j.type != "fixed":
            ax = [float(v) for v in (j.axis or [1.0, 0.0, 0.0])]
            norm = math.sqrt(sum(v * v for v in ax))
            a, b, c = (v / norm for v in ax)
            if j.type in ("revolute", "continuous"):
                h = 0.5 * q_of(j.name)
                qw, qx, qy, qz = math.cos(h), a * math.sin(h), b * math.sin(h), c * math.sin(h)
                motion[:3, :3] = torch.tensor([
                    [1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qz * qw), 2 * (qx * qz + qy * qw)],
                    [2 * (qx * qy + qz * qw), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qx * qw)],
                    [2 * (qx * qz - qy * qw), 2 * (qy * qz + qx * qw), 1 - 2 * (qx * qx + qy * qy)],
                ], dtype=torch.float64)
            else:
                motion[:3, 3] = torch.tensor([a, b, c], dtype=torch.float64) * q_of(j.name)
        T = T @ S @ motion
    return T


def _values(fk, q_row):
    """Every movable joint's value from one configuration of the independent joints (mimics by their tags)."""
    values = dict(zip(fk.joint_names, q_row.tolist()))

    def value(name):
        if name not in values:
            master, m, o = fk.mimic[name]
            values[name] = m * value(master) + o
        return values[name]

    return value


def _robot(path):
    from pytorch_kinematics.urdf_parser_py.urdf import URDF

    return URDF.from_xml_string(kin._read_urdf(path))


@pytest.mark.parametrize("model", ["iiwa", "panda", "xarm6"])
def test_float64_from_urdf_is_exact_to_rounding(model):
    path = os.path.join(D, MODELS[model][0])
    fk = kin.ForwardKinematics.from_urdf(path, dtype=torch.float64)
    robot = _robot(path)
    q = random_q(fk, 3, seed=1)
    T = fk(q)
    worst = 0.0
    for b in range(3):
        value = _values(fk, q[b])
        for f, name in enumerate(fk.frame_names):
            ref = _direct_fk(robot, name, value)
            worst = max(worst, (T[b, f] - ref).abs().max().item())
    assert worst <= 4e-15, worst
    # the model built from pk's chain (float32-parsed offsets) is off by ~1e-7: the reason for from_urdf
    from_chain = kin.ForwardKinematics(pk.build_chain_from_urdf(urdf_bytes(model)).to(dtype=torch.float64))
    assert from_chain.frame_names == fk.frame_names and from_chain.joint_names == fk.all_joint_names


@pytest.mark.parametrize("path, n_mimic", [(PANDA, 1), (XARM_GRIPPER, 5)], ids=["panda", "xarm6_gripper"])
def test_mimic_joints_follow_their_master_in_fk_gradients_and_jacobians(path, n_mimic):
    fk = kin.ForwardKinematics.from_urdf(path, dtype=torch.float64)
    assert len(fk.mimic) == n_mimic and len(fk.all_joint_names) == fk.n_joints + n_mimic
    assert not set(fk.mimic) & set(fk.joint_names)
    # the full model (every movable joint an input: the same file without its <mimic> tags), fed the mimicked values
    full = kin.ForwardKinematics.from_urdf(re.sub(rb"<mimic[^>]*/>", b"", kin._read_urdf(path)), dtype=torch.float64)
    assert not full.mimic and full.joint_names == fk.all_joint_names
    q = random_q(fk, 4, seed=2)

    def expand(q):
        cols = []
        for name in full.joint_names:
            k, a = name, None
            if name in fk.mimic:
                master, m, o = fk.mimic[name]
                while master in fk.mimic:  # a mimic of a mimic
                    m2, o2 = fk.mimic[master][1:]
                    m, o, master = m * m2, m * o2 + o, fk.mimic[master][0]
                cols.append(m * q[..., fk.joint_names.index(master)] + o)
            else:
                cols.append(q[..., fk.joint_names.index(name)])
        return torch.stack(cols, -1)

    assert torch.allclose(fk(q), full(expand(q)), atol=1e-14)
    W = torch.randn_like(fk(q))
    x = q.clone().requires_grad_()
    (g,) = torch.autograd.grad((fk(x) * W).sum(), x)
    y = q.clone().requires_grad_()
    (g_ref,) = torch.autograd.grad((full(expand(y)) * W).sum(), y)
    assert torch.allclose(g, g_ref, atol=1e-12)
    for frame in (fk.frame_names[-1], fk.frame_names[-2]):
        for kind in ("space", "body", "pk"):
            J = fk.jacobian(q, frame, kind)
            # the chain rule: a master's column is the sum of its own and its mimics', times the multipliers
            J_full = full.jacobian(expand(q), frame, kind)
            ref = torch.zeros_like(J)
            for k, name in enumerate(full.joint_names):
                master, m = name, 1.0
                while master in fk.mimic:
                    m, master = m * fk.mimic[master][1], fk.mimic[master][0]
                ref[..., fk.joint_names.index(master)] += m * J_full[..., k]
            assert J.shape == (4, 6, fk.n_joints) and torch.allclose(J, ref, atol=1e-13)


def test_end_link_keeps_the_serial_chain():
    fk = kin.ForwardKinematics.from_urdf(PANDA, end_link="panda_hand", dtype=torch.float64)
    sc = pk.build_serial_chain_from_urdf(urdf_bytes("panda"), "panda_hand").to(dtype=torch.float64)
    assert fk.frame_names == kin.ForwardKinematics(sc).frame_names and fk.n_joints == 7 and not fk.mimic
    q = random_q(fk, 2, seed=4)
    assert torch.allclose(fk(q, frames=["panda_hand"]), kin.ForwardKinematics(sc)(q, frames=["panda_hand"]), atol=1e-6)


def test_ik_with_mimic_joints_reaches_the_targets():
    fk = kin.ForwardKinematics.from_urdf(PANDA, dtype=torch.float64)
    q_true = random_q(fk, 20, seed=3)
    T = fk(q_true, frames=["panda_hand"])[:, 0]
    res = kin.solve_ik(fk, T, frame="panda_hand", generator=torch.Generator().manual_seed(0))
    assert res.q.shape == (20, fk.n_joints) and res.converged.float().mean() >= 0.95


MIMIC = """<robot name="m">
  <link name="base"/><link name="a"/><link name="b"/><link name="c"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="a"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <joint name="j2" type="revolute"><parent link="a"/><child link="b"/><origin xyz="0.1 0 0" rpy="0.3 0.2 0.1"/>
    <axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/>
    <mimic joint="{master}" multiplier="-2" offset="0.5"/></joint>
  <joint name="j3" type="prismatic"><parent link="b"/><child link="c"/><origin xyz="0 0.2 0"/><axis xyz="1 0 0"/>
    <limit lower="0" upper="0.1" effort="1" velocity="1"/>{mimic3}</joint>
</robot>"""


def test_mimic_tags_inline_and_their_errors():
    fk = kin.ForwardKinematics.from_urdf(MIMIC.format(master="j1", mimic3=""), dtype=torch.float64)
    assert fk.joint_names == ["j1", "j3"] and fk.all_joint_names == ["j1", "j2", "j3"]
    assert fk.mimic == {"j2": ("j1", -2.0, 0.5)}
    assert torch.equal(fk.lower, torch.tensor([-1.0, 0.0], dtype=torch.float64))
    q = torch.tensor([[0.3, 0.05]], dtype=torch.float64)
    robot = _robot(MIMIC.format(master="j1", mimic3=""))
    values = {"j1": 0.3, "j2": -2 * 0.3 + 0.5, "j3": 0.05}
    assert torch.allclose(fk(q, frames=["c"])[0, 0], _direct_fk(robot, "c", values.get), atol=1e-15)
    with pytest.raises(ValueError, match=r"from_urdf: joint 'j2' has <mimic joint='nope'>, which is not a movable"):
        kin.ForwardKinematics.from_urdf(MIMIC.format(master="nope", mimic3=""))
    with pytest.raises(ValueError, match=r"from_urdf: the <mimic> tags form a cycle: j2 -> j3 -> j2"):
        kin.ForwardKinematics.from_urdf(MIMIC.format(master="j3", mimic3='<mimic joint="j2"/>'))
    with pytest.raises(ValueError, match=r"from_urdf: urdf must be a URDF file's path or its text; no file"):
        kin.ForwardKinematics.from_urdf("/no/such/robot.urdf")
    with pytest.raises(ValueError, match=r"from_urdf: urdf must be a path, str or bytes, got int"):
        kin.ForwardKinematics.from_urdf(3)
    with pytest.raises(ValueError, match=r"q must have shape \(\.\.\., 2\) for the joints \['j1', 'j3'\]"):
        fk(torch.zeros(1, 3, dtype=torch.float64))


def test_what_fk_does_not_read_cannot_fail_the_parse():
    """Geometry pk's parser rejects, blocks FK has no use for, an XML declaration lxml rejects after blank
    lines, and a trailing NUL (all found in pybullet_data's files): the model is the clean file's, exactly."""
    messy = MIMIC.replace('<link name="a"/>', '<link name="a"><visual><geometry><cdf filename="x"/></geometry>'
                          '</visual><collision><geometry><plane normal="0 0 1"/></geometry></collision>'
                          '<inertial><mass value="1"/></inertial><contact/></link>')
    messy = ("\n\n<?xml version=\"0.0\" ?>\n" + messy.replace("</robot>", "<gazebo/><material name='w'/></robot>")
             + "\n\x00").format(master="j1", mimic3="")
    clean = MIMIC.format(master="j1", mimic3="")
    fk, ref = (kin.ForwardKinematics.from_urdf(text, dtype=torch.float64) for text in (messy, clean))
    assert fk.frame_names == ref.frame_names and fk.mimic == ref.mimic
    q = torch.tensor([[0.3, 0.05], [-0.7, 0.01]], dtype=torch.float64)
    assert torch.equal(fk(q), ref(q))
    with pytest.raises(ValueError, match=r"from_urdf: the URDF is not well-formed XML"):
        kin.ForwardKinematics.from_urdf(clean.replace("</robot>", "</link></robot>"))
    with pytest.raises(ValueError, match=r"from_urdf: the text has no <robot> element"):
        kin.ForwardKinematics.from_urdf(b"<model/>")


@pytest.mark.parametrize("urdf", [
    '<robot name="r"><link name="only"><visual><geometry><sphere radius="1"/></geometry></visual></link></robot>',
    '<robot name="r"><link name="world"/><link name="base"/><joint name="w" type="fixed"><parent link="world"/>'
    '<child link="base"/><origin xyz="0.1 0.2 0.3" rpy="0.1 0.2 0.3"/></joint></robot>',
], ids=["one link", "fixed joints only"])
@pytest.mark.parametrize("batch", [3, 5000], ids=["batch 3", "structure-of-arrays batch"])
def test_a_model_without_joints(urdf, batch):
    """A URDF without movable joints (a single object, a fixed base): q is (..., 0); FK gives the static
    frames, the Jacobians and gradients are empty, IK converges at once."""
    fk = kin.ForwardKinematics.from_urdf(urdf, dtype=torch.float64)
    assert fk.n_joints == 0 and fk.joint_names == []
    q = torch.zeros(batch, 0, dtype=torch.float64, requires_grad=True)
    T = fk(q)
    assert T.shape == (batch, len(fk.frame_names), 4, 4)
    assert torch.equal(T, T[:1].expand_as(T)) and torch.equal(T[0, 0], torch.eye(4, dtype=torch.float64))
    if len(fk.frame_names) == 2:
        assert torch.allclose(T[0, 1], _direct_fk(_robot(urdf), "base", None), atol=1e-15)
    for kind in ("space", "body", "pk"):
        assert fk.jacobian(q, fk.frame_names[-1], kind=kind).shape == (batch, 6, 0)
    (g,) = torch.autograd.grad(T.sum(), q)
    assert g.shape == (batch, 0)
    res = kin.solve_ik(fk, {fk.frame_names[-1]: T[:2, -1].detach()})
    assert res.converged.all() and res.q.shape == (2, 0)


def test_a_urdf_without_a_tree_is_a_value_error():
    with pytest.raises(ValueError, match=r"from_urdf: the URDF has 2 links and no joints; expected joints"):
        kin.ForwardKinematics.from_urdf('<robot name="r"><link name="a"/><link name="b"/></robot>')
    two = '<robot name="r"><link name="a"/><link name="b"/><joint name="j" type="{}"><parent link="a"/><child link="b"/></joint></robot>'
    with pytest.raises(ValueError, match=r"from_urdf: joint 'j' has type 'floating'; supported types are fixed, revolute"):
        kin.ForwardKinematics.from_urdf(two.format("floating"))
    with pytest.raises(ValueError, match=r"from_urdf: end_link 'c' is not a link of the URDF; expected one of \['a', 'b'\]"):
        kin.ForwardKinematics.from_urdf(two.format("revolute"), end_link="c")
    with pytest.raises(ValueError, match=r"(?s)from_urdf: could not read the URDF \(ParseError: .*origin\[@xyz\].*could not convert"):
        kin.ForwardKinematics.from_urdf(two.format("revolute").replace("<parent", '<origin xyz="0.1, 0 0"/><parent'))


def _pybullet_urdfs():
    import glob

    return sorted(os.path.relpath(p, D) for p in glob.glob(os.path.join(D, "**", "*.urdf"), recursive=True)
                  if os.sep + "random_urdfs" + os.sep not in p)


# what these files hold that from_urdf rejects: a spherical joint, "$(optenv …)" xacro, a four-number rpy,
# "0.07," and "-1.57." as numbers, a <deformable> instead of links
_MALFORMED = {"bicycle/bike.urdf": "origin", "biped/biped2d_pybullet.urdf": "limit", "humanoid/humanoid.urdf":
              "spherical", "husky/husky.urdf": "rpy", "quadruped/microtaur/microtaur.urdf": "rpy",
              "spherical_joint_limit.urdf": "limit", "torus_deform.urdf": "0 links"}


@pytest.mark.parametrize("name", _pybullet_urdfs())
def test_every_pybullet_urdf_loads_or_raises_a_value_error(name):
    """Robots and objects from another source than ours: a model whose C++ FK, Jacobian and gradient equal the
    Python reference's, or, for the malformed files, a ValueError naming what is wrong."""
    path = os.path.join(D, name)
    if name.replace(os.sep, "/") in _MALFORMED:
        with pytest.raises(ValueError, match=r"^torchlie\.kinematics\.from_urdf: (?s:.*)" + _MALFORMED[name.replace(os.sep, "/")]):
            kin.ForwardKinematics.from_urdf(path)
        return
    fk = kin.ForwardKinematics.from_urdf(path, dtype=torch.float64)
    q = random_q(fk, 2, seed=0).requires_grad_()
    out = {}
    for backend in ("cpp", "python"):
        with tl.use_backend(backend):
            T = fk(q)
            (g,) = torch.autograd.grad((T * torch.linspace(-1, 1, T.numel(), dtype=T.dtype).view_as(T)).sum(), q)
            out[backend] = (T, fk.jacobian(q.detach(), fk.frame_names[-1]), g)
    for a, b in zip(out["cpp"], out["python"]):
        assert a.shape == b.shape and torch.allclose(a, b, rtol=0, atol=1e-12)
