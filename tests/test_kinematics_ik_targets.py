"""solve_ik with several target frames, position-only and orientation-only targets, weights and a joint
mask, on a tree robot (two branches) and the Panda; and the errors of its arguments."""

import pytest
import torch

pk = pytest.importorskip("pytorch_kinematics", reason="pytorch-kinematics is a test extra")
pybullet_data = pytest.importorskip("pybullet_data", reason="pybullet is a test extra")

from torchlie import kinematics as kin  # noqa: E402
from helpers import TREE_URDF  # noqa: E402
from test_kinematics import chain, random_q, serial  # noqa: E402

pytestmark = pytest.mark.both_backends


def _rot_err(R, R_target):
    return torch.linalg.matrix_norm(R - R_target)  # 0 iff equal; small angles: ≈ √2·angle


def test_two_branches_reach_a_pose_and_a_position_at_once():
    fk = kin.ForwardKinematics(chain("tree"))
    q_true = random_q(fk, 30, seed=1)
    T = fk(q_true, frames=["left", "right"])
    targets = {"left": T[:, 0], "right": T[:, 1, :3, 3]}  # a pose for one branch, a position for the other
    res = kin.solve_ik(fk, targets, generator=torch.Generator().manual_seed(0))
    assert res.converged.all(), res.converged.float().mean()
    got = fk(res.q, frames=["left", "right"])
    assert ((got[:, 0, :3, 3] - T[:, 0, :3, 3]).norm(dim=-1) < 1e-4).all()
    assert (_rot_err(got[:, 0, :3, :3], T[:, 0, :3, :3]) < 2e-3).all()
    assert ((got[:, 1, :3, 3] - T[:, 1, :3, 3]).norm(dim=-1) < 1e-4).all()
    assert (res.pos_err < 1e-4).all() and (res.rot_err < 1e-3).all()


def test_position_only_orientation_only_and_held_joints_on_the_panda():
    fk = kin.ForwardKinematics(serial("panda"))
    q_true = random_q(fk, 20, seed=2)
    T = fk(q_true, frames=["panda_hand"])[:, 0]
    gen = torch.Generator().manual_seed(1)
    pos_only = kin.solve_ik(fk, {"panda_hand": T[:, :3, 3]}, generator=gen)
    assert pos_only.converged.all() and (pos_only.rot_err == 0).all()
    reached = fk(pos_only.q, frames=["panda_hand"])[:, 0]
    assert ((reached[:, :3, 3] - T[:, :3, 3]).norm(dim=-1) < 1e-4).all()
    rot_only = kin.solve_ik(fk, {"panda_hand": T}, weights={"panda_hand": (0.0, 1.0)}, generator=gen)
    assert rot_only.converged.all() and (rot_only.pos_err == 0).all()
    reached = fk(rot_only.q, frames=["panda_hand"])[:, 0]
    assert (_rot_err(reached[:, :3, :3], T[:, :3, :3]) < 2e-3).all()
    # joints 0 and 6 held at q0 (the true values, so the goals stay reachable); the others move
    q0 = q_true.clone()
    q0[:, 1:6] = random_q(fk, 20, seed=3)[:, 1:6]
    mask = torch.tensor([False, True, True, True, True, True, False])
    held = kin.solve_ik(fk, T, q0, joint_mask=mask, generator=gen)
    assert torch.equal(held.q[:, ~mask], q0[:, ~mask])
    assert held.converged.float().mean() >= 0.9  # a 5-joint arm reaching 6-DOF poses from random starts


def test_weights_scale_the_residual_not_the_tolerances():
    fk = kin.ForwardKinematics(chain("tree"))
    q_true = random_q(fk, 10, seed=4)
    T = fk(q_true, frames=["left", "right"])
    res = kin.solve_ik(fk, {"left": T[:, 0], "right": T[:, 1]}, weights={"left": (10.0, 0.1)},
                       generator=torch.Generator().manual_seed(2))
    assert res.converged.all() and (res.pos_err < 1e-4).all() and (res.rot_err < 1e-3).all()


def test_bad_targets_weights_and_masks_name_the_function_and_the_expected_form():
    fk = kin.ForwardKinematics(chain("tree"))
    T = fk(random_q(fk, 3), frames=["left", "right"])
    fn = r"torchlie\.kinematics\.solve_ik: "
    with pytest.raises(ValueError, match=r"kinematics: no frame\(s\) \['nope'\]"):
        kin.solve_ik(fk, {"nope": T[:, 0]})
    with pytest.raises(ValueError, match=fn + r"the target of frame 'left' must be a pose \(\.\.\., 4, 4\) or a position"):
        kin.solve_ik(fk, {"left": T[:, 0, :2]})
    with pytest.raises(ValueError, match=fn + r"every target must have one batch shape, got \(3,\) and \(2,\)"):
        kin.solve_ik(fk, {"left": T[:, 0], "right": T[:2, 1]})
    with pytest.raises(ValueError, match=fn + r"weights name frames without a target: \['camera'\]"):
        kin.solve_ik(fk, {"left": T[:, 0]}, weights={"camera": (1.0, 1.0)})
    with pytest.raises(ValueError, match=fn + r"weights\['left'\] must be two weights ≥ 0, not both 0"):
        kin.solve_ik(fk, {"left": T[:, 0]}, weights={"left": (0.0, 0.0)})
    with pytest.raises(ValueError, match=fn + r"joint_mask must be 4 bools \(True: the joint moves\)"):
        kin.solve_ik(fk, T[:, 0], frame="left", joint_mask=[True, False])
    with pytest.raises(ValueError, match=fn + r"joint_mask holds joints at their value in q0; give q0"):
        kin.solve_ik(fk, T[:, 0], frame="left", joint_mask=[True, False, True, True])
    with pytest.raises(ValueError, match=fn + r"frame names the frame of a single T_target"):
        kin.solve_ik(fk, {"left": T[:, 0]}, frame="left")
    with pytest.raises(ValueError, match=fn + r"T_target must map at least one frame"):
        kin.solve_ik(fk, {})


def test_fixed_iteration_mode_has_no_host_syncs_and_compiles_fullgraph():
    import torch._dynamo

    fk = kin.ForwardKinematics(serial("iiwa"))
    T = fk(random_q(fk, 40, seed=5), frames=["lbr_iiwa_link_7"])[:, 0]

    def solve(T):
        return kin.solve_ik(fk, T, max_iters=4, num_retries=4, early_exit=False)

    torch.manual_seed(0)
    eager = solve(T)
    assert len(eager.err_history) == 5 and (eager.iterations <= 4).all()
    torch._dynamo.reset()
    compiled = torch.compile(solve, fullgraph=True, backend="aot_eager")  # a graph break or a sync would raise
    torch.manual_seed(0)
    got = compiled(T)
    torch._dynamo.reset()
    for a, b in ((got.q, eager.q), (got.pos_err, eager.pos_err), (got.iterations, eager.iterations)):
        assert torch.allclose(a.double(), b.double(), atol=1e-9)
    # the same solver, more iterations, reaches the goals (no restarts: the starts are drawn once)
    torch.manual_seed(1)
    res = kin.solve_ik(fk, T, max_iters=40, num_retries=8, early_exit=False)
    assert res.converged.float().mean() >= 0.95
