"""Lie-group kinematics for pytorch-kinematics chains: FK, geometric Jacobians, pose errors, batched IK.

Reads a ``pytorch_kinematics`` ``Chain`` or ``SerialChain`` once (joint axes and types, the static
offset of every frame) and computes everything with :mod:`torchlie.se3`:

* each joint is a screw in our [ρ, φ] order — revolute ``(0, axis)``, prismatic ``(axis, 0)`` — and a
  frame's local transform is ``S_f · exp(ξ_j·q_j)`` (``S_f`` = pk's link offset · joint offset);
* world transforms are products along the tree (docs/theory.md eq. 52), and FK is differentiable in every
  way torchlie is (double backward, ``vmap``, ``jacrev``, ``jacfwd``, ``torch.compile(fullgraph=True)``),
  with any number of batch dimensions; its backward is one pass up the tree (eq. 53);
* the screw Jacobians give space, body and pk-layout geometric Jacobians without autograd (eq. 54).

With the C++ backend, FK, its backward and the Jacobians are the ops ``torchlie::fk``, ``fk_backward`` and
``fk_jacobian`` (csrc/kinematics.h: one pass per batch element, threads over the batch); the Python
functions here are the reference, and the path under ``torch.func`` transforms, forward-mode AD, for a
``learnable`` model and (for the Jacobian) when a gradient is recorded.

``pytorch_kinematics`` is needed only to build from a chain and for :func:`to_transform3d`.
"""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from typing import List, Mapping, Optional, Sequence, Tuple, Union

import torch
from torch import nn

from . import _backend
from . import _common as _c
from . import se3, so3
from ._common import Tensor, skew3, skew3_dual

__all__ = ["ForwardKinematics", "IKResult", "solve_ik", "pose_error", "from_transform3d", "to_transform3d"]

_SUPPORTED = ("fixed", "revolute", "prismatic")  # pk parses URDF "continuous" as revolute; index = type code
_KINDS = ("space", "body", "pk")  # the Jacobian layouts; index = the C++ op's kind code


def _tree_parts(tree):
    """The flat tree (3 ints per frame: parent, joint or −1, type code of _SUPPORTED) as (parents,
    frame_joint, revolute flags per joint)."""
    parents, frame_joint = tree[0::3], tree[1::3]
    revolute = [False] * (max(frame_joint) + 1 if frame_joint else 0)
    for j, t in zip(frame_joint, tree[2::3]):
        if j >= 0:
            revolute[j] = t == 1
    return parents, frame_joint, tuple(revolute)


def _read_urdf(urdf) -> bytes:
    """A URDF's kinematic part as UTF-8 bytes, from a path or from the text itself (see _kinematic_part)."""
    if isinstance(urdf, bytes):
        text = urdf.decode("utf-8")
    elif isinstance(urdf, str) and "<robot" in urdf:
        text = urdf
    elif isinstance(urdf, (str, os.PathLike)):
        if not os.path.isfile(urdf):
            raise ValueError(f"torchlie.kinematics.from_urdf: urdf must be a URDF file's path or its text; no file {urdf!r}")
        with open(urdf, encoding="utf-8") as fh:
            text = fh.read()
    else:
        raise ValueError(f"torchlie.kinematics.from_urdf: urdf must be a path, str or bytes, got {type(urdf).__name__}")
    return _kinematic_part(text)


_KINEMATIC_TAGS = {"robot": ("link", "joint"), "link": ("origin",)}  # the children FK reads; the rest is dropped


def _kinematic_part(text: str) -> bytes:
    """The ``<robot>`` element with only what FK reads: its links (name, ``<origin>``) and joints, whole.

    Dropped: visual, collision and inertial blocks (geometry pk's parser rejects, e.g. ``cdf`` or ``plane``
    shapes, and none of which FK needs), ``<transmission>``, ``<gazebo>`` and ``<material>`` blocks, and
    whatever lies outside ``<robot>…</robot>`` (an XML declaration the parser rejects, such as
    ``version="0.0"`` or one after blank lines, and trailing bytes such as a NUL)."""
    start, end = text.find("<robot"), text.rfind("</robot>")
    if start < 0:
        raise ValueError("torchlie.kinematics.from_urdf: the text has no <robot> element")
    text = text[start:] if end < start else text[start:end + len("</robot>")]
    try:
        root = ET.fromstring(text)
    except ET.ParseError as e:
        raise ValueError(f"torchlie.kinematics.from_urdf: the URDF is not well-formed XML ({e})") from e
    for element in [root, *root.findall("link")]:
        keep = _KINEMATIC_TAGS[element.tag]
        for child in [c for c in element if c.tag not in keep]:
            element.remove(child)
    return ET.tostring(root, encoding="utf-8")


def _one_link_chain(robot):
    """The chain of a URDF with no joints (pk's builder needs one): its single link as the root frame."""
    import pytorch_kinematics as pk

    if len(robot.links) != 1:
        raise ValueError(f"torchlie.kinematics.from_urdf: the URDF has {len(robot.links)} links and no joints;"
                         " expected joints connecting its links into one tree")
    name = robot.links[0].name
    return pk.Chain(pk.Frame(name, link=pk.Link(name), joint=pk.Joint()))


def _origin_matrix(origin) -> Tensor:
    """A URDF ``<origin xyz rpy>`` as a float64 4×4: translation xyz, rotation Rz(yaw)·Ry(pitch)·Rx(roll)."""
    T = torch.eye(4, dtype=torch.float64)
    if origin is None:
        return T
    x, y, z = (float(v) for v in (origin.xyz or (0.0, 0.0, 0.0)))
    r, p, w = (float(v) for v in (origin.rpy or (0.0, 0.0, 0.0)))
    cr, sr, cp, sp, cw, sw = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(w), math.sin(w)
    T[:3, :3] = torch.tensor([
        [cw * cp, cw * sp * sr - sw * cr, cw * sp * cr + sw * sr],
        [sw * cp, sw * sp * sr + cw * cr, sw * sp * cr - cw * sr],
        [-sp, cp * sr, cp * cr],
    ], dtype=torch.float64)
    T[:3, 3] = torch.tensor([x, y, z], dtype=torch.float64)
    return T


def _resolve_mimic(name: str, mimic, independent: List[str]):
    """(index into q, multiplier, offset, master name) of a movable joint's value: itself, or its mimic chain
    followed to an independent joint (a cycle raises)."""
    a, b, seen = 1.0, 0.0, [name]
    while name in mimic:
        master, m, o = mimic[name]
        a, b = a * m, a * o + b  # q_name = m·q_master + o, composed into the running a·q + b
        if master in seen:
            raise ValueError(f"torchlie.kinematics.from_urdf: the <mimic> tags form a cycle: {' -> '.join(seen + [master])}")
        seen.append(master)
        name = master
    if name not in independent:
        raise ValueError(f"torchlie.kinematics.from_urdf: joint {seen[0]!r} mimics {name!r}, which is not a joint of"
                         f" the chain (the chain's joints: {independent})")
    return independent.index(name), a, b, name


def _frames_bfs(chain):
    """pk's frame order (breadth first from the root), with parent indices."""
    out = []
    queue = [(chain._root, -1)]
    while queue:
        frame, parent = queue.pop(0)
        out.append((frame, parent))
        idx = len(out) - 1
        queue.extend((child, idx) for child in frame.children)
    return out


def _offset_matrix(t, dtype, device):
    if t is None:
        return torch.eye(4, dtype=dtype, device=device)
    return t.get_matrix().reshape(4, 4).to(dtype=dtype, device=device)


def _joint_motions(q: Tensor, screws: Tensor) -> Tensor:
    """exp(ξ_j·q_j) for unit screws, ``(..., n_joints) -> (..., n_joints, 4, 4)``.

    Every screw is a pure rotation (ρ = 0, |ω| = 1) or a pure translation (ω = 0), so Rodrigues holds with
    the angle q itself: R = I + sin q·ω^ + (1 − cos q)·ω^², t = q·ρ — exact, and with no small-angle branch
    because the axis is a unit vector, not q·ω.
    """
    K = skew3(screws[:, 3:])
    eye = torch.eye(3, dtype=q.dtype, device=q.device)
    s, c = torch.sin(q)[..., None, None], torch.cos(q)[..., None, None]
    R = eye + s * K + (1.0 - c) * (K @ K)
    return _c.homogeneous(R, q[..., None] * screws[:, :3])


def _local_terms(S: Tensor, screws: Tensor, frame_joint) -> Tensor:
    """Constant matrices with S_f·exp(ξ_j q) = L0_f + a(q)·L1_f + b(q)·L2_f, ``(3, F, 3, 4)`` (top rows).

    Revolute: exp = I + sin q·Ω + (1 − cos q)·Ω² with Ω = [[ω^, 0], [0, 0]], so L1 = S·Ω, L2 = S·Ω², a = sin q,
    b = 1 − cos q. Prismatic: exp = I + q·[[0, ρ], [0, 0]], so L1 = S·[[0, ρ], [0, 0]], a = q, b = 0.
    Fixed: L1 = L2 = 0.
    """
    F = S.shape[0]
    L1, L2 = torch.zeros_like(S), torch.zeros_like(S)
    for f, j in enumerate(frame_joint):
        if j < 0:
            continue
        W = torch.zeros(4, 4, dtype=S.dtype, device=S.device)
        W[:3, :3] = skew3(screws[j, 3:])
        W[:3, 3] = screws[j, :3]
        L1[f] = S[f] @ W
        L2[f] = S[f] @ W @ W  # zero for a prismatic screw (W² = 0)
    return torch.stack([S, L1, L2])[..., :3, :].contiguous()


def _compose34(P: Tensor, L: Tensor) -> Tensor:
    """[[P], [0 0 0 1]]·[[L], [0 0 0 1]] on the top 3×4 blocks, by broadcast multiply-adds (for small
    matrices in large batches these beat batched matmul several times over)."""
    out = P[..., :, 0:1] * L[..., 0:1, :] + P[..., :, 1:2] * L[..., 1:2, :] + P[..., :, 2:3] * L[..., 2:3, :]
    return torch.cat([out[..., :3], out[..., 3:] + P[..., :, 3:]], -1)


# ---- large CPU batches: "structure of arrays" -------------------------------------------------------
# For batches of many small matrices, batched matmul and broadcasting over (..., 4, 4) tensors are far from
# the memory-bandwidth limit on the CPU. Above _SOA_MIN_BATCH elements the same formulas are evaluated on
# one contiguous (N,) vector per matrix entry, with the chain's constant entries kept as Python floats (a
# zero coefficient costs nothing). Eager CPU only: torch.compile fuses the matrix form by itself.
_SOA_MIN_BATCH = 4096


def _use_soa(x: Tensor, batch_numel: int) -> bool:
    return (
        not torch.compiler.is_compiling()  # first: a size comparison under compile would guard on the batch
        and x.device.type == "cpu"
        and batch_numel >= _SOA_MIN_BATCH
        and not torch._C._functorch.is_functorch_wrapped_tensor(x)
    )


def _lin(c0: float, pairs):
    """c0 + Σ c·x over (float c, entry x), skipping zero coefficients; a float when nothing varies."""
    out = c0
    for c, x in pairs:
        if c != 0.0 and not (isinstance(x, float) and x == 0.0):
            term = c * x
            out = term + out if not isinstance(out, float) or out != 0.0 else term
    return out


def _compose_soa(P, L):
    """Top 3×4 blocks of [[P], [0, 1]]·[[L], [0, 1]], entry lists."""
    return [
        [_lin(P[i][3] if k == 3 else 0.0, [(1.0, _mul(P[i][m], L[m][k])) for m in range(3)]) for k in range(4)]
        for i in range(3)
    ]


def _mul(x, y):
    if isinstance(x, float) and isinstance(y, float):
        return x * y
    if isinstance(x, float):
        return 0.0 if x == 0.0 else (y if x == 1.0 else x * y)
    if isinstance(y, float):
        return 0.0 if y == 0.0 else (x if y == 1.0 else y * x)
    return x * y


def _fk_forward_soa(q: Tensor, terms: Tensor, tree) -> Tensor:
    parents, frame_joint, revolute = _tree_parts(tree)
    n, F = q.shape[-1], len(parents)
    qs = q.reshape(-1, n).T.contiguous()
    N = qs.shape[1]
    a = [torch.sin(qs[j]) if revolute[j] else qs[j] for j in range(n)]
    b = [1.0 - torch.cos(qs[j]) if revolute[j] else 0.0 for j in range(n)]
    c = terms.tolist()
    world = []
    for f, (parent, j) in enumerate(zip(parents, frame_joint)):
        L = [
            [_lin(c[0][f][i][k], [(c[1][f][i][k], a[j]), (c[2][f][i][k], b[j])] if j >= 0 else []) for k in range(4)]
            for i in range(3)
        ]
        world.append(L if parent < 0 else _compose_soa(world[parent], L))
    # one (F·16, N) block, entry-major, returned as a (..., F, 4, 4) view: a single pass over the output
    out = torch.empty(F, 4, 4, N, dtype=q.dtype, device=q.device)
    for f, W in enumerate(world):
        for i in range(3):
            for k in range(4):
                e = W[i][k]
                if isinstance(e, float):
                    out[f, i, k].fill_(e)
                else:
                    out[f, i, k].copy_(e)
        out[f, 3, :3].zero_()
        out[f, 3, 3].fill_(1.0)
    return out.permute(3, 0, 1, 2).reshape(*q.shape[:-1], F, 4, 4)


def _fk_backward_soa(G: Tensor, T: Tensor, screws: Tensor, tree) -> Tensor:
    parents, frame_joint, _ = _tree_parts(tree)
    F, n = len(parents), screws.shape[0]
    batch = T.shape[:-3]
    Gs = G.reshape(-1, F, 4, 4)[:, :, :3, :].permute(1, 2, 3, 0).contiguous()  # (F, 3, 4, N)
    Ts = T.reshape(-1, F, 4, 4)[:, :, :3, :].permute(1, 2, 3, 0).contiguous()

    def M(f, i, j):  # (Ḡ_f·T_fᵀ)_ij for i, j < 3
        return Gs[f, i, 0] * Ts[f, j, 0] + Gs[f, i, 1] * Ts[f, j, 1] + Gs[f, i, 2] * Ts[f, j, 2] + Gs[f, i, 3] * Ts[f, j, 3]

    # dual(Ḡ_f·T_fᵀ): the translation column is Ḡ_f[:3, 3] since T's bottom row is [0, 0, 0, 1]
    W = [[Gs[f, 0, 3], Gs[f, 1, 3], Gs[f, 2, 3], M(f, 2, 1) - M(f, 1, 2), M(f, 0, 2) - M(f, 2, 0),
          M(f, 1, 0) - M(f, 0, 1)] for f in range(F)]
    for f in range(F - 1, 0, -1):
        p = parents[f]
        if p >= 0:
            W[p] = [x + y for x, y in zip(W[p], W[f])]
    sc = screws.tolist()
    grads = [None] * n
    for f, j in enumerate(frame_joint):
        if j < 0:
            continue
        rho, om = sc[j][:3], sc[j][3:]
        R = [[Ts[f, i, m] for m in range(3)] for i in range(3)]
        t = [Ts[f, i, 3] for i in range(3)]
        w = [_lin(0.0, [(om[m], R[i][m]) for m in range(3)]) for i in range(3)]
        v = [_lin(0.0, [(rho[m], R[i][m]) for m in range(3)]) for i in range(3)]
        tw = [_lin(0.0, [(1.0, _mul(t[(i + 1) % 3], w[(i + 2) % 3])), (-1.0, _mul(t[(i + 2) % 3], w[(i + 1) % 3]))])
              for i in range(3)]
        xs = [_lin(0.0, [(1.0, v[i]), (1.0, tw[i])]) for i in range(3)] + w
        g = _lin(0.0, [(1.0, _mul(x, y)) for x, y in zip(xs, W[f])])
        grads[j] = g if not isinstance(g, float) else torch.full_like(Ts[0, 0, 0], g)
    return torch.stack(grads, -1).reshape(*batch, n)


def _fk_forward(q: Tensor, terms: Tensor, screws: Tensor, tree) -> Tensor:
    """Every frame's world transform, ``(..., n_joints) -> (..., n_frames, 4, 4)`` (docs/theory.md eq. 52;
    csrc/kinematics.h fk_frames): local_f = L0_f + a·L1_f + b·L2_f (_local_terms), world_f = world_parent·local_f."""
    if _use_soa(q, q.numel() // max(q.shape[-1], 1)):
        return _fk_forward_soa(q, terms, tree)
    parents, frame_joint, revolute = _tree_parts(tree)
    rev = torch.tensor(revolute, dtype=torch.bool, device=q.device)
    a = torch.where(rev, torch.sin(q), q)
    b = torch.where(rev, 1.0 - torch.cos(q), torch.zeros_like(q))
    zero = q.new_zeros(q.shape[:-1] + (1,))  # (q[..., :1] is empty for a model without joints)
    a, b = torch.cat([a, zero], -1), torch.cat([b, zero], -1)  # index −1 (fixed frames) → 0
    fj = list(frame_joint)
    local = terms[0] + a[..., fj, None, None] * terms[1] + b[..., fj, None, None] * terms[2]  # (..., F, 3, 4)
    out: List[Tensor] = []
    for f, parent in enumerate(parents):
        out.append(local[..., f, :, :] if parent < 0 else _compose34(out[parent], local[..., f, :, :]))
    top = torch.stack(out, -3)
    bottom = torch.zeros_like(top[..., :1, :])
    bottom[..., 0, 3] = 1.0
    return torch.cat([top, bottom], -2)


def _fk_setup(ctx, inputs, output):
    ctx.tree = inputs[3]
    ctx.save_for_backward(inputs[2], output)
    ctx.save_for_forward(inputs[2], output)


def _spatial_screws(T: Tensor, screws: Tensor, frame_joint) -> Tensor:
    """World-frame twists Ad(T_f)·ξ_j of the joint screws, ``(..., n_joints, 6)`` in [v, ω] order."""
    n = screws.shape[0]
    fj = [0] * n
    for f, j in enumerate(frame_joint):
        if j >= 0:
            fj[j] = f
    Tj = T[..., fj, :3, :]
    R, t = Tj[..., :3], Tj[..., 3]
    w = (R * screws[:, None, 3:]).sum(-1)
    v = (R * screws[:, None, :3]).sum(-1) + torch.linalg.cross(t, w)
    return torch.cat([v, w], -1)


def _fk_backward(ctx, G):
    screws, T = ctx.saved_tensors
    return _fk_vjp(G, T, screws, ctx.tree), None, None, None


def _fk_vjp(G: Tensor, T: Tensor, screws: Tensor, tree) -> Tensor:
    """q̄ ``(..., n_joints)`` from Ḡ and T ``(..., n_frames, 4, 4)`` (docs/theory.md eq. 53; csrc/kinematics.h
    fk_backward_element).

    dT_f/dq_j = hat(ξˢ_j)·T_f for every joint j above f, so q̄_j = ξˢ_j · Σ_{f below j} dual(Ḡ_f·T_fᵀ):
    one pass up the tree (the dual of the pairing ⟨M, hat(ξ)⟩ is [M₀₃, vee(M − Mᵀ)]).
    """
    parents, frame_joint, _ = _tree_parts(tree)
    if screws.shape[0] == 0:  # a model without joints
        return G.new_zeros(G.shape[:-3] + (0,))
    if _use_soa(T, T[..., 0, 0, 0].numel()):
        return _fk_backward_soa(G, T, screws, tree)
    # top rows of M = Ḡ·Tᵀ (the bottom row of T is constant), as multiply-adds
    M = sum(G[..., :3, k, None] * T[..., None, :, k] for k in range(4))  # (..., F, 3, 4)
    w = torch.cat([M[..., :, 3], skew3_dual(M[..., :, :3])], -1)  # (..., F, 6)
    W = list(w.unbind(-2))
    for f in range(len(parents) - 1, 0, -1):
        if parents[f] >= 0:
            W[parents[f]] = W[parents[f]] + W[f]
    xs = _spatial_screws(T, screws, frame_joint)
    Wj = [None] * screws.shape[0]
    for f, j in enumerate(frame_joint):
        if j >= 0:
            Wj[j] = W[f]
    return (xs * torch.stack(Wj, -2)).sum(-1)


def _fk_jvp(ctx, dq, dterms, dscrews, _):
    screws, T = ctx.saved_tensors
    parents, frame_joint, _ = _tree_parts(ctx.tree)
    xs = _spatial_screws(T, screws, frame_joint) * dq[..., None]
    V: List[Tensor] = []
    for f, (parent, j) in enumerate(zip(parents, frame_joint)):
        v = torch.zeros_like(xs[..., 0, :]) if parent < 0 else V[parent]
        V.append(v if j < 0 else v + xs[..., j, :])
    return se3.hat(torch.stack(V, -2)) @ T


_fk_fn = _c.make_function("ForwardKinematicsFn", _fk_forward, _fk_setup, _fk_backward, _fk_jvp)


class ForwardKinematics(nn.Module):
    """Forward kinematics of a pytorch-kinematics chain as products of SE(3) exponentials.

    Args:
        chain: a ``pk.Chain`` or ``pk.SerialChain`` (build it in float64 with ``.to(dtype=torch.float64)``
            for float64 results; the dtype of the chain is the dtype of the module).
        learnable: if True, the base pose and every frame's static offset get a learnable SE(3)
            correction: ``T_base = exp(ξ_base)`` and ``S_f ← exp(ξ_f)·S_f``, with ``ξ_base`` ``(6,)`` and
            ``ξ_offsets`` ``(n_frames, 6)`` parameters initialised to zero (for calibration).

    ``fk(q)`` takes joint values ``(..., n_joints)`` in the order of ``fk.joint_names`` and returns
    ``(..., n_frames, 4, 4)`` world transforms in the order of ``fk.frame_names``; ``fk(q, frames=[...])``
    returns the named frames only, in the order given.
    """

    def __init__(self, chain, learnable: bool = False):
        super().__init__()
        self._setup(chain, learnable, None, {})

    @classmethod
    def from_urdf(cls, urdf: Union[str, bytes, "os.PathLike[str]"], *, end_link: Optional[str] = None,
                  dtype: torch.dtype = torch.float32, device=None, learnable: bool = False) -> "ForwardKinematics":
        """A model read from a URDF file (a path) or its text (``str`` or ``bytes`` holding ``<robot``).

        The tree, the joint names, types and limits come from pytorch-kinematics' parser (so frames and joints
        are in pk's order); every static offset (each joint's ``<origin xyz rpy>``) and axis is computed here
        in float64 from the file's numbers and then cast to ``dtype``, so a float64 model is exact to rounding
        (pk parses offsets in float32: ~1e-7). ``end_link``: only the frames from the root to that link, as
        ``pk.build_serial_chain_from_urdf``.

        ``<mimic joint=… multiplier=… offset=…>`` joints (parallel grippers) are not inputs: ``q`` holds only
        the independent joints (``fk.joint_names``), a mimic joint's value is multiplier·q_master + offset
        (default 1 and 0; a mimic of a mimic composes), and FK, its derivatives, the Jacobians and IK follow
        (a master's Jacobian column sums its own and its mimics', times their multipliers). A mimic joint's own
        limits are not enforced.

        Only the links' names and ``<origin>`` and the joints are read: visual, collision and inertial
        blocks, ``<transmission>``, ``<gazebo>`` and ``<material>`` are dropped before parsing (so geometry
        the parser rejects cannot fail the load), as is anything outside ``<robot>…</robot>`` (an XML
        declaration, trailing bytes). A URDF without movable joints (one link, or fixed joints only) gives a
        model with ``n_joints == 0``: ``q`` is ``(..., 0)`` and FK returns the static frames. Malformed input
        (not XML, a joint type other than fixed, revolute, continuous or prismatic, numbers that do not parse)
        is a ``ValueError`` naming the element.
        """
        import pytorch_kinematics as pk
        from pytorch_kinematics.urdf_parser_py.urdf import URDF

        text = _read_urdf(urdf)
        try:
            robot = URDF.from_xml_string(text)
        except Exception as e:  # noqa: BLE001 - the parser's errors, with the function named
            raise ValueError(f"torchlie.kinematics.from_urdf: could not read the URDF ({type(e).__name__}: {e})") from e
        for j in robot.joints:
            if j.type not in (*_SUPPORTED, "continuous"):
                raise ValueError(f"torchlie.kinematics.from_urdf: joint {j.name!r} has type {j.type!r}; supported"
                                 f" types are {', '.join(_SUPPORTED)} and continuous")
        chain = pk.build_chain_from_urdf(text) if robot.joints else _one_link_chain(robot)
        if end_link is not None:
            if end_link not in robot.link_map:
                raise ValueError(f"torchlie.kinematics.from_urdf: end_link {end_link!r} is not a link of the URDF;"
                                 f" expected one of {sorted(robot.link_map)}")
            chain = pk.SerialChain(chain, end_link, "")
        chain = chain.to(dtype=dtype, device=device if device is not None else "cpu")
        movable = set(chain.get_joint_parameter_names())
        robot_movable = sorted(jj.name for jj in robot.joints if jj.type != "fixed")
        mimic = {}
        for j in robot.joints:
            if getattr(j, "mimic", None) is None or j.name not in movable:
                continue
            m = j.mimic
            if m.joint not in robot_movable:
                raise ValueError(
                    f"torchlie.kinematics.from_urdf: joint {j.name!r} has <mimic joint={m.joint!r}>, which is not a"
                    f" movable joint of the robot; expected one of {robot_movable}"
                )
            mimic[j.name] = (m.joint, 1.0 if m.multiplier is None else float(m.multiplier),
                             0.0 if m.offset is None else float(m.offset))
        out = cls.__new__(cls)
        nn.Module.__init__(out)
        out._setup(chain, learnable, robot, mimic)
        return out

    def _setup(self, chain, learnable: bool, robot, mimic) -> None:
        """Build from a pk chain; with ``robot`` (the parsed URDF) the offsets and axes in float64 from its
        numbers; ``mimic``: joint name -> (master name, multiplier, offset)."""
        dtype = getattr(chain, "dtype", torch.float32)
        device = torch.device(getattr(chain, "device", "cpu"))
        frames = _frames_bfs(chain)
        all_joints: List[str] = list(chain.get_joint_parameter_names())  # every movable joint (the kernels' q)
        self.frame_names: List[str] = [f.name.strip("\n") for f, _ in frames]
        self.parents: List[int] = [p for _, p in frames]
        self.frame_joint: List[int] = []
        offsets, screws = [], torch.zeros(len(all_joints), 6, dtype=dtype, device=device)
        types = [None] * len(all_joints)
        for frame, parent in frames:
            jt = frame.joint.joint_type
            if jt not in _SUPPORTED:
                raise ValueError(
                    f"torchlie.kinematics: joint {frame.joint.name!r} has type {jt!r}; supported types are"
                    f" {', '.join(_SUPPORTED)} (URDF 'continuous' joints arrive as revolute)"
                )
            if robot is not None:
                link = robot.link_map.get(frame.link.name)
                joint = robot.joint_map.get(frame.joint.name) if parent >= 0 else None
                S = _origin_matrix(getattr(link, "origin", None)) @ _origin_matrix(getattr(joint, "origin", None))
                offsets.append(S.to(dtype=dtype, device=device))
            else:
                offsets.append(_offset_matrix(frame.link.offset, dtype, device) @ _offset_matrix(frame.joint.offset, dtype, device))
            if jt == "fixed":
                self.frame_joint.append(-1)
                continue
            j = all_joints.index(frame.joint.name)
            self.frame_joint.append(j)
            types[j] = jt
            if robot is not None:  # the file's axis (URDF default: x), normalised in float64
                axis = torch.tensor(robot.joint_map[frame.joint.name].axis or [1.0, 0.0, 0.0], dtype=torch.float64)
                axis = (axis / axis.norm()).to(dtype=dtype, device=device)
            else:
                axis = frame.joint.axis.to(dtype=dtype, device=device)  # pk normalised it, in its parse dtype
            zero = torch.zeros(3, dtype=dtype, device=device)
            if jt == "revolute":  # a rotation by q needs a unit axis; a translation uses pk's axis as is
                screws[j] = torch.cat([zero, axis / axis.norm()])
            else:
                screws[j] = torch.cat([axis, zero])
        self.register_buffer("static_offsets", torch.stack(offsets))  # (n_frames, 4, 4)
        # the tree as one hashable constant for the FK Function and the C++ ops (csrc/kinematics.h):
        # [parent, driving joint or -1, joint type code] per frame
        self._fk_tree = tuple(x for f, (frame, _) in enumerate(frames)
                              for x in (self.parents[f], self.frame_joint[f], _SUPPORTED.index(frame.joint.joint_type)))
        self.register_buffer("screws", screws)  # (n_all_joints, 6), [ρ, φ]: every movable joint, mimics included
        self.register_buffer("local_terms", _local_terms(self.static_offsets, screws, self.frame_joint))
        # the independent joints (q's layout) and each movable joint's value as multiplier·q[index] + offset
        self.joint_names: List[str] = [n for n in all_joints if n not in mimic]
        self.all_joint_names: List[str] = all_joints
        self.mimic = dict(mimic)
        self.joint_types = [types[all_joints.index(n)] for n in self.joint_names]
        low, high = chain.get_joint_limits()
        keep = [all_joints.index(n) for n in self.joint_names]
        self.register_buffer("lower", torch.as_tensor(low, dtype=dtype, device=device).reshape(-1)[keep])
        self.register_buffer("upper", torch.as_tensor(high, dtype=dtype, device=device).reshape(-1)[keep])
        self._has_mimic = False  # whether some joints mimic others
        if mimic:
            index, mult, off, _ = zip(*(_resolve_mimic(n, mimic, self.joint_names) for n in all_joints))
            M = torch.zeros(len(all_joints), len(self.joint_names), dtype=dtype, device=device)
            M[torch.arange(len(all_joints)), torch.tensor(index)] = torch.tensor(mult, dtype=dtype)
            self.register_buffer("mimic_matrix", M)  # (n_all_joints, n_joints): q_all = M·q + mimic_offset
            self.register_buffer("mimic_offset", torch.tensor(off, dtype=dtype, device=device))
            self.register_buffer("mimic_index", torch.tensor(index, device=device))
            self.register_buffer("mimic_multiplier", torch.tensor(mult, dtype=dtype, device=device))
            self._has_mimic = True
        self.learnable = learnable
        if learnable:
            self.xi_base = nn.Parameter(torch.zeros(6, dtype=dtype, device=device))
            self.xi_offsets = nn.Parameter(torch.zeros(len(frames), 6, dtype=dtype, device=device))
        # ancestors[f]: the (independent) joints that move frame f (static, for the Jacobians)
        self.ancestor_joints: List[List[int]] = []
        for f in range(len(frames)):
            js, k = set(), f
            while k >= 0:
                if self.frame_joint[k] >= 0:
                    name = all_joints[self.frame_joint[k]]
                    js.add(self.joint_names.index(_resolve_mimic(name, mimic, self.joint_names)[3]))
                k = self.parents[k]
            self.ancestor_joints.append(sorted(js))

    def _all_q(self, q: Tensor) -> Tensor:
        """Every movable joint's value from the independent ones, ``(..., n_joints) -> (..., n_all_joints)``."""
        if not self._has_mimic:
            return q
        return q.index_select(-1, self.mimic_index) * self.mimic_multiplier + self.mimic_offset

    @property
    def n_joints(self) -> int:
        return len(self.joint_names)

    def frame_indices(self, frames: Optional[Sequence[str]]) -> List[int]:
        if frames is None:
            return list(range(len(self.frame_names)))
        if isinstance(frames, str):
            frames = [frames]
        missing = [f for f in frames if f not in self.frame_names]
        if missing:
            raise ValueError(f"torchlie.kinematics: no frame(s) {missing}; the chain's frames are {self.frame_names}")
        return [self.frame_names.index(f) for f in frames]

    def _check_q(self, q: Tensor) -> None:
        if not isinstance(q, torch.Tensor) or q.dim() < 1 or q.shape[-1] != self.n_joints:
            shape = tuple(q.shape) if isinstance(q, torch.Tensor) else type(q).__name__
            raise ValueError(
                f"torchlie.kinematics: q must have shape (..., {self.n_joints}) for the joints {self.joint_names},"
                f" got {shape}"
            )

    def _all_frames(self, q: Tensor) -> Tensor:
        """``(..., n_joints) -> (..., n_frames, 4, 4)``, every frame's world transform."""
        self._check_q(q)
        q = self._all_q(q.to(self.screws.dtype))
        if not self.learnable:  # the C++ op, else a Function; both differentiate by one pass up the tree
            ops = _backend.cpp_ops(q, transforms=False)
            if ops is not None:
                return ops["fk"](q, self.local_terms, self.screws, self._fk_tree)
            return _fk_fn(q, self.local_terms, self.screws, self._fk_tree)
        E = _joint_motions(q, self.screws)
        S = se3.exp(self.xi_offsets) @ self.static_offsets
        out: List[Tensor] = []
        for f, (parent, j) in enumerate(zip(self.parents, self.frame_joint)):
            local = S[f] if j < 0 else S[f] @ E[..., j, :, :]
            if parent < 0:
                world = (se3.exp(self.xi_base) @ local).expand(*q.shape[:-1], 4, 4)
            else:
                world = out[parent] @ local
            out.append(world)
        return torch.stack(out, -3)

    def world_transforms(self, q: Tensor) -> List[Tensor]:
        """List over frames of ``(..., 4, 4)`` world transforms."""
        return list(self._all_frames(q).unbind(-3))

    def forward(self, q: Tensor, frames: Optional[Sequence[str]] = None) -> Tensor:
        """``(..., n_joints) -> (..., n_frames, 4, 4)`` (or the named ``frames``)."""
        idx = self.frame_indices(frames)
        T = self._all_frames(q)
        return T if frames is None else T[..., idx, :, :]

    def jacobian(self, q: Tensor, frame: Optional[str] = None, kind: str = "space") -> Tensor:
        """``(..., n_joints) -> (..., 6, n_joints)`` geometric Jacobian of ``frame`` (default: the last).

        kind = ``"space"``: columns are the world-frame twists [v, ω] of the joint screws (our [ρ, φ] order),
        so the spatial velocity of the frame is J·q̇; ``"body"``: the same in the frame's own coordinates,
        Ad(T⁻¹)·J_space; ``"pk"``: pytorch-kinematics' layout, [linear velocity of the frame's origin, ω],
        both in world coordinates (equals ``chain.jacobian(q)``). Joints that do not move the frame give 0.
        """
        if kind not in _KINDS:
            raise ValueError(f"torchlie.kinematics.jacobian: kind must be 'space', 'body' or 'pk', got {kind!r}")
        f = self.frame_indices([frame])[0] if frame is not None else len(self.frame_names) - 1
        self._check_q(q)
        q = q.to(self.screws.dtype)
        # the C++ op computes it in one pass but is not differentiable: with a gradient to record, the frames
        # come from fk (differentiable to every order) and the columns from _frame_jacobian
        if not (self.learnable or (q.requires_grad and torch.is_grad_enabled())):
            ops = _backend.cpp_ops(q, transforms=False)
            if ops is not None:
                J = ops["fk_jacobian"](self._all_q(q), self.local_terms, self.screws, self._fk_tree, f, _KINDS.index(kind))
                return J @ self.mimic_matrix if self._has_mimic else J
        return self._jacobian(self.world_transforms(q), f, kind)

    def _jacobian(self, Ts: List[Tensor], f: int, kind: str) -> Tensor:
        J = _frame_jacobian(Ts, self.screws, self._fk_tree, f, kind)  # (..., 6, n_all_joints)
        return J @ self.mimic_matrix if self._has_mimic else J


def _ancestor_frames(tree, f: int):
    """The frames from f up to its root (f first)."""
    out = []
    while f >= 0:
        out.append(f)
        f = tree[3 * f]
    return tuple(out)


def _frame_jacobian(Ts: List[Tensor], screws: Tensor, tree, f: int, kind: str) -> Tensor:
    """The geometric Jacobian ``(..., 6, n_joints)`` of frame f from the world transforms ``Ts`` (a list over
    frames of ``(..., 4, 4)``; docs/theory.md eq. 54; csrc/kinematics.h fk_jacobian_element): column j is
    Ad(T_g)·ξ_j for the frame g that joint j drives when g is f or one of its ancestors, else 0 (each joint
    drives one frame)."""
    zero = Ts[f].new_zeros(*Ts[f].shape[:-2], 6)
    cols = [zero] * screws.shape[0]
    for g in _ancestor_frames(tree, f):
        j = tree[3 * g + 1]
        if j >= 0:
            cols[j] = (se3.adjoint(Ts[g]) @ screws[j][:, None])[..., 0]
    J = torch.stack(cols, -1) if cols else zero.new_zeros(zero.shape + (0,))  # (..., 6, n_joints)
    if kind == "space":
        return J
    T = Ts[f]
    if kind == "body":
        return se3.adjoint(se3.inverse(T)) @ J
    p = T[..., :3, 3]
    return torch.cat([J[..., :3, :] - so3.hat(p) @ J[..., 3:, :], J[..., 3:, :]], -2)


def _world_rotation_error(R: Tensor, R_target: Tensor) -> Tensor:
    """log(R*·Rᵀ) ``(..., 3)``: the rotation part of the world pose error (docs/theory.md eq. 55)."""
    return so3.log(so3.compose(R_target, so3.inverse(R)))


def pose_error(T: Tensor, T_target: Tensor, frame: str = "world") -> Tensor:
    """``(..., 4, 4), (..., 4, 4) -> (..., 6)`` twist from ``T`` to ``T_target``, [position part, rotation part].

    ``frame="world"``: pytorch-kinematics' IK convention, [p_target − p, so3.log(R_target·Rᵀ)];
    ``frame="body"``: se3.log(T⁻¹·T_target). Gradients are finite and exact at zero error and near π.
    """
    _c.check_shape("kinematics.pose_error", T, (4, 4), "T")
    _c.check_shape("kinematics.pose_error", T_target, (4, 4), "T_target")
    _c.check_pair("kinematics.pose_error", T, T_target, 2, 2)
    if frame == "world":
        R, p = T[..., :3, :3], T[..., :3, 3]
        Rt, pt = T_target[..., :3, :3], T_target[..., :3, 3]
        return torch.cat([pt - p, _world_rotation_error(R, Rt)], -1)
    if frame == "body":
        return se3.minus(T_target, T)
    raise ValueError(f"torchlie.kinematics.pose_error: frame must be 'world' or 'body', got {frame!r}")


@dataclass
class IKResult:
    """Result of :func:`solve_ik` for a batch of targets ``(...)``.

    q ``(..., n_joints)``; converged ``(...)`` bool; pos_err ``(...)`` metres; rot_err ``(...)`` radians;
    iterations ``(...)``: iterations until the target was solved (or the limit); err_history
    ``(k,)`` with k ≤ max_iters + 1 (shorter when all targets finish early): the median over targets of the
    best start's position error, per iteration.
    """

    q: Tensor
    converged: Tensor
    pos_err: Tensor
    rot_err: Tensor
    iterations: Tensor
    err_history: Tensor


def solve_ik(
    chain_or_fk: Union["ForwardKinematics", object],
    T_target: Union[Tensor, Mapping[str, Tensor]],
    q0: Optional[Tensor] = None,
    *,
    frame: Optional[str] = None,
    weights: Optional[Mapping[str, Tuple[float, float]]] = None,
    joint_mask: Optional[Union[Tensor, Sequence[bool]]] = None,
    max_iters: int = 100,
    tol_pos: float = 1e-4,
    tol_rot: float = 1e-3,
    num_retries: int = 8,
    joint_limits: bool = True,
    damping: float = 1e-2,
    restart_after: int = 2,
    generator: Optional[torch.Generator] = None,
    early_exit: bool = True,
) -> IKResult:
    """Batched Levenberg–Marquardt inverse kinematics on the SE(3) log error, with restarts.

    ``T_target``: ``(..., 4, 4)`` world poses of ``frame`` (default: the last frame), or a mapping from
    frame names to targets for several frames at once, each a pose ``(..., 4, 4)`` or a position
    ``(..., 3)`` (position only), all with one batch shape (...). ``weights``: frame -> (position weight,
    orientation weight), default (1, 1); a zero drops that part (position weight 0: orientation only).
    ``joint_mask`` ``(n_joints,)`` bool: False holds a joint at its value in ``q0`` (then required) in
    every start.

    Every target is solved from ``num_retries`` starts at once (``q0`` ``(..., n_joints)`` for the first,
    if given; the others uniform within the joint limits). Each step solves (JᵀJ + λ·(I + diag JᵀJ))·Δq =
    −Jᵀe for the stacked weighted world errors e = [w_p·(p* − p), w_r·log(R*·Rᵀ)] of every target frame,
    with their exact Jacobians −[w_p·J_v; w_r·Jr⁻¹(e_rot)·J_ω] (docs/theory.md eq. 55); a step is kept only
    if it lowers ‖e‖ (then λ shrinks), else λ grows; q is clamped to the limits when ``joint_limits``. A
    start whose step has been rejected ``restart_after`` times in a row (stuck at a limit or in a local
    minimum) restarts from a new random configuration. A target is done as soon as one of its starts has
    every frame within tolerance (position error < tol_pos where its position weight is > 0, rotation
    error < tol_rot where its orientation weight is > 0) and leaves the batch; iteration ends when all are
    done or after ``max_iters``. For each target the best start is returned; ``pos_err`` and ``rot_err``
    are the largest unweighted errors over its frames (0 for a part that is not asked for).

    ``early_exit=False`` is the fixed-iteration mode: exactly ``max_iters`` iterations on the whole batch,
    no restarts (the ``num_retries`` starts are drawn once, before the loop) and no host synchronisation or
    data-dependent shape in the loop, so ``torch.compile(solve_ik, fullgraph=True)`` captures it (draw the
    starts from the global RNG there: ``generator=None``) and it suits CUDA graphs; a target's result still
    freezes when it first converges.
    """
    fk = chain_or_fk if isinstance(chain_or_fk, ForwardKinematics) else ForwardKinematics(chain_or_fk)
    dtype, device = fk.screws.dtype, fk.screws.device
    where = "torchlie.kinematics.solve_ik"
    targets = _ik_targets(fk, T_target, frame, where)
    batch = _ik_batch(targets, where)
    w = _ik_weights(targets, weights, where)
    if isinstance(num_retries, bool) or not isinstance(num_retries, int) or num_retries < 1:
        raise ValueError(f"{where}: num_retries must be an int ≥ 1, got {num_retries!r}")
    n, N, R = fk.n_joints, batch.numel(), num_retries
    if q0 is not None:
        _c.check_shape("kinematics.solve_ik", q0, (n,), "q0")
        if q0.shape[:-1] not in (batch, torch.Size()):
            raise ValueError(
                f"{where}: q0 must have shape (n_joints,) = ({n},) or the targets' batch shape {tuple(batch)} +"
                f" ({n},), got {tuple(q0.shape)}"
            )
    moving = torch.ones(n, dtype=dtype, device=device)  # 1 for a joint that moves, 0 for a held one
    if joint_mask is not None:
        mask = torch.as_tensor(joint_mask, device=device)
        if mask.dtype != torch.bool or mask.shape != (n,):
            raise ValueError(f"{where}: joint_mask must be {n} bools (True: the joint moves) for the joints"
                             f" {fk.joint_names}, got {mask.dtype} of shape {tuple(mask.shape)}")
        if q0 is None and not bool(mask.all()):
            raise ValueError(f"{where}: joint_mask holds joints at their value in q0; give q0")
        moving = mask.to(dtype)
    lo, hi = fk.lower, fk.upper
    finite = torch.isfinite(lo) & torch.isfinite(hi)
    lo_s = torch.where(finite, lo, torch.full_like(lo, -math.pi))
    hi_s = torch.where(finite, hi, torch.full_like(hi, math.pi))
    eye = torch.eye(n, dtype=dtype, device=device)
    start = torch.zeros(N, 1, n, dtype=dtype, device=device)
    if q0 is not None:
        start = start + q0.to(dtype=dtype, device=device).reshape(-1, 1, n)

    def sample(base):  # a uniform start for every moving joint (the held ones from base), drawn on the
        gdev = generator.device if generator is not None else "cpu"  # generator's device, then moved
        u = torch.rand(*base.shape, generator=generator, dtype=dtype, device=gdev).to(device)
        return torch.where(moving > 0, lo_s + u * (hi_s - lo_s), base)

    def clamp(x):
        return torch.maximum(torch.minimum(x, hi), lo) if joint_limits else x

    # the Python path: the errors from the world transforms, then the Jacobians from the same transforms
    frames = fk.frame_indices(list(targets))
    ops = None if fk.learnable else _backend.cpp_ops(moving, transforms=False)
    use_op = ops is not None
    Tts = [t.to(dtype=dtype, device=device).reshape(N, 1, *t.shape[len(batch):]).expand(N, R, *t.shape[len(batch):])
           for t in targets.values()]

    def evaluate(qq, Tts):
        """The weighted errors (…, 6K), the largest position and rotation errors (…), the world transforms."""
        Ts = fk.world_transforms(qq)
        poses = [Ts[f] for f in frames]
        es, pos, rot = [], [], []
        for (wp, wr), Tk, Tt in zip(w, poses, Tts):
            p_err = (Tt if Tt.shape[-1] == 3 else Tt[..., :3, 3]) - Tk[..., :3, 3]
            r_err = torch.zeros_like(p_err) if wr == 0 else _world_rotation_error(Tk[..., :3, :3], Tt[..., :3, :3])
            es += [wp * p_err, wr * r_err]
            pos.append(p_err.norm(dim=-1) if wp > 0 else torch.zeros_like(p_err[..., 0]))
            rot.append(r_err.norm(dim=-1))
        return torch.cat(es, -1), torch.stack(pos, -1).amax(-1), torch.stack(rot, -1).amax(-1), Ts

    def normal_terms(qq, e, Ts):
        """H = JeᵀJe and g = Jeᵀe of the stacked Jacobian (Python path: from the world transforms Ts)."""
        blocks = []
        for k, (wp, wr) in enumerate(w):
            J = fk._jacobian(Ts, frames[k], "pk")
            Jr = torch.zeros_like(J[..., 3:, :]) if wr == 0 else wr * (so3.jac_right_inv(e[..., 6 * k + 3:6 * k + 6] / wr) @ J[..., 3:, :])
            blocks += [wp * J[..., :3, :], Jr]
        Je = -torch.cat(blocks, -2) * moving
        return Je.mT @ Je, (Je.mT @ e[..., None])[..., 0]

    # with the C++ ops, one torchlie::ik_terms call per target frame gives its error and H, g (summed over
    # the frames; through the mimic map and the joint mask); a position target is a pose with w_r = 0
    if use_op:
        poses = []
        for t in Tts:  # materialised once (the op would copy an expanded target on every call)
            if t.shape[-1] == 3:
                P = torch.eye(4, dtype=dtype, device=device).expand(*t.shape[:-1], 4, 4).clone()
                P[..., :3, 3] = t
                t = P
            poses.append(t.contiguous())
        Tts = poses
        wmask = moving[:, None] * moving[None, :]

        def evaluate(qq, Tts):  # noqa: F811 - the C++ path's
            qa = fk._all_q(qq)
            es, pos, rot, H, g = [], [], [], 0.0, 0.0
            for k, ((wp, wr), Tt) in enumerate(zip(w, Tts)):
                ek, Hk, gk = ops["ik_terms"](qa, fk.local_terms, fk.screws, fk._fk_tree, Tt, frames[k], wp, wr)
                es.append(ek)
                pos.append(ek[..., :3].norm(dim=-1) / wp if wp > 0 else torch.zeros_like(ek[..., 0]))
                rot.append(ek[..., 3:].norm(dim=-1) / wr if wr > 0 else torch.zeros_like(ek[..., 0]))
                H, g = H + Hk, g + gk
            if fk._has_mimic:
                H, g = fk.mimic_matrix.mT @ H @ fk.mimic_matrix, g @ fk.mimic_matrix
            return torch.cat(es, -1), torch.stack(pos, -1).amax(-1), torch.stack(rot, -1).amax(-1), (H * wmask, g * moving)

    q = sample(start.expand(N, R, n).clone())
    if q0 is not None:
        q[:, 0] = start[:, 0]
    q = clamp(q)
    # results, filled in as targets finish
    out_q = q[:, 0].clone()
    out_pos = torch.full((N,), float("inf"), dtype=dtype, device=device)
    out_rot = torch.full((N,), float("inf"), dtype=dtype, device=device)
    out_it = torch.zeros(N, dtype=torch.long, device=device)
    active = torch.arange(N, device=device)
    lam = torch.full((N, R), damping, dtype=dtype, device=device)
    # the smallest damping: JᵀJ of a redundant arm is singular, so λ·(I + diag JᵀJ) must stay above rounding
    lam_min = max(1e-9, 100.0 * torch.finfo(dtype).eps)
    rejected = torch.zeros((N, R), dtype=torch.long, device=device)
    history = []
    finished = torch.zeros(N, dtype=torch.bool, device=device)
    with torch.no_grad():
        e, pos, rot, Ts = evaluate(q, Tts)  # Ts: the world transforms (Python path) or H, g (C++ path)
        cost = (e * e).sum(-1)
        for it in range(max_iters + 1):
            conv = (pos < tol_pos) & (rot < tol_rot)
            # record every active target's best start so far; finished targets leave the batch (fixed mode:
            # their results stop changing, and they stay in the batch)
            best = torch.where(conv, torch.zeros_like(cost), cost).argmin(-1)
            idx = torch.arange(len(active), device=device)
            if early_exit:
                out_q[active], out_pos[active], out_rot[active] = q[idx, best], pos[idx, best], rot[idx, best]
                out_it[active] = it
            else:
                open_ = ~finished
                out_q = torch.where(open_[:, None], q[idx, best], out_q)
                out_pos, out_rot = torch.where(open_, pos[idx, best], out_pos), torch.where(open_, rot[idx, best], out_rot)
                out_it = torch.where(open_, torch.full_like(out_it, it), out_it)
                finished = finished | conv.any(-1)
            done = conv.any(-1)
            history.append(torch.where(torch.isfinite(out_pos), out_pos, 0.0).median())
            if it == max_iters or (early_exit and bool(done.all())):
                break
            if early_exit and bool(done.any()):
                keep = ~done
                active, q, e, pos, rot, cost, lam, rejected, start = (
                    x[keep] for x in (active, q, e, pos, rot, cost, lam, rejected, start))
                Tts = [t[keep] for t in Tts]
                Ts = tuple(T[keep] for T in Ts) if use_op else [T[keep] for T in Ts]
            H, g = Ts if use_op else normal_terms(q, e, Ts)
            D = eye + torch.diag_embed(H.diagonal(dim1=-2, dim2=-1))
            A = H + lam[..., None, None] * D
            step = _damped_step(A, g) * moving
            if joint_limits:
                # active set: joints at a limit that the step pushes outward are held, the rest re-solved
                held = ((q <= lo) & (step < 0)) | ((q >= hi) & (step > 0))
                free = (~held).to(dtype) * moving
                A = A * free[..., :, None] * free[..., None, :] + torch.diag_embed(1.0 - free)
                step = _damped_step(A, g * free) * free
            q_new = clamp(q + step)
            if early_exit:
                stuck = rejected >= restart_after
                q_new = torch.where(stuck[..., None], clamp(sample(start.expand_as(q))), q_new)
            else:  # no restarts: no random draws in the loop
                stuck = torch.zeros_like(rejected, dtype=torch.bool)
            e_new, pos_new, rot_new, Ts_new = evaluate(q_new, Tts)
            cost_new = (e_new * e_new).sum(-1)
            accept = (cost_new < cost) | stuck
            q = torch.where(accept[..., None], q_new, q)
            e = torch.where(accept[..., None], e_new, e)
            pos, rot = torch.where(accept, pos_new, pos), torch.where(accept, rot_new, rot)
            cost = torch.where(accept, cost_new, cost)
            if use_op:  # H (..., n, n) and g (..., n)
                Ts = (torch.where(accept[..., None, None], Ts_new[0], Ts[0]), torch.where(accept[..., None], Ts_new[1], Ts[1]))
            else:
                Ts = [torch.where(accept[..., None, None], a, b) for a, b in zip(Ts_new, Ts)]
            lam = torch.where(stuck, torch.full_like(lam, damping), torch.where(accept, lam / 3.0, lam * 4.0)).clamp(lam_min, 1e9)
            rejected = torch.where(accept, torch.zeros_like(rejected), rejected + 1)
    converged = (out_pos < tol_pos) & (out_rot < tol_rot)
    return IKResult(
        q=out_q.reshape(*batch, n), converged=converged.reshape(batch), pos_err=out_pos.reshape(batch),
        rot_err=out_rot.reshape(batch), iterations=out_it.reshape(batch), err_history=torch.stack(history),
    )


def _ik_targets(fk, T_target, frame, where):
    """{frame name: target} from one target (of ``frame``, default the last frame) or a mapping."""
    if isinstance(T_target, Mapping):
        if frame is not None:
            raise ValueError(f"{where}: frame names the frame of a single T_target; a mapping's keys name its frames")
        if not T_target:
            raise ValueError(f"{where}: T_target must map at least one frame to its target")
        targets = dict(T_target)
    else:
        targets = {frame if frame is not None else fk.frame_names[-1]: T_target}
    fk.frame_indices(list(targets))  # a frame that does not exist raises, naming the chain's frames
    return targets


def _ik_batch(targets, where) -> torch.Size:
    """The one batch shape of the targets (each a pose (..., 4, 4) or a position (..., 3))."""
    batch = None
    for key, t in targets.items():
        pose = isinstance(t, torch.Tensor) and t.dim() >= 2 and tuple(t.shape[-2:]) == (4, 4)
        if not (pose or (isinstance(t, torch.Tensor) and t.dim() >= 1 and t.shape[-1] == 3)):
            shape = tuple(t.shape) if isinstance(t, torch.Tensor) else type(t).__name__
            raise ValueError(f"{where}: the target of frame {key!r} must be a pose (..., 4, 4) or a position (..., 3),"
                             f" got {shape}")
        b = t.shape[:-2] if pose else t.shape[:-1]
        if batch is not None and b != batch:
            raise ValueError(f"{where}: every target must have one batch shape, got {tuple(batch)} and {tuple(b)}"
                             f" (frame {key!r})")
        batch = b
    return batch


def _ik_weights(targets, weights, where):
    """(position weight, orientation weight) per target; a position target has no orientation part."""
    weights = dict(weights or {})
    unknown = [k for k in weights if k not in targets]
    if unknown:
        raise ValueError(f"{where}: weights name frames without a target: {unknown}; the targets are {list(targets)}")
    out = []
    for key, t in targets.items():
        wp, wr = weights.get(key, (1.0, 1.0))
        if tuple(t.shape[-2:]) != (4, 4):
            wr = 0.0
        if not (wp >= 0 and wr >= 0 and wp + wr > 0):
            raise ValueError(f"{where}: weights[{key!r}] must be two weights ≥ 0, not both 0, got {(wp, wr)}")
        out.append((float(wp), float(wr)))
    return out


def _ik_terms(q: Tensor, terms: Tensor, screws: Tensor, tree, T_target: Tensor, frame: int, w_pos: float,
              w_rot: float):
    """One IK target's weighted world error e ``(..., 6)`` = [w_p·(p* − p), w_r·log(R*·Rᵀ)], and the normal
    equations' terms H = JeᵀJe ``(..., n, n)`` and g = Jeᵀe ``(..., n)`` of its Jacobian
    Je = −[w_p·J_v; w_r·Jr⁻¹(log(R*·Rᵀ))·J_ω] (docs/theory.md eq. 55; csrc/kinematics.h ik_terms_element)."""
    Ts = list(_fk_forward(q, terms, screws, tree).unbind(-3))
    J, T = _frame_jacobian(Ts, screws, tree, frame, "pk"), Ts[frame]
    r = _world_rotation_error(T[..., :3, :3], T_target[..., :3, :3])
    e = torch.cat([w_pos * (T_target[..., :3, 3] - T[..., :3, 3]), w_rot * r], -1)
    Je = -torch.cat([w_pos * J[..., :3, :], w_rot * (so3.jac_right_inv(r) @ J[..., 3:, :])], -2)
    return e, Je.mT @ Je, (Je.mT @ e[..., None])[..., 0]


def _damped_step(A: Tensor, g: Tensor) -> Tensor:
    """−A⁻¹·g, and 0 for a start whose A is singular in this precision (the step is then rejected and λ grows)."""
    x, info = torch.linalg.solve_ex(A, g)
    return torch.where((info == 0)[..., None], -x, torch.zeros_like(x))


def from_transform3d(tf) -> Tensor:
    """``pk.Transform3d`` → ``(N, 4, 4)`` tensor (its ``get_matrix()``, column-vector convention)."""
    return tf.get_matrix()


def to_transform3d(T: Tensor):
    """``(..., 4, 4)`` tensor → ``pk.Transform3d`` (leading dims flattened into its batch)."""
    import pytorch_kinematics as pk

    return pk.Transform3d(matrix=T.reshape(-1, 4, 4), dtype=T.dtype, device=T.device)
