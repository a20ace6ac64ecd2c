// Generated from torchlie/_common.py (THRESHOLDS, _TAYLOR), torchlie/sim3.py (_W_SERIES) and
// the group table (torchlie/_group.py) by
//   python -c "import torchlie._cpp as c; c.write_constants()"
// Do not edit: tests/test_cpp.py checks that this file is current.
#pragma once

#include <c10/macros/Macros.h>

#include <cstdint>

namespace torchlie {

// the real type of a scalar or of a SIMD pack (simd.h specialises it for its packs)
template <typename T>
struct Real {
  using type = T;
};

template <typename T>
struct Threshold;

// torch.float32: Taylor branch below s = θ² = small, 7 terms; SO(3) log near π below cos θ = pi_cos
template <>
struct Threshold<float> {
  static constexpr double small = 1.0;
  static constexpr double pi_cos = -0.5;
};

// torch.float64: Taylor branch below s = θ² = small, 11 terms; SO(3) log near π below cos θ = pi_cos
template <>
struct Threshold<double> {
  static constexpr double small = 1.0;
  static constexpr double pi_cos = -0.5;
};

template <typename T>
struct Sim3Threshold;

// torch.float32, Sim(3)'s W (torchlie/_common.py THRESHOLDS sim3_*): the double series below ζ = σ² + θ² = small (a and a':
// below σ² = small), with the terms θ²ⁿσᵐ of weight 2n + m ≤ 12
template <>
struct Sim3Threshold<float> {
  static constexpr double small = 1.0;
  static constexpr int weight = 12;
};

// torch.float64, Sim(3)'s W (torchlie/_common.py THRESHOLDS sim3_*): the double series below ζ = σ² + θ² = small (a and a':
// below σ² = small), with the terms θ²ⁿσᵐ of weight 2n + m ≤ 20
template <>
struct Sim3Threshold<double> {
  static constexpr double small = 1.0;
  static constexpr int weight = 20;
};

// The groups with C++ kernels, from torchlie/_group.py (each Group's name, dof, n and the number of
// entries of an element its maps read): X(grp, Grp, DOF, N, READ, ...) for each, the rest passed on
#define TORCHLIE_GROUPS(X, ...) \
  X(so2, SO2, 1, 2, 4, __VA_ARGS__) \
  X(so3, SO3, 3, 3, 9, __VA_ARGS__) \
  X(se2, SE2, 3, 3, 6, __VA_ARGS__) \
  X(se3, SE3, 6, 4, 12, __VA_ARGS__) \
  X(sim3, SIM3, 7, 4, 12, __VA_ARGS__)

// The schemas of every group's ops (torchlie/_cpp.py SCHEMAS)
#define TORCHLIE_SCHEMA_exp "(Tensor x) -> Tensor"
#define TORCHLIE_SCHEMA_log "(Tensor X) -> Tensor"
#define TORCHLIE_SCHEMA_exp_backward "(Tensor grad, Tensor x) -> Tensor"
#define TORCHLIE_SCHEMA_log_backward "(Tensor grad, Tensor X, Tensor xi) -> Tensor"
#define TORCHLIE_SCHEMA_exp_backward_vjp "(Tensor grad_out, Tensor grad, Tensor x) -> (Tensor, Tensor)"
#define TORCHLIE_SCHEMA_log_backward_vjp "(Tensor grad_out, Tensor grad, Tensor X, Tensor xi) -> (Tensor, Tensor, Tensor)"
#define TORCHLIE_SCHEMA_exp_jvp "(Tensor x, Tensor t) -> Tensor"
#define TORCHLIE_SCHEMA_log_jvp "(Tensor X, Tensor xi, Tensor dX) -> Tensor"
// The schemas of the kinematics ops (torchlie/_cpp.py KINEMATICS_SCHEMAS)
#define TORCHLIE_SCHEMA_fk "(Tensor q, Tensor terms, Tensor screws, int[] tree) -> Tensor"
#define TORCHLIE_SCHEMA_fk_backward "(Tensor grad, Tensor T, Tensor screws, int[] tree) -> Tensor"
#define TORCHLIE_SCHEMA_fk_backward_vjp "(Tensor grad_out, Tensor grad, Tensor T, Tensor screws, int[] tree) -> (Tensor, Tensor)"
#define TORCHLIE_SCHEMA_fk_jacobian "(Tensor q, Tensor terms, Tensor screws, int[] tree, int frame, int kind) -> Tensor"
#define TORCHLIE_SCHEMA_ik_terms "(Tensor q, Tensor terms, Tensor screws, int[] tree, Tensor T_target, int frame, float w_pos, float w_rot) -> (Tensor, Tensor, Tensor)"

// The trailing shape of an op's input or output (rank ≤ 3; rank 0: one entry per batch element)
struct Trailing {
  int rank;
  int64_t d[3];
};

// The element ops (torchlie/_elementwise.py) by their number of inputs: X(name, Name, ...) for each;
// csrc/rotation.h has the kernels <Name>Op and <Name>BackwardOp
#define TORCHLIE_ELEMENT_OPS1(X, ...) \
  X(so2_inverse, So2Inverse, __VA_ARGS__) \
  X(so2_jac_right, So2JacRight, __VA_ARGS__) \
  X(so2_jac_right_inv, So2JacRightInv, __VA_ARGS__) \
  X(so2_jac_left, So2JacLeft, __VA_ARGS__) \
  X(so2_jac_left_inv, So2JacLeftInv, __VA_ARGS__) \
  X(so2_adjoint, So2Adjoint, __VA_ARGS__) \
  X(so3_project, So3Project, __VA_ARGS__) \
  X(so3_inverse, So3Inverse, __VA_ARGS__) \
  X(so3_jac_right, So3JacRight, __VA_ARGS__) \
  X(so3_jac_right_inv, So3JacRightInv, __VA_ARGS__) \
  X(so3_jac_left, So3JacLeft, __VA_ARGS__) \
  X(so3_jac_left_inv, So3JacLeftInv, __VA_ARGS__) \
  X(so3_adjoint, So3Adjoint, __VA_ARGS__) \
  X(so3_to_quaternion, So3ToQuaternion, __VA_ARGS__) \
  X(so3_from_quaternion, So3FromQuaternion, __VA_ARGS__) \
  X(se2_inverse, Se2Inverse, __VA_ARGS__) \
  X(se2_jac_right, Se2JacRight, __VA_ARGS__) \
  X(se2_jac_right_inv, Se2JacRightInv, __VA_ARGS__) \
  X(se2_jac_left, Se2JacLeft, __VA_ARGS__) \
  X(se2_jac_left_inv, Se2JacLeftInv, __VA_ARGS__) \
  X(se2_adjoint, Se2Adjoint, __VA_ARGS__) \
  X(se3_inverse, Se3Inverse, __VA_ARGS__) \
  X(se3_jac_right, Se3JacRight, __VA_ARGS__) \
  X(se3_jac_right_inv, Se3JacRightInv, __VA_ARGS__) \
  X(se3_jac_left, Se3JacLeft, __VA_ARGS__) \
  X(se3_jac_left_inv, Se3JacLeftInv, __VA_ARGS__) \
  X(se3_adjoint, Se3Adjoint, __VA_ARGS__) \
  X(sim3_inverse, Sim3Inverse, __VA_ARGS__) \
  X(sim3_jac_right, Sim3JacRight, __VA_ARGS__) \
  X(sim3_jac_right_inv, Sim3JacRightInv, __VA_ARGS__) \
  X(sim3_jac_left, Sim3JacLeft, __VA_ARGS__) \
  X(sim3_jac_left_inv, Sim3JacLeftInv, __VA_ARGS__) \
  X(sim3_adjoint, Sim3Adjoint, __VA_ARGS__) \
  X(so3_from_sixd, So3FromSixd, __VA_ARGS__) \
  X(so3_from_symmetric, So3FromSymmetric, __VA_ARGS__) \
  X(so3_angle, So3Angle, __VA_ARGS__)

#define TORCHLIE_ELEMENT_OPS2(X, ...) \
  X(so2_compose, So2Compose, __VA_ARGS__) \
  X(so2_minus, So2Minus, __VA_ARGS__) \
  X(so2_act, So2Act, __VA_ARGS__) \
  X(so2_plus, So2Plus, __VA_ARGS__) \
  X(so3_compose, So3Compose, __VA_ARGS__) \
  X(so3_minus, So3Minus, __VA_ARGS__) \
  X(so3_act, So3Act, __VA_ARGS__) \
  X(so3_plus, So3Plus, __VA_ARGS__) \
  X(se2_compose, Se2Compose, __VA_ARGS__) \
  X(se2_minus, Se2Minus, __VA_ARGS__) \
  X(se2_act, Se2Act, __VA_ARGS__) \
  X(se2_plus, Se2Plus, __VA_ARGS__) \
  X(se3_compose, Se3Compose, __VA_ARGS__) \
  X(se3_minus, Se3Minus, __VA_ARGS__) \
  X(se3_act, Se3Act, __VA_ARGS__) \
  X(se3_plus, Se3Plus, __VA_ARGS__) \
  X(sim3_compose, Sim3Compose, __VA_ARGS__) \
  X(sim3_minus, Sim3Minus, __VA_ARGS__) \
  X(sim3_act, Sim3Act, __VA_ARGS__) \
  X(sim3_plus, Sim3Plus, __VA_ARGS__) \
  X(so3_relative_angle, So3RelativeAngle, __VA_ARGS__) \
  X(so3_chordal, So3Chordal, __VA_ARGS__)

// Their trailing shapes: the inputs' and the output's, of the op and of its backward (the gradient first)
struct So2ComposeShapes {
  static constexpr Trailing in[2] = {{2, {2, 2, 0}}, {2, {2, 2, 0}}};
  static constexpr Trailing out = {2, {2, 2, 0}};
  static constexpr Trailing backward_in[3] = {{2, {2, 2, 0}}, {2, {2, 2, 0}}, {2, {2, 2, 0}}};
  static constexpr Trailing backward_out = {3, {2, 2, 2}};
  static constexpr Trailing jvp_in[3] = {{2, {2, 2, 0}}, {2, {2, 2, 0}}, {3, {2, 2, 2}}};
};
struct So2InverseShapes {
  static constexpr Trailing in[1] = {{2, {2, 2, 0}}};
  static constexpr Trailing out = {2, {2, 2, 0}};
  static constexpr Trailing backward_in[2] = {{2, {2, 2, 0}}, {2, {2, 2, 0}}};
  static constexpr Trailing backward_out = {2, {2, 2, 0}};
  static constexpr Trailing jvp_in[2] = {{2, {2, 2, 0}}, {2, {2, 2, 0}}};
};
struct So2MinusShapes {
  static constexpr Trailing in[2] = {{2, {2, 2, 0}}, {2, {2, 2, 0}}};
  static constexpr Trailing out = {1, {1, 0, 0}};
  static constexpr Trailing backward_in[3] = {{1, {1, 0, 0}}, {2, {2, 2, 0}}, {2, {2, 2, 0}}};
  static constexpr Trailing backward_out = {3, {2, 2, 2}};
};
struct So2ActShapes {
  static constexpr Trailing in[2] = {{2, {2, 2, 0}}, {1, {2, 0, 0}}};
  static constexpr Trailing out = {1, {2, 0, 0}};
  static constexpr Trailing backward_in[3] = {{1, {2, 0, 0}}, {2, {2, 2, 0}}, {1, {2, 0, 0}}};
  static constexpr Trailing backward_out = {1, {6, 0, 0}};
  static constexpr Trailing jvp_in[3] = {{2, {2, 2, 0}}, {1, {2, 0, 0}}, {1, {6, 0, 0}}};
};
struct So2PlusShapes {
  static constexpr Trailing in[2] = {{2, {2, 2, 0}}, {1, {1, 0, 0}}};
  static constexpr Trailing out = {2, {2, 2, 0}};
  static constexpr Trailing backward_in[3] = {{2, {2, 2, 0}}, {2, {2, 2, 0}}, {1, {1, 0, 0}}};
  static constexpr Trailing backward_out = {1, {5, 0, 0}};
  static constexpr Trailing jvp_in[3] = {{2, {2, 2, 0}}, {1, {1, 0, 0}}, {1, {5, 0, 0}}};
};
struct So2JacRightShapes {
  static constexpr Trailing in[1] = {{1, {1, 0, 0}}};
  static constexpr Trailing out = {2, {1, 1, 0}};
  static constexpr Trailing backward_in[2] = {{2, {1, 1, 0}}, {1, {1, 0, 0}}};
  static constexpr Trailing backward_out = {1, {1, 0, 0}};
  static constexpr Trailing jvp_in[2] = {{1, {1, 0, 0}}, {1, {1, 0, 0}}};
};
struct So2JacRightInvShapes {
  static constexpr Trailing in[1] = {{1, {1, 0, 0}}};
  static constexpr Trailing out = {2, {1, 1, 0}};
  static constexpr Trailing backward_in[2] = {{2, {1, 1, 0}}, {1, {1, 0, 0}}};
  static constexpr Trailing backward_out = {1, {1, 0, 0}};
  static constexpr Trailing jvp_in[2] = {{1, {1, 0, 0}}, {1, {1, 0, 0}}};
};
struct So2JacLeftShapes {
  static constexpr Trailing in[1] = {{1, {1, 0, 0}}};
  static constexpr Trailing out = {2, {1, 1, 0}};
  static constexpr Trailing backward_in[2] = {{2, {1, 1, 0}}, {1, {1, 0, 0}}};
  static constexpr Trailing backward_out = {1, {1, 0, 0}};
  static constexpr Trailing jvp_in[2] = {{1, {1, 0, 0}}, {1, {1, 0, 0}}};
};
struct So2JacLeftInvShapes {
  static constexpr Trailing in[1] = {{1, {1, 0, 0}}};
  static constexpr Trailing out = {2, {1, 1, 0}};
  static constexpr Trailing backward_in[2] = {{2, {1, 1, 0}}, {1, {1, 0, 0}}};
  static constexpr Trailing backward_out = {1, {1, 0, 0}};
  static constexpr Trailing jvp_in[2] = {{1, {1, 0, 0}}, {1, {1, 0, 0}}};
};
struct So2AdjointShapes {
  static constexpr Trailing in[1] = {{2, {2, 2, 0}}};
  static constexpr Trailing out = {2, {1, 1, 0}};
  static constexpr Trailing backward_in[2] = {{2, {1, 1, 0}}, {2, {2, 2, 0}}};
  static constexpr Trailing backward_out = {2, {2, 2, 0}};
  static constexpr Trailing jvp_in[2] = {{2, {2, 2, 0}}, {2, {2, 2, 0}}};
};
struct So3ProjectShapes {
  static constexpr Trailing in[1] = {{2, {3, 3, 0}}};
  static constexpr Trailing out = {2, {3, 3, 0}};
  static constexpr Trailing backward_in[2] = {{2, {3, 3, 0}}, {2, {3, 3, 0}}};
  static constexpr Trailing backward_out = {2, {3, 3, 0}};
};
struct So3ComposeShapes {
  static constexpr Trailing in[2] = {{2, {3, 3, 0}}, {2, {3, 3, 0}}};
  static constexpr Trailing out = {2, {3, 3, 0}};
  static constexpr Trailing backward_in[3] = {{2, {3, 3, 0}}, {2, {3, 3, 0}}, {2, {3, 3, 0}}};
  static constexpr Trailing backward_out = {3, {2, 3, 3}};
  static constexpr Trailing jvp_in[3] = {{2, {3, 3, 0}}, {2, {3, 3, 0}}, {3, {2, 3, 3}}};
};
struct So3InverseShapes {
  static constexpr Trailing in[1] = {{2, {3, 3, 0}}};
  static constexpr Trailing out = {2, {3, 3, 0}};
  static constexpr Trailing backward_in[2] = {{2, {3, 3, 0}}, {2, {3, 3, 0}}};
  static constexpr Trailing backward_out = {2, {3, 3, 0}};
  static constexpr Trailing jvp_in[2] = {{2, {3, 3, 0}}, {2, {3, 3, 0}}};
};
struct So3MinusShapes {
  static constexpr Trailing in[2] = {{2, {3, 3, 0}}, {2, {3, 3, 0}}};
  static constexpr Trailing out = {1, {3, 0, 0}};
  static constexpr Trailing backward_in[3] = {{1, {3, 0, 0}}, {2, {3, 3, 0}}, {2, {3, 3, 0}}};
  static constexpr Trailing backward_out = {3, {2, 3, 3}};
};
struct So3ActShapes {
  static constexpr Trailing in[2] = {{2, {3, 3, 0}}, {1, {3, 0, 0}}};
  static constexpr Trailing out = {1, {3, 0, 0}};
  static constexpr Trailing backward_in[3] = {{1, {3, 0, 0}}, {2, {3, 3, 0}}, {1, {3, 0, 0}}};
  static constexpr Trailing backward_out = {1, {12, 0, 0}};
  static constexpr Trailing jvp_in[3] = {{2, {3, 3, 0}}, {1, {3, 0, 0}}, {1, {12, 0, 0}}};
};
struct So3PlusShapes {
  static constexpr Trailing in[2] = {{2, {3, 3, 0}}, {1, {3, 0, 0}}};
  static constexpr Trailing out = {2, {3, 3, 0}};
  static constexpr Trailing backward_in[3] = {{2, {3, 3, 0}}, {2, {3, 3, 0}}, {1, {3, 0, 0}}};
  static constexpr Trailing backward_out = {1, {12, 0, 0}};
  static constexpr Trailing jvp_in[3] = {{2, {3, 3, 0}}, {1, {3, 0, 0}}, {1, {12, 0, 0}}};
};
struct So3JacRightShapes {
  static constexpr Trailing in[1] = {{1, {3, 0, 0}}};
  static constexpr Trailing out = {2, {3, 3, 0}};
  static constexpr Trailing backward_in[2] = {{2, {3, 3, 0}}, {1, {3, 0, 0}}};
  static constexpr Trailing backward_out = {1, {3, 0, 0}};
  static constexpr Trailing jvp_in[2] = {{1, {3, 0, 0}}, {1, {3, 0, 0}}};
};
struct So3JacRightInvShapes {
  static constexpr Trailing in[1] = {{1, {3, 0, 0}}};
  static constexpr Trailing out = {2, {3, 3, 0}};
  static constexpr Trailing backward_in[2] = {{2, {3, 3, 0}}, {1, {3, 0, 0}}};
  static constexpr Trailing backward_out = {1, {3, 0, 0}};
  static constexpr Trailing jvp_in[2] = {{1, {3, 0, 0}}, {1, {3, 0, 0}}};
};
struct So3JacLeftShapes {
  static constexpr Trailing in[1] = {{1, {3, 0, 0}}};
  static constexpr Trailing out = {2, {3, 3, 0}};
  static constexpr Trailing backward_in[2] = {{2, {3, 3, 0}}, {1, {3, 0, 0}}};
  static constexpr Trailing backward_out = {1, {3, 0, 0}};
  static constexpr Trailing jvp_in[2] = {{1, {3, 0, 0}}, {1, {3, 0, 0}}};
};
struct So3JacLeftInvShapes {
  static constexpr Trailing in[1] = {{1, {3, 0, 0}}};
  static constexpr Trailing out = {2, {3, 3, 0}};
  static constexpr Trailing backward_in[2] = {{2, {3, 3, 0}}, {1, {3, 0, 0}}};
  static constexpr Trailing backward_out = {1, {3, 0, 0}};
  static constexpr Trailing jvp_in[2] = {{1, {3, 0, 0}}, {1, {3, 0, 0}}};
};
struct So3AdjointShapes {
  static constexpr Trailing in[1] = {{2, {3, 3, 0}}};
  static constexpr Trailing out = {2, {3, 3, 0}};
  static constexpr Trailing backward_in[2] = {{2, {3, 3, 0}}, {2, {3, 3, 0}}};
  static constexpr Trailing backward_out = {2, {3, 3, 0}};
  static constexpr Trailing jvp_in[2] = {{2, {3, 3, 0}}, {2, {3, 3, 0}}};
};
struct So3ToQuaternionShapes {
  static constexpr Trailing in[1] = {{2, {3, 3, 0}}};
  static constexpr Trailing out = {1, {4, 0, 0}};
  static constexpr Trailing backward_in[2] = {{1, {4, 0, 0}}, {2, {3, 3, 0}}};
  static constexpr Trailing backward_out = {2, {3, 3, 0}};
  static constexpr Trailing jvp_in[2] = {{2, {3, 3, 0}}, {2, {3, 3, 0}}};
};
struct So3FromQuaternionShapes {
  static constexpr Trailing in[1] = {{1, {4, 0, 0}}};
  static constexpr Trailing out = {2, {3, 3, 0}};
  static constexpr Trailing backward_in[2] = {{2, {3, 3, 0}}, {1, {4, 0, 0}}};
  static constexpr Trailing backward_out = {1, {4, 0, 0}};
  static constexpr Trailing jvp_in[2] = {{1, {4, 0, 0}}, {1, {4, 0, 0}}};
};
struct Se2ComposeShapes {
  static constexpr Trailing in[2] = {{2, {3, 3, 0}}, {2, {3, 3, 0}}};
  static constexpr Trailing out = {2, {3, 3, 0}};
  static constexpr Trailing backward_in[3] = {{2, {3, 3, 0}}, {2, {3, 3, 0}}, {2, {3, 3, 0}}};
  static constexpr Trailing backward_out = {3, {2, 3, 3}};
  static constexpr Trailing jvp_in[3] = {{2, {3, 3, 0}}, {2, {3, 3, 0}}, {3, {2, 3, 3}}};
};
struct Se2InverseShapes {
  static constexpr Trailing in[1] = {{2, {3, 3, 0}}};
  static constexpr Trailing out = {2, {3, 3, 0}};
  static constexpr Trailing backward_in[2] = {{2, {3, 3, 0}}, {2, {3, 3, 0}}};
  static constexpr Trailing backward_out = {2, {3, 3, 0}};
  static constexpr Trailing jvp_in[2] = {{2, {3, 3, 0}}, {2, {3, 3, 0}}};
};
struct Se2MinusShapes {
  static constexpr Trailing in[2] = {{2, {3, 3, 0}}, {2, {3, 3, 0}}};
  static constexpr Trailing out = {1, {3, 0, 0}};
  static constexpr Trailing backward_in[3] = {{1, {3, 0, 0}}, {2, {3, 3, 0}}, {2, {3, 3, 0}}};
  static constexpr Trailing backward_out = {3, {2, 3, 3}};
};
struct Se2ActShapes {
  static constexpr Trailing in[2] = {{2, {3, 3, 0}}, {1, {2, 0, 0}}};
  static constexpr Trailing out = {1, {2, 0, 0}};
  static constexpr Trailing backward_in[3] = {{1, {2, 0, 0}}, {2, {3, 3, 0}}, {1, {2, 0, 0}}};
  static constexpr Trailing backward_out = {1, {11, 0, 0}};
  static constexpr Trailing jvp_in[3] = {{2, {3, 3, 0}}, {1, {2, 0, 0}}, {1, {11, 0, 0}}};
};
struct Se2PlusShapes {
  static constexpr Trailing in[2] = {{2, {3, 3, 0}}, {1, {3, 0, 0}}};
  static constexpr Trailing out = {2, {3, 3, 0}};
  static constexpr Trailing backward_in[3] = {{2, {3, 3, 0}}, {2, {3, 3, 0}}, {1, {3, 0, 0}}};
  static constexpr Trailing backward_out = {1, {12, 0, 0}};
  static constexpr Trailing jvp_in[3] = {{2, {3, 3, 0}}, {1, {3, 0, 0}}, {1, {12, 0, 0}}};
};
struct Se2JacRightShapes {
  static constexpr Trailing in[1] = {{1, {3, 0, 0}}};
  static constexpr Trailing out = {2, {3, 3, 0}};
  static constexpr Trailing backward_in[2] = {{2, {3, 3, 0}}, {1, {3, 0, 0}}};
  static constexpr Trailing backward_out = {1, {3, 0, 0}};
  static constexpr Trailing jvp_in[2] = {{1, {3, 0, 0}}, {1, {3, 0, 0}}};
};
struct Se2JacRightInvShapes {
  static constexpr Trailing in[1] = {{1, {3, 0, 0}}};
  static constexpr Trailing out = {2, {3, 3, 0}};
  static constexpr Trailing backward_in[2] = {{2, {3, 3, 0}}, {1, {3, 0, 0}}};
  static constexpr Trailing backward_out = {1, {3, 0, 0}};
  static constexpr Trailing jvp_in[2] = {{1, {3, 0, 0}}, {1, {3, 0, 0}}};
};
struct Se2JacLeftShapes {
  static constexpr Trailing in[1] = {{1, {3, 0, 0}}};
  static constexpr Trailing out = {2, {3, 3, 0}};
  static constexpr Trailing backward_in[2] = {{2, {3, 3, 0}}, {1, {3, 0, 0}}};
  static constexpr Trailing backward_out = {1, {3, 0, 0}};
  static constexpr Trailing jvp_in[2] = {{1, {3, 0, 0}}, {1, {3, 0, 0}}};
};
struct Se2JacLeftInvShapes {
  static constexpr Trailing in[1] = {{1, {3, 0, 0}}};
  static constexpr Trailing out = {2, {3, 3, 0}};
  static constexpr Trailing backward_in[2] = {{2, {3, 3, 0}}, {1, {3, 0, 0}}};
  static constexpr Trailing backward_out = {1, {3, 0, 0}};
  static constexpr Trailing jvp_in[2] = {{1, {3, 0, 0}}, {1, {3, 0, 0}}};
};
struct Se2AdjointShapes {
  static constexpr Trailing in[1] = {{2, {3, 3, 0}}};
  static constexpr Trailing out = {2, {3, 3, 0}};
  static constexpr Trailing backward_in[2] = {{2, {3, 3, 0}}, {2, {3, 3, 0}}};
  static constexpr Trailing backward_out = {2, {3, 3, 0}};
  static constexpr Trailing jvp_in[2] = {{2, {3, 3, 0}}, {2, {3, 3, 0}}};
};
struct Se3ComposeShapes {
  static constexpr Trailing in[2] = {{2, {4, 4, 0}}, {2, {4, 4, 0}}};
  static constexpr Trailing out = {2, {4, 4, 0}};
  static constexpr Trailing backward_in[3] = {{2, {4, 4, 0}}, {2, {4, 4, 0}}, {2, {4, 4, 0}}};
  static constexpr Trailing backward_out = {3, {2, 4, 4}};
  static constexpr Trailing jvp_in[3] = {{2, {4, 4, 0}}, {2, {4, 4, 0}}, {3, {2, 4, 4}}};
};
struct Se3InverseShapes {
  static constexpr Trailing in[1] = {{2, {4, 4, 0}}};
  static constexpr Trailing out = {2, {4, 4, 0}};
  static constexpr Trailing backward_in[2] = {{2, {4, 4, 0}}, {2, {4, 4, 0}}};
  static constexpr Trailing backward_out = {2, {4, 4, 0}};
  static constexpr Trailing jvp_in[2] = {{2, {4, 4, 0}}, {2, {4, 4, 0}}};
};
struct Se3MinusShapes {
  static constexpr Trailing in[2] = {{2, {4, 4, 0}}, {2, {4, 4, 0}}};
  static constexpr Trailing out = {1, {6, 0, 0}};
  static constexpr Trailing backward_in[3] = {{1, {6, 0, 0}}, {2, {4, 4, 0}}, {2, {4, 4, 0}}};
  static constexpr Trailing backward_out = {3, {2, 4, 4}};
};
struct Se3ActShapes {
  static constexpr Trailing in[2] = {{2, {4, 4, 0}}, {1, {3, 0, 0}}};
  static constexpr Trailing out = {1, {3, 0, 0}};
  static constexpr Trailing backward_in[3] = {{1, {3, 0, 0}}, {2, {4, 4, 0}}, {1, {3, 0, 0}}};
  static constexpr Trailing backward_out = {1, {19, 0, 0}};
  static constexpr Trailing jvp_in[3] = {{2, {4, 4, 0}}, {1, {3, 0, 0}}, {1, {19, 0, 0}}};
};
struct Se3PlusShapes {
  static constexpr Trailing in[2] = {{2, {4, 4, 0}}, {1, {6, 0, 0}}};
  static constexpr Trailing out = {2, {4, 4, 0}};
  static constexpr Trailing backward_in[3] = {{2, {4, 4, 0}}, {2, {4, 4, 0}}, {1, {6, 0, 0}}};
  static constexpr Trailing backward_out = {1, {22, 0, 0}};
  static constexpr Trailing jvp_in[3] = {{2, {4, 4, 0}}, {1, {6, 0, 0}}, {1, {22, 0, 0}}};
};
struct Se3JacRightShapes {
  static constexpr Trailing in[1] = {{1, {6, 0, 0}}};
  static constexpr Trailing out = {2, {6, 6, 0}};
  static constexpr Trailing backward_in[2] = {{2, {6, 6, 0}}, {1, {6, 0, 0}}};
  static constexpr Trailing backward_out = {1, {6, 0, 0}};
  static constexpr Trailing jvp_in[2] = {{1, {6, 0, 0}}, {1, {6, 0, 0}}};
};
struct Se3JacRightInvShapes {
  static constexpr Trailing in[1] = {{1, {6, 0, 0}}};
  static constexpr Trailing out = {2, {6, 6, 0}};
  static constexpr Trailing backward_in[2] = {{2, {6, 6, 0}}, {1, {6, 0, 0}}};
  static constexpr Trailing backward_out = {1, {6, 0, 0}};
  static constexpr Trailing jvp_in[2] = {{1, {6, 0, 0}}, {1, {6, 0, 0}}};
};
struct Se3JacLeftShapes {
  static constexpr Trailing in[1] = {{1, {6, 0, 0}}};
  static constexpr Trailing out = {2, {6, 6, 0}};
  static constexpr Trailing backward_in[2] = {{2, {6, 6, 0}}, {1, {6, 0, 0}}};
  static constexpr Trailing backward_out = {1, {6, 0, 0}};
  static constexpr Trailing jvp_in[2] = {{1, {6, 0, 0}}, {1, {6, 0, 0}}};
};
struct Se3JacLeftInvShapes {
  static constexpr Trailing in[1] = {{1, {6, 0, 0}}};
  static constexpr Trailing out = {2, {6, 6, 0}};
  static constexpr Trailing backward_in[2] = {{2, {6, 6, 0}}, {1, {6, 0, 0}}};
  static constexpr Trailing backward_out = {1, {6, 0, 0}};
  static constexpr Trailing jvp_in[2] = {{1, {6, 0, 0}}, {1, {6, 0, 0}}};
};
struct Se3AdjointShapes {
  static constexpr Trailing in[1] = {{2, {4, 4, 0}}};
  static constexpr Trailing out = {2, {6, 6, 0}};
  static constexpr Trailing backward_in[2] = {{2, {6, 6, 0}}, {2, {4, 4, 0}}};
  static constexpr Trailing backward_out = {2, {4, 4, 0}};
  static constexpr Trailing jvp_in[2] = {{2, {4, 4, 0}}, {2, {4, 4, 0}}};
};
struct Sim3ComposeShapes {
  static constexpr Trailing in[2] = {{2, {4, 4, 0}}, {2, {4, 4, 0}}};
  static constexpr Trailing out = {2, {4, 4, 0}};
  static constexpr Trailing backward_in[3] = {{2, {4, 4, 0}}, {2, {4, 4, 0}}, {2, {4, 4, 0}}};
  static constexpr Trailing backward_out = {3, {2, 4, 4}};
  static constexpr Trailing jvp_in[3] = {{2, {4, 4, 0}}, {2, {4, 4, 0}}, {3, {2, 4, 4}}};
};
struct Sim3InverseShapes {
  static constexpr Trailing in[1] = {{2, {4, 4, 0}}};
  static constexpr Trailing out = {2, {4, 4, 0}};
  static constexpr Trailing backward_in[2] = {{2, {4, 4, 0}}, {2, {4, 4, 0}}};
  static constexpr Trailing backward_out = {2, {4, 4, 0}};
  static constexpr Trailing jvp_in[2] = {{2, {4, 4, 0}}, {2, {4, 4, 0}}};
};
struct Sim3MinusShapes {
  static constexpr Trailing in[2] = {{2, {4, 4, 0}}, {2, {4, 4, 0}}};
  static constexpr Trailing out = {1, {7, 0, 0}};
  static constexpr Trailing backward_in[3] = {{1, {7, 0, 0}}, {2, {4, 4, 0}}, {2, {4, 4, 0}}};
  static constexpr Trailing backward_out = {3, {2, 4, 4}};
};
struct Sim3ActShapes {
  static constexpr Trailing in[2] = {{2, {4, 4, 0}}, {1, {3, 0, 0}}};
  static constexpr Trailing out = {1, {3, 0, 0}};
  static constexpr Trailing backward_in[3] = {{1, {3, 0, 0}}, {2, {4, 4, 0}}, {1, {3, 0, 0}}};
  static constexpr Trailing backward_out = {1, {19, 0, 0}};
  static constexpr Trailing jvp_in[3] = {{2, {4, 4, 0}}, {1, {3, 0, 0}}, {1, {19, 0, 0}}};
};
struct Sim3PlusShapes {
  static constexpr Trailing in[2] = {{2, {4, 4, 0}}, {1, {7, 0, 0}}};
  static constexpr Trailing out = {2, {4, 4, 0}};
  static constexpr Trailing backward_in[3] = {{2, {4, 4, 0}}, {2, {4, 4, 0}}, {1, {7, 0, 0}}};
  static constexpr Trailing backward_out = {1, {23, 0, 0}};
  static constexpr Trailing jvp_in[3] = {{2, {4, 4, 0}}, {1, {7, 0, 0}}, {1, {23, 0, 0}}};
};
struct Sim3JacRightShapes {
  static constexpr Trailing in[1] = {{1, {7, 0, 0}}};
  static constexpr Trailing out = {2, {7, 7, 0}};
  static constexpr Trailing backward_in[2] = {{2, {7, 7, 0}}, {1, {7, 0, 0}}};
  static constexpr Trailing backward_out = {1, {7, 0, 0}};
  static constexpr Trailing jvp_in[2] = {{1, {7, 0, 0}}, {1, {7, 0, 0}}};
};
struct Sim3JacRightInvShapes {
  static constexpr Trailing in[1] = {{1, {7, 0, 0}}};
  static constexpr Trailing out = {2, {7, 7, 0}};
  static constexpr Trailing backward_in[2] = {{2, {7, 7, 0}}, {1, {7, 0, 0}}};
  static constexpr Trailing backward_out = {1, {7, 0, 0}};
  static constexpr Trailing jvp_in[2] = {{1, {7, 0, 0}}, {1, {7, 0, 0}}};
};
struct Sim3JacLeftShapes {
  static constexpr Trailing in[1] = {{1, {7, 0, 0}}};
  static constexpr Trailing out = {2, {7, 7, 0}};
  static constexpr Trailing backward_in[2] = {{2, {7, 7, 0}}, {1, {7, 0, 0}}};
  static constexpr Trailing backward_out = {1, {7, 0, 0}};
  static constexpr Trailing jvp_in[2] = {{1, {7, 0, 0}}, {1, {7, 0, 0}}};
};
struct Sim3JacLeftInvShapes {
  static constexpr Trailing in[1] = {{1, {7, 0, 0}}};
  static constexpr Trailing out = {2, {7, 7, 0}};
  static constexpr Trailing backward_in[2] = {{2, {7, 7, 0}}, {1, {7, 0, 0}}};
  static constexpr Trailing backward_out = {1, {7, 0, 0}};
  static constexpr Trailing jvp_in[2] = {{1, {7, 0, 0}}, {1, {7, 0, 0}}};
};
struct Sim3AdjointShapes {
  static constexpr Trailing in[1] = {{2, {4, 4, 0}}};
  static constexpr Trailing out = {2, {7, 7, 0}};
  static constexpr Trailing backward_in[2] = {{2, {7, 7, 0}}, {2, {4, 4, 0}}};
  static constexpr Trailing backward_out = {2, {4, 4, 0}};
  static constexpr Trailing jvp_in[2] = {{2, {4, 4, 0}}, {2, {4, 4, 0}}};
};
struct So3FromSixdShapes {
  static constexpr Trailing in[1] = {{1, {6, 0, 0}}};
  static constexpr Trailing out = {2, {3, 3, 0}};
  static constexpr Trailing backward_in[2] = {{2, {3, 3, 0}}, {1, {6, 0, 0}}};
  static constexpr Trailing backward_out = {1, {6, 0, 0}};
  static constexpr Trailing jvp_in[2] = {{1, {6, 0, 0}}, {1, {6, 0, 0}}};
};
struct So3FromSymmetricShapes {
  static constexpr Trailing in[1] = {{1, {10, 0, 0}}};
  static constexpr Trailing out = {2, {3, 3, 0}};
  static constexpr Trailing backward_in[2] = {{2, {3, 3, 0}}, {1, {10, 0, 0}}};
  static constexpr Trailing backward_out = {1, {10, 0, 0}};
};
struct So3AngleShapes {
  static constexpr Trailing in[1] = {{2, {3, 3, 0}}};
  static constexpr Trailing out = {0, {0, 0, 0}};
  static constexpr Trailing backward_in[2] = {{0, {0, 0, 0}}, {2, {3, 3, 0}}};
  static constexpr Trailing backward_out = {2, {3, 3, 0}};
};
struct So3RelativeAngleShapes {
  static constexpr Trailing in[2] = {{2, {3, 3, 0}}, {2, {3, 3, 0}}};
  static constexpr Trailing out = {0, {0, 0, 0}};
  static constexpr Trailing backward_in[3] = {{0, {0, 0, 0}}, {2, {3, 3, 0}}, {2, {3, 3, 0}}};
  static constexpr Trailing backward_out = {3, {2, 3, 3}};
};
struct So3ChordalShapes {
  static constexpr Trailing in[2] = {{2, {3, 3, 0}}, {2, {3, 3, 0}}};
  static constexpr Trailing out = {0, {0, 0, 0}};
  static constexpr Trailing backward_in[3] = {{0, {0, 0, 0}}, {2, {3, 3, 0}}, {2, {3, 3, 0}}};
  static constexpr Trailing backward_out = {3, {2, 3, 3}};
  static constexpr Trailing jvp_in[3] = {{2, {3, 3, 0}}, {2, {3, 3, 0}}, {3, {2, 3, 3}}};
};

// The ops with a forward-mode kernel (their forward on jets, csrc/jet.h: JvpOp), by number of inputs
#define TORCHLIE_JVP_OPS1(X, ...) \
  X(so2_inverse, So2Inverse, __VA_ARGS__) \
  X(so2_jac_right, So2JacRight, __VA_ARGS__) \
  X(so2_jac_right_inv, So2JacRightInv, __VA_ARGS__) \
  X(so2_jac_left, So2JacLeft, __VA_ARGS__) \
  X(so2_jac_left_inv, So2JacLeftInv, __VA_ARGS__) \
  X(so2_adjoint, So2Adjoint, __VA_ARGS__) \
  X(so3_inverse, So3Inverse, __VA_ARGS__) \
  X(so3_jac_right, So3JacRight, __VA_ARGS__) \
  X(so3_jac_right_inv, So3JacRightInv, __VA_ARGS__) \
  X(so3_jac_left, So3JacLeft, __VA_ARGS__) \
  X(so3_jac_left_inv, So3JacLeftInv, __VA_ARGS__) \
  X(so3_adjoint, So3Adjoint, __VA_ARGS__) \
  X(so3_to_quaternion, So3ToQuaternion, __VA_ARGS__) \
  X(so3_from_quaternion, So3FromQuaternion, __VA_ARGS__) \
  X(se2_inverse, Se2Inverse, __VA_ARGS__) \
  X(se2_jac_right, Se2JacRight, __VA_ARGS__) \
  X(se2_jac_right_inv, Se2JacRightInv, __VA_ARGS__) \
  X(se2_jac_left, Se2JacLeft, __VA_ARGS__) \
  X(se2_jac_left_inv, Se2JacLeftInv, __VA_ARGS__) \
  X(se2_adjoint, Se2Adjoint, __VA_ARGS__) \
  X(se3_inverse, Se3Inverse, __VA_ARGS__) \
  X(se3_jac_right, Se3JacRight, __VA_ARGS__) \
  X(se3_jac_right_inv, Se3JacRightInv, __VA_ARGS__) \
  X(se3_jac_left, Se3JacLeft, __VA_ARGS__) \
  X(se3_jac_left_inv, Se3JacLeftInv, __VA_ARGS__) \
  X(se3_adjoint, Se3Adjoint, __VA_ARGS__) \
  X(sim3_inverse, Sim3Inverse, __VA_ARGS__) \
  X(sim3_jac_right, Sim3JacRight, __VA_ARGS__) \
  X(sim3_jac_right_inv, Sim3JacRightInv, __VA_ARGS__) \
  X(sim3_jac_left, Sim3JacLeft, __VA_ARGS__) \
  X(sim3_jac_left_inv, Sim3JacLeftInv, __VA_ARGS__) \
  X(sim3_adjoint, Sim3Adjoint, __VA_ARGS__) \
  X(so3_from_sixd, So3FromSixd, __VA_ARGS__)
#define TORCHLIE_JVP_OPS2(X, ...) \
  X(so2_compose, So2Compose, __VA_ARGS__) \
  X(so2_act, So2Act, __VA_ARGS__) \
  X(so2_plus, So2Plus, __VA_ARGS__) \
  X(so3_compose, So3Compose, __VA_ARGS__) \
  X(so3_act, So3Act, __VA_ARGS__) \
  X(so3_plus, So3Plus, __VA_ARGS__) \
  X(se2_compose, Se2Compose, __VA_ARGS__) \
  X(se2_act, Se2Act, __VA_ARGS__) \
  X(se2_plus, Se2Plus, __VA_ARGS__) \
  X(se3_compose, Se3Compose, __VA_ARGS__) \
  X(se3_act, Se3Act, __VA_ARGS__) \
  X(se3_plus, Se3Plus, __VA_ARGS__) \
  X(sim3_compose, Sim3Compose, __VA_ARGS__) \
  X(sim3_act, Sim3Act, __VA_ARGS__) \
  X(sim3_plus, Sim3Plus, __VA_ARGS__) \
  X(so3_chordal, So3Chordal, __VA_ARGS__)

// The losses among them (two inputs, one value per element), which also have <name>_reduce
#define TORCHLIE_LOSS_OPS(X, ...) \
  X(so3_relative_angle, So3RelativeAngle, __VA_ARGS__) \
  X(so3_chordal, So3Chordal, __VA_ARGS__)

// The ops of one input and one value per element, which also have <name>_value_and_grad
#define TORCHLIE_VALUE_OPS(X, ...) \
  X(so3_angle, So3Angle, __VA_ARGS__)

// Their schemas: the op's, its backward's and that one's vjp (and a loss's reduction)
#define TORCHLIE_SCHEMA_so2_compose "(Tensor R1, Tensor R2) -> Tensor"
#define TORCHLIE_SCHEMA_so2_compose_backward "(Tensor grad, Tensor R1, Tensor R2) -> Tensor"
#define TORCHLIE_SCHEMA_so2_compose_backward_vjp "(Tensor grad_out, Tensor grad, Tensor R1, Tensor R2) -> (Tensor, Tensor, Tensor)"
#define TORCHLIE_SCHEMA_so2_compose_jvp "(Tensor R1, Tensor R2, Tensor tangent) -> Tensor"
#define TORCHLIE_SCHEMA_so2_inverse "(Tensor R) -> Tensor"
#define TORCHLIE_SCHEMA_so2_inverse_backward "(Tensor grad, Tensor R) -> Tensor"
#define TORCHLIE_SCHEMA_so2_inverse_backward_vjp "(Tensor grad_out, Tensor grad, Tensor R) -> (Tensor, Tensor)"
#define TORCHLIE_SCHEMA_so2_inverse_jvp "(Tensor R, Tensor tangent) -> Tensor"
#define TORCHLIE_SCHEMA_so2_minus "(Tensor R2, Tensor R1) -> Tensor"
#define TORCHLIE_SCHEMA_so2_minus_backward "(Tensor grad, Tensor R2, Tensor R1) -> Tensor"
#define TORCHLIE_SCHEMA_so2_minus_backward_vjp "(Tensor grad_out, Tensor grad, Tensor R2, Tensor R1) -> (Tensor, Tensor, Tensor)"
#define TORCHLIE_SCHEMA_so2_act "(Tensor R, Tensor p) -> Tensor"
#define TORCHLIE_SCHEMA_so2_act_backward "(Tensor grad, Tensor R, Tensor p) -> Tensor"
#define TORCHLIE_SCHEMA_so2_act_backward_vjp "(Tensor grad_out, Tensor grad, Tensor R, Tensor p) -> (Tensor, Tensor, Tensor)"
#define TORCHLIE_SCHEMA_so2_act_jvp "(Tensor R, Tensor p, Tensor tangent) -> Tensor"
#define TORCHLIE_SCHEMA_so2_plus "(Tensor R, Tensor delta) -> Tensor"
#define TORCHLIE_SCHEMA_so2_plus_backward "(Tensor grad, Tensor R, Tensor delta) -> Tensor"
#define TORCHLIE_SCHEMA_so2_plus_backward_vjp "(Tensor grad_out, Tensor grad, Tensor R, Tensor delta) -> (Tensor, Tensor, Tensor)"
#define TORCHLIE_SCHEMA_so2_plus_jvp "(Tensor R, Tensor delta, Tensor tangent) -> Tensor"
#define TORCHLIE_SCHEMA_so2_jac_right "(Tensor theta) -> Tensor"
#define TORCHLIE_SCHEMA_so2_jac_right_backward "(Tensor grad, Tensor theta) -> Tensor"
#define TORCHLIE_SCHEMA_so2_jac_right_backward_vjp "(Tensor grad_out, Tensor grad, Tensor theta) -> (Tensor, Tensor)"
#define TORCHLIE_SCHEMA_so2_jac_right_jvp "(Tensor theta, Tensor tangent) -> Tensor"
#define TORCHLIE_SCHEMA_so2_jac_right_inv "(Tensor theta) -> Tensor"
#define TORCHLIE_SCHEMA_so2_jac_right_inv_backward "(Tensor grad, Tensor theta) -> Tensor"
#define TORCHLIE_SCHEMA_so2_jac_right_inv_backward_vjp "(Tensor grad_out, Tensor grad, Tensor theta) -> (Tensor, Tensor)"
#define TORCHLIE_SCHEMA_so2_jac_right_inv_jvp "(Tensor theta, Tensor tangent) -> Tensor"
#define TORCHLIE_SCHEMA_so2_jac_left "(Tensor theta) -> Tensor"
#define TORCHLIE_SCHEMA_so2_jac_left_backward "(Tensor grad, Tensor theta) -> Tensor"
#define TORCHLIE_SCHEMA_so2_jac_left_backward_vjp "(Tensor grad_out, Tensor grad, Tensor theta) -> (Tensor, Tensor)"
#define TORCHLIE_SCHEMA_so2_jac_left_jvp "(Tensor theta, Tensor tangent) -> Tensor"
#define TORCHLIE_SCHEMA_so2_jac_left_inv "(Tensor theta) -> Tensor"
#define TORCHLIE_SCHEMA_so2_jac_left_inv_backward "(Tensor grad, Tensor theta) -> Tensor"
#define TORCHLIE_SCHEMA_so2_jac_left_inv_backward_vjp "(Tensor grad_out, Tensor grad, Tensor theta) -> (Tensor, Tensor)"
#define TORCHLIE_SCHEMA_so2_jac_left_inv_jvp "(Tensor theta, Tensor tangent) -> Tensor"
#define TORCHLIE_SCHEMA_so2_adjoint "(Tensor R) -> Tensor"
#define TORCHLIE_SCHEMA_so2_adjoint_backward "(Tensor grad, Tensor R) -> Tensor"
#define TORCHLIE_SCHEMA_so2_adjoint_backward_vjp "(Tensor grad_out, Tensor grad, Tensor R) -> (Tensor, Tensor)"
#define TORCHLIE_SCHEMA_so2_adjoint_jvp "(Tensor R, Tensor tangent) -> Tensor"
#define TORCHLIE_SCHEMA_so3_project "(Tensor M) -> Tensor"
#define TORCHLIE_SCHEMA_so3_project_backward "(Tensor grad, Tensor M) -> Tensor"
#define TORCHLIE_SCHEMA_so3_project_backward_vjp "(Tensor grad_out, Tensor grad, Tensor M) -> (Tensor, Tensor)"
#define TORCHLIE_SCHEMA_so3_compose "(Tensor R1, Tensor R2) -> Tensor"
#define TORCHLIE_SCHEMA_so3_compose_backward "(Tensor grad, Tensor R1, Tensor R2) -> Tensor"
#define TORCHLIE_SCHEMA_so3_compose_backward_vjp "(Tensor grad_out, Tensor grad, Tensor R1, Tensor R2) -> (Tensor, Tensor, Tensor)"
#define TORCHLIE_SCHEMA_so3_compose_jvp "(Tensor R1, Tensor R2, Tensor tangent) -> Tensor"
#define TORCHLIE_SCHEMA_so3_inverse "(Tensor R) -> Tensor"
#define TORCHLIE_SCHEMA_so3_inverse_backward "(Tensor grad, Tensor R) -> Tensor"
#define TORCHLIE_SCHEMA_so3_inverse_backward_vjp "(Tensor grad_out, Tensor grad, Tensor R) -> (Tensor, Tensor)"
#define TORCHLIE_SCHEMA_so3_inverse_jvp "(Tensor R, Tensor tangent) -> Tensor"
#define TORCHLIE_SCHEMA_so3_minus "(Tensor R2, Tensor R1) -> Tensor"
#define TORCHLIE_SCHEMA_so3_minus_backward "(Tensor grad, Tensor R2, Tensor R1) -> Tensor"
#define TORCHLIE_SCHEMA_so3_minus_backward_vjp "(Tensor grad_out, Tensor grad, Tensor R2, Tensor R1) -> (Tensor, Tensor, Tensor)"
#define TORCHLIE_SCHEMA_so3_act "(Tensor R, Tensor p) -> Tensor"
#define TORCHLIE_SCHEMA_so3_act_backward "(Tensor grad, Tensor R, Tensor p) -> Tensor"
#define TORCHLIE_SCHEMA_so3_act_backward_vjp "(Tensor grad_out, Tensor grad, Tensor R, Tensor p) -> (Tensor, Tensor, Tensor)"
#define TORCHLIE_SCHEMA_so3_act_jvp "(Tensor R, Tensor p, Tensor tangent) -> Tensor"
#define TORCHLIE_SCHEMA_so3_plus "(Tensor R, Tensor delta) -> Tensor"
#define TORCHLIE_SCHEMA_so3_plus_backward "(Tensor grad, Tensor R, Tensor delta) -> Tensor"
#define TORCHLIE_SCHEMA_so3_plus_backward_vjp "(Tensor grad_out, Tensor grad, Tensor R, Tensor delta) -> (Tensor, Tensor, Tensor)"
#define TORCHLIE_SCHEMA_so3_plus_jvp "(Tensor R, Tensor delta, Tensor tangent) -> Tensor"
#define TORCHLIE_SCHEMA_so3_jac_right "(Tensor omega) -> Tensor"
#define TORCHLIE_SCHEMA_so3_jac_right_backward "(Tensor grad, Tensor omega) -> Tensor"
#define TORCHLIE_SCHEMA_so3_jac_right_backward_vjp "(Tensor grad_out, Tensor grad, Tensor omega) -> (Tensor, Tensor)"
#define TORCHLIE_SCHEMA_so3_jac_right_jvp "(Tensor omega, Tensor tangent) -> Tensor"
#define TORCHLIE_SCHEMA_so3_jac_right_inv "(Tensor omega) -> Tensor"
#define TORCHLIE_SCHEMA_so3_jac_right_inv_backward "(Tensor grad, Tensor omega) -> Tensor"
#define TORCHLIE_SCHEMA_so3_jac_right_inv_backward_vjp "(Tensor grad_out, Tensor grad, Tensor omega) -> (Tensor, Tensor)"
#define TORCHLIE_SCHEMA_so3_jac_right_inv_jvp "(Tensor omega, Tensor tangent) -> Tensor"
#define TORCHLIE_SCHEMA_so3_jac_left "(Tensor omega) -> Tensor"
#define TORCHLIE_SCHEMA_so3_jac_left_backward "(Tensor grad, Tensor omega) -> Tensor"
#define TORCHLIE_SCHEMA_so3_jac_left_backward_vjp "(Tensor grad_out, Tensor grad, Tensor omega) -> (Tensor, Tensor)"
#define TORCHLIE_SCHEMA_so3_jac_left_jvp "(Tensor omega, Tensor tangent) -> Tensor"
#define TORCHLIE_SCHEMA_so3_jac_left_inv "(Tensor omega) -> Tensor"
#define TORCHLIE_SCHEMA_so3_jac_left_inv_backward "(Tensor grad, Tensor omega) -> Tensor"
#define TORCHLIE_SCHEMA_so3_jac_left_inv_backward_vjp "(Tensor grad_out, Tensor grad, Tensor omega) -> (Tensor, Tensor)"
#define TORCHLIE_SCHEMA_so3_jac_left_inv_jvp "(Tensor omega, Tensor tangent) -> Tensor"
#define TORCHLIE_SCHEMA_so3_adjoint "(Tensor R) -> Tensor"
#define TORCHLIE_SCHEMA_so3_adjoint_backward "(Tensor grad, Tensor R) -> Tensor"
#define TORCHLIE_SCHEMA_so3_adjoint_backward_vjp "(Tensor grad_out, Tensor grad, Tensor R) -> (Tensor, Tensor)"
#define TORCHLIE_SCHEMA_so3_adjoint_jvp "(Tensor R, Tensor tangent) -> Tensor"
#define TORCHLIE_SCHEMA_so3_to_quaternion "(Tensor R) -> Tensor"
#define TORCHLIE_SCHEMA_so3_to_quaternion_backward "(Tensor grad, Tensor R) -> Tensor"
#define TORCHLIE_SCHEMA_so3_to_quaternion_backward_vjp "(Tensor grad_out, Tensor grad, Tensor R) -> (Tensor, Tensor)"
#define TORCHLIE_SCHEMA_so3_to_quaternion_jvp "(Tensor R, Tensor tangent) -> Tensor"
#define TORCHLIE_SCHEMA_so3_from_quaternion "(Tensor q) -> Tensor"
#define TORCHLIE_SCHEMA_so3_from_quaternion_backward "(Tensor grad, Tensor q) -> Tensor"
#define TORCHLIE_SCHEMA_so3_from_quaternion_backward_vjp "(Tensor grad_out, Tensor grad, Tensor q) -> (Tensor, Tensor)"
#define TORCHLIE_SCHEMA_so3_from_quaternion_jvp "(Tensor q, Tensor tangent) -> Tensor"
#define TORCHLIE_SCHEMA_se2_compose "(Tensor T1, Tensor T2) -> Tensor"
#define TORCHLIE_SCHEMA_se2_compose_backward "(Tensor grad, Tensor T1, Tensor T2) -> Tensor"
#define TORCHLIE_SCHEMA_se2_compose_backward_vjp "(Tensor grad_out, Tensor grad, Tensor T1, Tensor T2) -> (Tensor, Tensor, Tensor)"
#define TORCHLIE_SCHEMA_se2_compose_jvp "(Tensor T1, Tensor T2, Tensor tangent) -> Tensor"
#define TORCHLIE_SCHEMA_se2_inverse "(Tensor T) -> Tensor"
#define TORCHLIE_SCHEMA_se2_inverse_backward "(Tensor grad, Tensor T) -> Tensor"
#define TORCHLIE_SCHEMA_se2_inverse_backward_vjp "(Tensor grad_out, Tensor grad, Tensor T) -> (Tensor, Tensor)"
#define TORCHLIE_SCHEMA_se2_inverse_jvp "(Tensor T, Tensor tangent) -> Tensor"
#define TORCHLIE_SCHEMA_se2_minus "(Tensor T2, Tensor T1) -> Tensor"
#define TORCHLIE_SCHEMA_se2_minus_backward "(Tensor grad, Tensor T2, Tensor T1) -> Tensor"
#define TORCHLIE_SCHEMA_se2_minus_backward_vjp "(Tensor grad_out, Tensor grad, Tensor T2, Tensor T1) -> (Tensor, Tensor, Tensor)"
#define TORCHLIE_SCHEMA_se2_act "(Tensor T, Tensor p) -> Tensor"
#define TORCHLIE_SCHEMA_se2_act_backward "(Tensor grad, Tensor T, Tensor p) -> Tensor"
#define TORCHLIE_SCHEMA_se2_act_backward_vjp "(Tensor grad_out, Tensor grad, Tensor T, Tensor p) -> (Tensor, Tensor, Tensor)"
#define TORCHLIE_SCHEMA_se2_act_jvp "(Tensor T, Tensor p, Tensor tangent) -> Tensor"
#define TORCHLIE_SCHEMA_se2_plus "(Tensor T, Tensor delta) -> Tensor"
#define TORCHLIE_SCHEMA_se2_plus_backward "(Tensor grad, Tensor T, Tensor delta) -> Tensor"
#define TORCHLIE_SCHEMA_se2_plus_backward_vjp "(Tensor grad_out, Tensor grad, Tensor T, Tensor delta) -> (Tensor, Tensor, Tensor)"
#define TORCHLIE_SCHEMA_se2_plus_jvp "(Tensor T, Tensor delta, Tensor tangent) -> Tensor"
#define TORCHLIE_SCHEMA_se2_jac_right "(Tensor xi) -> Tensor"
#define TORCHLIE_SCHEMA_se2_jac_right_backward "(Tensor grad, Tensor xi) -> Tensor"
#define TORCHLIE_SCHEMA_se2_jac_right_backward_vjp "(Tensor grad_out, Tensor grad, Tensor xi) -> (Tensor, Tensor)"
#define TORCHLIE_SCHEMA_se2_jac_right_jvp "(Tensor xi, Tensor tangent) -> Tensor"
#define TORCHLIE_SCHEMA_se2_jac_right_inv "(Tensor xi) -> Tensor"
#define TORCHLIE_SCHEMA_se2_jac_right_inv_backward "(Tensor grad, Tensor xi) -> Tensor"
#define TORCHLIE_SCHEMA_se2_jac_right_inv_backward_vjp "(Tensor grad_out, Tensor grad, Tensor xi) -> (Tensor, Tensor)"
#define TORCHLIE_SCHEMA_se2_jac_right_inv_jvp "(Tensor xi, Tensor tangent) -> Tensor"
#define TORCHLIE_SCHEMA_se2_jac_left "(Tensor xi) -> Tensor"
#define TORCHLIE_SCHEMA_se2_jac_left_backward "(Tensor grad, Tensor xi) -> Tensor"
#define TORCHLIE_SCHEMA_se2_jac_left_backward_vjp "(Tensor grad_out, Tensor grad, Tensor xi) -> (Tensor, Tensor)"
#define TORCHLIE_SCHEMA_se2_jac_left_jvp "(Tensor xi, Tensor tangent) -> Tensor"
#define TORCHLIE_SCHEMA_se2_jac_left_inv "(Tensor xi) -> Tensor"
#define TORCHLIE_SCHEMA_se2_jac_left_inv_backward "(Tensor grad, Tensor xi) -> Tensor"
#define TORCHLIE_SCHEMA_se2_jac_left_inv_backward_vjp "(Tensor grad_out, Tensor grad, Tensor xi) -> (Tensor, Tensor)"
#define TORCHLIE_SCHEMA_se2_jac_left_inv_jvp "(Tensor xi, Tensor tangent) -> Tensor"
#define TORCHLIE_SCHEMA_se2_adjoint "(Tensor T) -> Tensor"
#define TORCHLIE_SCHEMA_se2_adjoint_backward "(Tensor grad, Tensor T) -> Tensor"
#define TORCHLIE_SCHEMA_se2_adjoint_backward_vjp "(Tensor grad_out, Tensor grad, Tensor T) -> (Tensor, Tensor)"
#define TORCHLIE_SCHEMA_se2_adjoint_jvp "(Tensor T, Tensor tangent) -> Tensor"
#define TORCHLIE_SCHEMA_se3_compose "(Tensor T1, Tensor T2) -> Tensor"
#define TORCHLIE_SCHEMA_se3_compose_backward "(Tensor grad, Tensor T1, Tensor T2) -> Tensor"
#define TORCHLIE_SCHEMA_se3_compose_backward_vjp "(Tensor grad_out, Tensor grad, Tensor T1, Tensor T2) -> (Tensor, Tensor, Tensor)"
#define TORCHLIE_SCHEMA_se3_compose_jvp "(Tensor T1, Tensor T2, Tensor tangent) -> Tensor"
#define TORCHLIE_SCHEMA_se3_inverse "(Tensor T) -> Tensor"
#define TORCHLIE_SCHEMA_se3_inverse_backward "(Tensor grad, Tensor T) -> Tensor"
#define TORCHLIE_SCHEMA_se3_inverse_backward_vjp "(Tensor grad_out, Tensor grad, Tensor T) -> (Tensor, Tensor)"
#define TORCHLIE_SCHEMA_se3_inverse_jvp "(Tensor T, Tensor tangent) -> Tensor"
#define TORCHLIE_SCHEMA_se3_minus "(Tensor T2, Tensor T1) -> Tensor"
#define TORCHLIE_SCHEMA_se3_minus_backward "(Tensor grad, Tensor T2, Tensor T1) -> Tensor"
#define TORCHLIE_SCHEMA_se3_minus_backward_vjp "(Tensor grad_out, Tensor grad, Tensor T2, Tensor T1) -> (Tensor, Tensor, Tensor)"
#define TORCHLIE_SCHEMA_se3_act "(Tensor T, Tensor p) -> Tensor"
#define TORCHLIE_SCHEMA_se3_act_backward "(Tensor grad, Tensor T, Tensor p) -> Tensor"
#define TORCHLIE_SCHEMA_se3_act_backward_vjp "(Tensor grad_out, Tensor grad, Tensor T, Tensor p) -> (Tensor, Tensor, Tensor)"
#define TORCHLIE_SCHEMA_se3_act_jvp "(Tensor T, Tensor p, Tensor tangent) -> Tensor"
#define TORCHLIE_SCHEMA_se3_plus "(Tensor T, Tensor delta) -> Tensor"
#define TORCHLIE_SCHEMA_se3_plus_backward "(Tensor grad, Tensor T, Tensor delta) -> Tensor"
#define TORCHLIE_SCHEMA_se3_plus_backward_vjp "(Tensor grad_out, Tensor grad, Tensor T, Tensor delta) -> (Tensor, Tensor, Tensor)"
#define TORCHLIE_SCHEMA_se3_plus_jvp "(Tensor T, Tensor delta, Tensor tangent) -> Tensor"
#define TORCHLIE_SCHEMA_se3_jac_right "(Tensor xi) -> Tensor"
#define TORCHLIE_SCHEMA_se3_jac_right_backward "(Tensor grad, Tensor xi) -> Tensor"
#define TORCHLIE_SCHEMA_se3_jac_right_backward_vjp "(Tensor grad_out, Tensor grad, Tensor xi) -> (Tensor, Tensor)"
#define TORCHLIE_SCHEMA_se3_jac_right_jvp "(Tensor xi, Tensor tangent) -> Tensor"
#define TORCHLIE_SCHEMA_se3_jac_right_inv "(Tensor xi) -> Tensor"
#define TORCHLIE_SCHEMA_se3_jac_right_inv_backward "(Tensor grad, Tensor xi) -> Tensor"
#define TORCHLIE_SCHEMA_se3_jac_right_inv_backward_vjp "(Tensor grad_out, Tensor grad, Tensor xi) -> (Tensor, Tensor)"
#define TORCHLIE_SCHEMA_se3_jac_right_inv_jvp "(Tensor xi, Tensor tangent) -> Tensor"
#define TORCHLIE_SCHEMA_se3_jac_left "(Tensor xi) -> Tensor"
#define TORCHLIE_SCHEMA_se3_jac_left_backward "(Tensor grad, Tensor xi) -> Tensor"
#define TORCHLIE_SCHEMA_se3_jac_left_backward_vjp "(Tensor grad_out, Tensor grad, Tensor xi) -> (Tensor, Tensor)"
#define TORCHLIE_SCHEMA_se3_jac_left_jvp "(Tensor xi, Tensor tangent) -> Tensor"
#define TORCHLIE_SCHEMA_se3_jac_left_inv "(Tensor xi) -> Tensor"
#define TORCHLIE_SCHEMA_se3_jac_left_inv_backward "(Tensor grad, Tensor xi) -> Tensor"
#define TORCHLIE_SCHEMA_se3_jac_left_inv_backward_vjp "(Tensor grad_out, Tensor grad, Tensor xi) -> (Tensor, Tensor)"
#define TORCHLIE_SCHEMA_se3_jac_left_inv_jvp "(Tensor xi, Tensor tangent) -> Tensor"
#define TORCHLIE_SCHEMA_se3_adjoint "(Tensor T) -> Tensor"
#define TORCHLIE_SCHEMA_se3_adjoint_backward "(Tensor grad, Tensor T) -> Tensor"
#define TORCHLIE_SCHEMA_se3_adjoint_backward_vjp "(Tensor grad_out, Tensor grad, Tensor T) -> (Tensor, Tensor)"
#define TORCHLIE_SCHEMA_se3_adjoint_jvp "(Tensor T, Tensor tangent) -> Tensor"
#define TORCHLIE_SCHEMA_sim3_compose "(Tensor X1, Tensor X2) -> Tensor"
#define TORCHLIE_SCHEMA_sim3_compose_backward "(Tensor grad, Tensor X1, Tensor X2) -> Tensor"
#define TORCHLIE_SCHEMA_sim3_compose_backward_vjp "(Tensor grad_out, Tensor grad, Tensor X1, Tensor X2) -> (Tensor, Tensor, Tensor)"
#define TORCHLIE_SCHEMA_sim3_compose_jvp "(Tensor X1, Tensor X2, Tensor tangent) -> Tensor"
#define TORCHLIE_SCHEMA_sim3_inverse "(Tensor X) -> Tensor"
#define TORCHLIE_SCHEMA_sim3_inverse_backward "(Tensor grad, Tensor X) -> Tensor"
#define TORCHLIE_SCHEMA_sim3_inverse_backward_vjp "(Tensor grad_out, Tensor grad, Tensor X) -> (Tensor, Tensor)"
#define TORCHLIE_SCHEMA_sim3_inverse_jvp "(Tensor X, Tensor tangent) -> Tensor"
#define TORCHLIE_SCHEMA_sim3_minus "(Tensor X2, Tensor X1) -> Tensor"
#define TORCHLIE_SCHEMA_sim3_minus_backward "(Tensor grad, Tensor X2, Tensor X1) -> Tensor"
#define TORCHLIE_SCHEMA_sim3_minus_backward_vjp "(Tensor grad_out, Tensor grad, Tensor X2, Tensor X1) -> (Tensor, Tensor, Tensor)"
#define TORCHLIE_SCHEMA_sim3_act "(Tensor X, Tensor p) -> Tensor"
#define TORCHLIE_SCHEMA_sim3_act_backward "(Tensor grad, Tensor X, Tensor p) -> Tensor"
#define TORCHLIE_SCHEMA_sim3_act_backward_vjp "(Tensor grad_out, Tensor grad, Tensor X, Tensor p) -> (Tensor, Tensor, Tensor)"
#define TORCHLIE_SCHEMA_sim3_act_jvp "(Tensor X, Tensor p, Tensor tangent) -> Tensor"
#define TORCHLIE_SCHEMA_sim3_plus "(Tensor X, Tensor delta) -> Tensor"
#define TORCHLIE_SCHEMA_sim3_plus_backward "(Tensor grad, Tensor X, Tensor delta) -> Tensor"
#define TORCHLIE_SCHEMA_sim3_plus_backward_vjp "(Tensor grad_out, Tensor grad, Tensor X, Tensor delta) -> (Tensor, Tensor, Tensor)"
#define TORCHLIE_SCHEMA_sim3_plus_jvp "(Tensor X, Tensor delta, Tensor tangent) -> Tensor"
#define TORCHLIE_SCHEMA_sim3_jac_right "(Tensor xi) -> Tensor"
#define TORCHLIE_SCHEMA_sim3_jac_right_backward "(Tensor grad, Tensor xi) -> Tensor"
#define TORCHLIE_SCHEMA_sim3_jac_right_backward_vjp "(Tensor grad_out, Tensor grad, Tensor xi) -> (Tensor, Tensor)"
#define TORCHLIE_SCHEMA_sim3_jac_right_jvp "(Tensor xi, Tensor tangent) -> Tensor"
#define TORCHLIE_SCHEMA_sim3_jac_right_inv "(Tensor xi) -> Tensor"
#define TORCHLIE_SCHEMA_sim3_jac_right_inv_backward "(Tensor grad, Tensor xi) -> Tensor"
#define TORCHLIE_SCHEMA_sim3_jac_right_inv_backward_vjp "(Tensor grad_out, Tensor grad, Tensor xi) -> (Tensor, Tensor)"
#define TORCHLIE_SCHEMA_sim3_jac_right_inv_jvp "(Tensor xi, Tensor tangent) -> Tensor"
#define TORCHLIE_SCHEMA_sim3_jac_left "(Tensor xi) -> Tensor"
#define TORCHLIE_SCHEMA_sim3_jac_left_backward "(Tensor grad, Tensor xi) -> Tensor"
#define TORCHLIE_SCHEMA_sim3_jac_left_backward_vjp "(Tensor grad_out, Tensor grad, Tensor xi) -> (Tensor, Tensor)"
#define TORCHLIE_SCHEMA_sim3_jac_left_jvp "(Tensor xi, Tensor tangent) -> Tensor"
#define TORCHLIE_SCHEMA_sim3_jac_left_inv "(Tensor xi) -> Tensor"
#define TORCHLIE_SCHEMA_sim3_jac_left_inv_backward "(Tensor grad, Tensor xi) -> Tensor"
#define TORCHLIE_SCHEMA_sim3_jac_left_inv_backward_vjp "(Tensor grad_out, Tensor grad, Tensor xi) -> (Tensor, Tensor)"
#define TORCHLIE_SCHEMA_sim3_jac_left_inv_jvp "(Tensor xi, Tensor tangent) -> Tensor"
#define TORCHLIE_SCHEMA_sim3_adjoint "(Tensor X) -> Tensor"
#define TORCHLIE_SCHEMA_sim3_adjoint_backward "(Tensor grad, Tensor X) -> Tensor"
#define TORCHLIE_SCHEMA_sim3_adjoint_backward_vjp "(Tensor grad_out, Tensor grad, Tensor X) -> (Tensor, Tensor)"
#define TORCHLIE_SCHEMA_sim3_adjoint_jvp "(Tensor X, Tensor tangent) -> Tensor"
#define TORCHLIE_SCHEMA_so3_from_sixd "(Tensor x) -> Tensor"
#define TORCHLIE_SCHEMA_so3_from_sixd_backward "(Tensor grad, Tensor x) -> Tensor"
#define TORCHLIE_SCHEMA_so3_from_sixd_backward_vjp "(Tensor grad_out, Tensor grad, Tensor x) -> (Tensor, Tensor)"
#define TORCHLIE_SCHEMA_so3_from_sixd_jvp "(Tensor x, Tensor tangent) -> Tensor"
#define TORCHLIE_SCHEMA_so3_from_symmetric "(Tensor x) -> Tensor"
#define TORCHLIE_SCHEMA_so3_from_symmetric_backward "(Tensor grad, Tensor x) -> Tensor"
#define TORCHLIE_SCHEMA_so3_from_symmetric_backward_vjp "(Tensor grad_out, Tensor grad, Tensor x) -> (Tensor, Tensor)"
#define TORCHLIE_SCHEMA_so3_angle "(Tensor R) -> Tensor"
#define TORCHLIE_SCHEMA_so3_angle_backward "(Tensor grad, Tensor R) -> Tensor"
#define TORCHLIE_SCHEMA_so3_angle_backward_vjp "(Tensor grad_out, Tensor grad, Tensor R) -> (Tensor, Tensor)"
#define TORCHLIE_SCHEMA_so3_angle_value_and_grad "(Tensor R) -> (Tensor, Tensor)"
#define TORCHLIE_SCHEMA_so3_relative_angle "(Tensor R1, Tensor R2) -> Tensor"
#define TORCHLIE_SCHEMA_so3_relative_angle_backward "(Tensor grad, Tensor R1, Tensor R2) -> Tensor"
#define TORCHLIE_SCHEMA_so3_relative_angle_backward_vjp "(Tensor grad_out, Tensor grad, Tensor R1, Tensor R2) -> (Tensor, Tensor, Tensor)"
#define TORCHLIE_SCHEMA_so3_relative_angle_reduce "(Tensor R1, Tensor R2, bool mean) -> Tensor"
#define TORCHLIE_SCHEMA_so3_relative_angle_backward_first "(Tensor grad, Tensor R1, Tensor R2) -> Tensor"
#define TORCHLIE_SCHEMA_so3_relative_angle_reduce_and_grad "(Tensor R1, Tensor R2, bool mean) -> (Tensor, Tensor)"
#define TORCHLIE_SCHEMA_so3_relative_angle_reduce_and_grads "(Tensor R1, Tensor R2, bool mean) -> (Tensor, Tensor, Tensor)"
#define TORCHLIE_SCHEMA_so3_chordal "(Tensor R1, Tensor R2) -> Tensor"
#define TORCHLIE_SCHEMA_so3_chordal_backward "(Tensor grad, Tensor R1, Tensor R2) -> Tensor"
#define TORCHLIE_SCHEMA_so3_chordal_backward_vjp "(Tensor grad_out, Tensor grad, Tensor R1, Tensor R2) -> (Tensor, Tensor, Tensor)"
#define TORCHLIE_SCHEMA_so3_chordal_reduce "(Tensor R1, Tensor R2, bool mean) -> Tensor"
#define TORCHLIE_SCHEMA_so3_chordal_backward_first "(Tensor grad, Tensor R1, Tensor R2) -> Tensor"
#define TORCHLIE_SCHEMA_so3_chordal_reduce_and_grad "(Tensor R1, Tensor R2, bool mean) -> (Tensor, Tensor)"
#define TORCHLIE_SCHEMA_so3_chordal_reduce_and_grads "(Tensor R1, Tensor R2, bool mean) -> (Tensor, Tensor, Tensor)"
#define TORCHLIE_SCHEMA_so3_chordal_jvp "(Tensor R1, Tensor R2, Tensor tangent) -> Tensor"

// Horner form of the Taylor series of A(s), in the precision of T
template <typename T>
C10_HOST_DEVICE inline T series_A(T s) {
  if constexpr (sizeof(typename Real<T>::type) == sizeof(double)) {
    T r = T(1.9572941063391263e-20);
    r = r * s + T(-8.22063524662433e-18);
    r = r * s + T(2.8114572543455206e-15);
    r = r * s + T(-7.647163731819816e-13);
    r = r * s + T(1.6059043836821613e-10);
    r = r * s + T(-2.505210838544172e-08);
    r = r * s + T(2.7557319223985893e-06);
    r = r * s + T(-0.0001984126984126984);
    r = r * s + T(0.008333333333333333);
    r = r * s + T(-0.16666666666666666);
    r = r * s + T(1.0);
    return r;
  } else {
    T r = T(1.6059043836821613e-10);
    r = r * s + T(-2.505210838544172e-08);
    r = r * s + T(2.7557319223985893e-06);
    r = r * s + T(-0.0001984126984126984);
    r = r * s + T(0.008333333333333333);
    r = r * s + T(-0.16666666666666666);
    r = r * s + T(1.0);
    return r;
  }
}

// Horner form of the Taylor series of B(s), in the precision of T
template <typename T>
C10_HOST_DEVICE inline T series_B(T s) {
  if constexpr (sizeof(typename Real<T>::type) == sizeof(double)) {
    T r = T(8.896791392450574e-22);
    r = r * s + T(-4.110317623312165e-19);
    r = r * s + T(1.5619206968586225e-16);
    r = r * s + T(-4.779477332387385e-14);
    r = r * s + T(1.1470745597729725e-11);
    r = r * s + T(-2.08767569878681e-09);
    r = r * s + T(2.755731922398589e-07);
    r = r * s + T(-2.48015873015873e-05);
    r = r * s + T(0.001388888888888889);
    r = r * s + T(-0.041666666666666664);
    r = r * s + T(0.5);
    return r;
  } else {
    T r = T(1.1470745597729725e-11);
    r = r * s + T(-2.08767569878681e-09);
    r = r * s + T(2.755731922398589e-07);
    r = r * s + T(-2.48015873015873e-05);
    r = r * s + T(0.001388888888888889);
    r = r * s + T(-0.041666666666666664);
    r = r * s + T(0.5);
    return r;
  }
}

// Horner form of the Taylor series of C(s), in the precision of T
template <typename T>
C10_HOST_DEVICE inline T series_C(T s) {
  if constexpr (sizeof(typename Real<T>::type) == sizeof(double)) {
    T r = T(3.868170170630684e-23);
    r = r * s + T(-1.9572941063391263e-20);
    r = r * s + T(8.22063524662433e-18);
    r = r * s + T(-2.8114572543455206e-15);
    r = r * s + T(7.647163731819816e-13);
    r = r * s + T(-1.6059043836821613e-10);
    r = r * s + T(2.505210838544172e-08);
    r = r * s + T(-2.7557319223985893e-06);
    r = r * s + T(0.0001984126984126984);
    r = r * s + T(-0.008333333333333333);
    r = r * s + T(0.16666666666666666);
    return r;
  } else {
    T r = T(7.647163731819816e-13);
    r = r * s + T(-1.6059043836821613e-10);
    r = r * s + T(2.505210838544172e-08);
    r = r * s + T(-2.7557319223985893e-06);
    r = r * s + T(0.0001984126984126984);
    r = r * s + T(-0.008333333333333333);
    r = r * s + T(0.16666666666666666);
    return r;
  }
}

// Horner form of the Taylor series of D(s), in the precision of T
template <typename T>
C10_HOST_DEVICE inline T series_D(T s) {
  if constexpr (sizeof(typename Real<T>::type) == sizeof(double)) {
    T r = T(5.5090028283602295e-18);
    r = r * s + T(2.174868698558062e-16);
    r = r * s + T(8.586062056277845e-15);
    r = r * s + T(3.3896802963225827e-13);
    r = r * s + T(1.3382536530684679e-11);
    r = r * s + T(5.284190138687493e-10);
    r = r * s + T(2.08767569878681e-08);
    r = r * s + T(8.267195767195768e-07);
    r = r * s + T(3.306878306878307e-05);
    r = r * s + T(0.001388888888888889);
    r = r * s + T(0.08333333333333333);
    return r;
  } else {
    T r = T(1.3382536530684679e-11);
    r = r * s + T(5.284190138687493e-10);
    r = r * s + T(2.08767569878681e-08);
    r = r * s + T(8.267195767195768e-07);
    r = r * s + T(3.306878306878307e-05);
    r = r * s + T(0.001388888888888889);
    r = r * s + T(0.08333333333333333);
    return r;
  }
}

// Horner form of the Taylor series of E(s), in the precision of T
template <typename T>
C10_HOST_DEVICE inline T series_E(T s) {
  if constexpr (sizeof(typename Real<T>::type) == sizeof(double)) {
    T r = T(1.6117375710961184e-24);
    r = r * s + T(-8.896791392450574e-22);
    r = r * s + T(4.110317623312165e-19);
    r = r * s + T(-1.5619206968586225e-16);
    r = r * s + T(4.779477332387385e-14);
    r = r * s + T(-1.1470745597729725e-11);
    r = r * s + T(2.08767569878681e-09);
    r = r * s + T(-2.755731922398589e-07);
    r = r * s + T(2.48015873015873e-05);
    r = r * s + T(-0.001388888888888889);
    r = r * s + T(0.041666666666666664);
    return r;
  } else {
    T r = T(4.779477332387385e-14);
    r = r * s + T(-1.1470745597729725e-11);
    r = r * s + T(2.08767569878681e-09);
    r = r * s + T(-2.755731922398589e-07);
    r = r * s + T(2.48015873015873e-05);
    r = r * s + T(-0.001388888888888889);
    r = r * s + T(0.041666666666666664);
    return r;
  }
}

// Horner form of the Taylor series of F(s), in the precision of T
template <typename T>
C10_HOST_DEVICE inline T series_F(T s) {
  if constexpr (sizeof(typename Real<T>::type) == sizeof(double)) {
    T r = T(7.091645312822921e-25);
    r = r * s + T(-3.868170170630684e-22);
    r = r * s + T(1.7615646957052136e-19);
    r = r * s + T(-6.576508197299464e-17);
    r = r * s + T(1.9680200780418645e-14);
    r = r * s + T(-4.58829823909189e-12);
    r = r * s + T(8.029521918410807e-10);
    r = r * s + T(-1.0020843354176688e-07);
    r = r * s + T(8.267195767195768e-06);
    r = r * s + T(-0.0003968253968253968);
    r = r * s + T(0.008333333333333333);
    return r;
  } else {
    T r = T(1.9680200780418645e-14);
    r = r * s + T(-4.58829823909189e-12);
    r = r * s + T(8.029521918410807e-10);
    r = r * s + T(-1.0020843354176688e-07);
    r = r * s + T(8.267195767195768e-06);
    r = r * s + T(-0.0003968253968253968);
    r = r * s + T(0.008333333333333333);
    return r;
  }
}

// Horner form of the Taylor series of dA/ds, in the precision of T
template <typename T>
C10_HOST_DEVICE inline T series_dA(T s) {
  if constexpr (sizeof(typename Real<T>::type) == sizeof(double)) {
    T r = T(1.9572941063391261e-19);
    r = r * s + T(-7.398571721961897e-17);
    r = r * s + T(2.2491658034764165e-14);
    r = r * s + T(-5.353014612273871e-12);
    r = r * s + T(9.635426302092969e-10);
    r = r * s + T(-1.252605419272086e-07);
    r = r * s + T(1.1022927689594357e-05);
    r = r * s + T(-0.0005952380952380953);
    r = r * s + T(0.016666666666666666);
    r = r * s + T(-0.16666666666666666);
    return r;
  } else {
    T r = T(9.635426302092969e-10);
    r = r * s + T(-1.252605419272086e-07);
    r = r * s + T(1.1022927689594357e-05);
    r = r * s + T(-0.0005952380952380953);
    r = r * s + T(0.016666666666666666);
    r = r * s + T(-0.16666666666666666);
    return r;
  }
}

// Horner form of the Taylor series of dB/ds, in the precision of T
template <typename T>
C10_HOST_DEVICE inline T series_dB(T s) {
  if constexpr (sizeof(typename Real<T>::type) == sizeof(double)) {
    T r = T(8.896791392450574e-21);
    r = r * s + T(-3.6992858609809485e-18);
    r = r * s + T(1.249536557486898e-15);
    r = r * s + T(-3.3456341326711696e-13);
    r = r * s + T(6.882447358637835e-11);
    r = r * s + T(-1.043837849393405e-08);
    r = r * s + T(1.1022927689594355e-06);
    r = r * s + T(-7.440476190476191e-05);
    r = r * s + T(0.002777777777777778);
    r = r * s + T(-0.041666666666666664);
    return r;
  } else {
    T r = T(6.882447358637835e-11);
    r = r * s + T(-1.043837849393405e-08);
    r = r * s + T(1.1022927689594355e-06);
    r = r * s + T(-7.440476190476191e-05);
    r = r * s + T(0.002777777777777778);
    r = r * s + T(-0.041666666666666664);
    return r;
  }
}

// c0 + x·(c1 + x·(c2 + …)), in the precision of T
template <typename T>
C10_HOST_DEVICE inline T horner(T, double c0) {
  return T(c0);
}
template <typename T, typename... Cs>
C10_HOST_DEVICE inline T horner(T x, double c0, Cs... cs) {
  return T(c0) + x * horner(x, cs...);
}

// Sim(3): the series of a (torchlie/sim3.py _W_KEYS) in σ, in the precision of T
template <typename T>
C10_HOST_DEVICE inline T sim3_series_a(T sigma) {
  if constexpr (sizeof(typename Real<T>::type) == sizeof(double)) {
    T r = horner(sigma, 1.0, 0.5, 0.16666666666666666, 0.041666666666666664, 0.008333333333333333,
        0.001388888888888889, 0.0001984126984126984, 2.48015873015873e-05, 2.7557319223985893e-06,
        2.755731922398589e-07, 2.505210838544172e-08, 2.08767569878681e-09, 1.6059043836821613e-10,
        1.1470745597729725e-11, 7.647163731819816e-13, 4.779477332387385e-14, 2.8114572543455206e-15,
        1.5619206968586225e-16, 8.22063524662433e-18, 4.110317623312165e-19, 1.9572941063391263e-20);
    return r;
  } else {
    T r = horner(sigma, 1.0, 0.5, 0.16666666666666666, 0.041666666666666664, 0.008333333333333333,
        0.001388888888888889, 0.0001984126984126984, 2.48015873015873e-05, 2.7557319223985893e-06,
        2.755731922398589e-07, 2.505210838544172e-08, 2.08767569878681e-09, 1.6059043836821613e-10);
    return r;
  }
}

// Sim(3): the series of b (torchlie/sim3.py _W_KEYS) in σ and s = θ², in the precision of T
template <typename T>
C10_HOST_DEVICE inline T sim3_series_b(T sigma, T s) {
  if constexpr (sizeof(typename Real<T>::type) == sizeof(double)) {
    T r = horner(sigma, 8.896791392450574e-22);
    r = r * s + horner(sigma, -4.110317623312165e-19, -3.9145882126782523e-19, -1.8683261924146203e-19);
    r = r * s + horner(sigma, 1.5619206968586225e-16, 1.4797143443923793e-16, 7.028643135863802e-17,
        2.2313152812266037e-17, 5.324729648381668e-18);
    r = r * s + horner(sigma, -4.779477332387385e-14, -4.498331606952833e-14, -2.1242121477277268e-14,
        -6.708038361245453e-15, -1.5931591107957952e-15, -3.0345887824681813e-16, -4.827754881199379e-17);
    r = r * s + horner(sigma, 1.1470745597729725e-11, 1.0706029224547743e-11, 5.018451199006754e-12,
        1.5744160624334915e-12, 3.717371258523522e-13, 7.043440279307726e-14, 1.1152113775570566e-14,
        1.5172943912340905e-15, 1.8104080804497672e-16);
    r = r * s + horner(sigma, -2.08767569878681e-09, -1.9270852604185937e-09, -8.947181566229185e-10,
        -2.783567598382413e-10, -6.523986558708781e-11, -1.2280445286981234e-11, -1.9330330544322313e-12,
        -2.6161349608857266e-13, -3.106660266051801e-14, -3.2874711810071962e-15, -3.1380406727795966e-16);
    r = r * s + horner(sigma, 2.755731922398589e-07, 2.505210838544172e-07, 1.1482216343327455e-07,
        3.532989644100755e-08, 8.201583102376754e-09, 1.5309621791103272e-09, 2.3921284048598865e-10,
        3.216307098971276e-11, 3.797029214063312e-12, 3.996872856908749e-13, 3.797029214063312e-14,
        3.2874711810071962e-15, 2.615033893982997e-16);
    r = r * s + horner(sigma, -2.48015873015873e-05, -2.2045855379188714e-05, -9.92063492063492e-06,
        -3.006253006253006e-06, -6.889329805996473e-07, -1.2718762718762718e-07, -1.968379944570421e-08,
        -2.624506592760561e-09, -3.0755936633912826e-10, -3.216307098971276e-11, -3.0376233712506492e-12,
        -2.6161349608857266e-13, -2.0711068440345336e-14, -1.5172943912340905e-15, -1.0345189031141527e-16);
    r = r * s + horner(sigma, 0.001388888888888889, 0.0011904761904761906, 0.0005208333333333333,
        0.00015432098765432098, 3.472222222222222e-05, 6.313131313131313e-06, 9.645061728395062e-07,
        1.2718762718762718e-07, 1.4762849584278155e-08, 1.5309621791103272e-09, 1.4352770429159317e-10,
        1.2280445286981234e-11, 9.665165272161156e-13, 7.043440279307726e-14, 4.7794773323873856e-15,
        3.0345887824681813e-16, 1.8104080804497672e-17);
    r = r * s + horner(sigma, -0.041666666666666664, -0.03333333333333333, -0.013888888888888888,
        -0.003968253968253968, -0.0008680555555555555, -0.00015432098765432098, -2.3148148148148147e-05,
        -3.006253006253006e-06, -3.4446649029982366e-07, -3.532989644100755e-08, -3.2806332409507015e-09,
        -2.783567598382413e-10, -2.1746621862362604e-11, -1.5744160624334915e-12, -1.0621060738638634e-13,
        -6.708038361245453e-15, -3.982897776989488e-16, -2.2313152812266037e-17, -1.1832732551959262e-18);
    r = r * s + horner(sigma, 0.5, 0.3333333333333333, 0.125, 0.03333333333333333, 0.006944444444444444,
        0.0011904761904761906, 0.00017361111111111112, 2.2045855379188714e-05, 2.48015873015873e-06,
        2.505210838544172e-07, 2.296443268665491e-08, 1.9270852604185937e-09, 1.4911969277048643e-10,
        1.0706029224547743e-11, 7.169215998581078e-13, 4.498331606952833e-14, 2.6552651846596585e-15,
        1.4797143443923793e-16, 7.809603484293113e-18, 3.9145882126782523e-19, 1.8683261924146203e-20);
    return r;
  } else {
    T r = horner(sigma, 1.1470745597729725e-11);
    r = r * s + horner(sigma, -2.08767569878681e-09, -1.9270852604185937e-09, -8.947181566229185e-10);
    r = r * s + horner(sigma, 2.755731922398589e-07, 2.505210838544172e-07, 1.1482216343327455e-07,
        3.532989644100755e-08, 8.201583102376754e-09);
    r = r * s + horner(sigma, -2.48015873015873e-05, -2.2045855379188714e-05, -9.92063492063492e-06,
        -3.006253006253006e-06, -6.889329805996473e-07, -1.2718762718762718e-07, -1.968379944570421e-08);
    r = r * s + horner(sigma, 0.001388888888888889, 0.0011904761904761906, 0.0005208333333333333,
        0.00015432098765432098, 3.472222222222222e-05, 6.313131313131313e-06, 9.645061728395062e-07,
        1.2718762718762718e-07, 1.4762849584278155e-08);
    r = r * s + horner(sigma, -0.041666666666666664, -0.03333333333333333, -0.013888888888888888,
        -0.003968253968253968, -0.0008680555555555555, -0.00015432098765432098, -2.3148148148148147e-05,
        -3.006253006253006e-06, -3.4446649029982366e-07, -3.532989644100755e-08, -3.2806332409507015e-09);
    r = r * s + horner(sigma, 0.5, 0.3333333333333333, 0.125, 0.03333333333333333, 0.006944444444444444,
        0.0011904761904761906, 0.00017361111111111112, 2.2045855379188714e-05, 2.48015873015873e-06,
        2.505210838544172e-07, 2.296443268665491e-08, 1.9270852604185937e-09, 1.4911969277048643e-10);
    return r;
  }
}

// Sim(3): the series of c (torchlie/sim3.py _W_KEYS) in σ and s = θ², in the precision of T
template <typename T>
C10_HOST_DEVICE inline T sim3_series_c(T sigma, T s) {
  if constexpr (sizeof(typename Real<T>::type) == sizeof(double)) {
    T r = horner(sigma, 3.868170170630684e-23);
    r = r * s + horner(sigma, -1.9572941063391263e-20, -1.8683261924146203e-20, -8.93547309415688e-21);
    r = r * s + horner(sigma, 8.22063524662433e-18, 7.809603484293113e-18, 3.7188588020443394e-18,
        1.1832732551959262e-18, 2.829566479816345e-19);
    r = r * s + horner(sigma, -2.8114572543455206e-15, -2.6552651846596585e-15, -1.2577571927335224e-15,
        -3.982897776989488e-16, -9.483089945213066e-17, -1.8104080804497672e-17, -2.8861578094126723e-18);
    r = r * s + horner(sigma, 7.647163731819816e-13, 7.169215998581078e-13, 3.373748705214625e-13,
        1.0621060738638634e-13, 2.515514385467045e-14, 4.7794773323873856e-15, 7.586471956170452e-16,
        1.0345189031141527e-16, 1.2369247754625738e-17);
    r = r * s + horner(sigma, -1.6059043836821613e-10, -1.4911969277048643e-10, -6.958918995956033e-11,
        -2.1746621862362604e-11, -5.116852202908848e-12, -9.665165272161156e-13, -1.5260787271833406e-13,
        -2.0711068440345336e-14, -2.4656033857553973e-15, -2.615033893982997e-16, -2.5013367681576493e-17);
    r = r * s + horner(sigma, 2.505210838544172e-08, 2.296443268665491e-08, 1.0598968932302266e-08,
        3.2806332409507015e-09, 7.654810895551636e-10, 1.4352770429159317e-10, 2.251414969279893e-11,
        3.0376233712506492e-12, 3.597185571217874e-13, 3.797029214063312e-14, 3.6162182991079156e-15,
        3.1380406727795966e-16, 2.5013367681576493e-17);
    r = r * s + horner(sigma, -2.7557319223985893e-06, -2.48015873015873e-06, -1.1273448773448773e-06,
        -3.4446649029982366e-07, -7.9492266992267e-08, -1.4762849584278155e-08, -2.2964432686654908e-09,
        -3.0755936633912826e-10, -3.6183454863426854e-11, -3.797029214063312e-12, -3.597185571217874e-13,
        -3.106660266051801e-14, -2.4656033857553973e-15, -1.8104080804497672e-16, -1.2369247754625738e-17);
    r = r * s + horner(sigma, 0.0001984126984126984, 0.00017361111111111112, 7.716049382716049e-05,
        2.3148148148148147e-05, 5.260942760942761e-06, 9.645061728395062e-07, 1.4838556505223173e-07,
        1.968379944570421e-08, 2.2964432686654908e-09, 2.3921284048598865e-10, 2.251414969279893e-11,
        1.9330330544322313e-12, 1.5260787271833406e-13, 1.1152113775570566e-14, 7.586471956170452e-16,
        4.827754881199379e-17, 2.8861578094126723e-18);
    r = r * s + horner(sigma, -0.008333333333333333, -0.006944444444444444, -0.002976190476190476,
        -0.0008680555555555555, -0.00019290123456790122, -3.472222222222222e-05, -5.260942760942761e-06,
        -6.889329805996473e-07, -7.9492266992267e-08, -8.201583102376754e-09, -7.654810895551636e-10,
        -6.523986558708781e-11, -5.116852202908848e-12, -3.717371258523522e-13, -2.515514385467045e-14,
        -1.5931591107957952e-15, -9.483089945213066e-17, -5.324729648381668e-18, -2.829566479816345e-19);
    r = r * s + horner(sigma, 0.16666666666666666, 0.125, 0.05, 0.013888888888888888, 0.002976190476190476,
        0.0005208333333333333, 7.716049382716049e-05, 9.92063492063492e-06, 1.1273448773448773e-06,
        1.1482216343327455e-07, 1.0598968932302266e-08, 8.947181566229185e-10, 6.958918995956033e-11,
        5.018451199006754e-12, 3.373748705214625e-13, 2.1242121477277268e-14, 1.2577571927335224e-15,
        7.028643135863802e-17, 3.7188588020443394e-18, 1.8683261924146203e-19, 8.93547309415688e-21);
    return r;
  } else {
    T r = horner(sigma, 7.647163731819816e-13);
    r = r * s + horner(sigma, -1.6059043836821613e-10, -1.4911969277048643e-10, -6.958918995956033e-11);
    r = r * s + horner(sigma, 2.505210838544172e-08, 2.296443268665491e-08, 1.0598968932302266e-08,
        3.2806332409507015e-09, 7.654810895551636e-10);
    r = r * s + horner(sigma, -2.7557319223985893e-06, -2.48015873015873e-06, -1.1273448773448773e-06,
        -3.4446649029982366e-07, -7.9492266992267e-08, -1.4762849584278155e-08, -2.2964432686654908e-09);
    r = r * s + horner(sigma, 0.0001984126984126984, 0.00017361111111111112, 7.716049382716049e-05,
        2.3148148148148147e-05, 5.260942760942761e-06, 9.645061728395062e-07, 1.4838556505223173e-07,
        1.968379944570421e-08, 2.2964432686654908e-09);
    r = r * s + horner(sigma, -0.008333333333333333, -0.006944444444444444, -0.002976190476190476,
        -0.0008680555555555555, -0.00019290123456790122, -3.472222222222222e-05, -5.260942760942761e-06,
        -6.889329805996473e-07, -7.9492266992267e-08, -8.201583102376754e-09, -7.654810895551636e-10);
    r = r * s + horner(sigma, 0.16666666666666666, 0.125, 0.05, 0.013888888888888888, 0.002976190476190476,
        0.0005208333333333333, 7.716049382716049e-05, 9.92063492063492e-06, 1.1273448773448773e-06,
        1.1482216343327455e-07, 1.0598968932302266e-08, 8.947181566229185e-10, 6.958918995956033e-11);
    return r;
  }
}

// Sim(3): the series of da (torchlie/sim3.py _W_KEYS) in σ, in the precision of T
template <typename T>
C10_HOST_DEVICE inline T sim3_series_da(T sigma) {
  if constexpr (sizeof(typename Real<T>::type) == sizeof(double)) {
    T r = horner(sigma, 0.5, 0.3333333333333333, 0.125, 0.03333333333333333, 0.006944444444444444,
        0.0011904761904761906, 0.00017361111111111112, 2.2045855379188714e-05, 2.48015873015873e-06,
        2.505210838544172e-07, 2.296443268665491e-08, 1.9270852604185937e-09, 1.4911969277048643e-10,
        1.0706029224547743e-11, 7.169215998581078e-13, 4.498331606952833e-14, 2.6552651846596585e-15,
        1.4797143443923793e-16, 7.809603484293113e-18, 3.9145882126782523e-19, 1.8683261924146203e-20);
    return r;
  } else {
    T r = horner(sigma, 0.5, 0.3333333333333333, 0.125, 0.03333333333333333, 0.006944444444444444,
        0.0011904761904761906, 0.00017361111111111112, 2.2045855379188714e-05, 2.48015873015873e-06,
        2.505210838544172e-07, 2.296443268665491e-08, 1.9270852604185937e-09, 1.4911969277048643e-10);
    return r;
  }
}

// Sim(3): the series of b_s (torchlie/sim3.py _W_KEYS) in σ and s = θ², in the precision of T
template <typename T>
C10_HOST_DEVICE inline T sim3_series_b_s(T sigma, T s) {
  if constexpr (sizeof(typename Real<T>::type) == sizeof(double)) {
    T r = horner(sigma, -1.77291132820573e-23);
    r = r * s + horner(sigma, 8.896791392450573e-21, 8.509974375387505e-21, 4.07769605487318e-21);
    r = r * s + horner(sigma, -3.6992858609809485e-18, -3.523129391410427e-18, -1.6814935731731583e-18,
        -5.361283856494128e-19, -1.2844742572850515e-19);
    r = r * s + horner(sigma, 1.249536557486898e-15, 1.1837714755139035e-15, 5.622914508691042e-16,
        1.785052224981283e-16, 4.2597837187053344e-17, 8.149151461871075e-18, 1.3016005807155189e-18);
    r = r * s + horner(sigma, -3.3456341326711696e-13, -3.148832124866983e-13, -1.4869485034094088e-13,
        -4.6956268528718174e-14, -1.1152113775570566e-14, -2.1242121477277267e-15, -3.3794284168395653e-16,
        -4.6178524950602756e-17, -5.531802468040955e-18);
    r = r * s + horner(sigma, 6.882447358637835e-11, 6.423617534728645e-11, 3.0110707194040527e-11,
        9.44649637460095e-12, 2.2304227551141133e-12, 4.226064167584635e-13, 6.69126826534234e-14,
        9.103766347404544e-15, 1.0862448482698604e-15, 1.154463123765069e-16, 1.106360493608191e-17);
    r = r * s + horner(sigma, -1.043837849393405e-08, -9.635426302092969e-09, -4.473590783114593e-09,
        -1.3917837991912067e-09, -3.2619932793543907e-10, -6.140222643490618e-11, -9.665165272161157e-12,
        -1.3080674804428634e-12, -1.5533301330259002e-13, -1.643735590503598e-14, -1.5690203363897981e-15,
        -1.3643655099041724e-16, -1.0895974558262487e-17);
    r = r * s + horner(sigma, 1.1022927689594355e-06, 1.0020843354176687e-06, 4.592886537330982e-07,
        1.413195857640302e-07, 3.2806332409507015e-08, 6.123848716441309e-09, 9.568513619439546e-10,
        1.2865228395885104e-10, 1.5188116856253248e-11, 1.5987491427634996e-12, 1.5188116856253247e-13,
        1.3149884724028785e-14, 1.0460135575931988e-15, 7.69642082510046e-17, 5.268383302896148e-18);
    r = r * s + horner(sigma, -7.440476190476191e-05, -6.613756613756614e-05, -2.9761904761904762e-05,
        -9.018759018759019e-06, -2.066798941798942e-06, -3.8156288156288156e-07, -5.905139833711262e-08,
        -7.873519778281684e-09, -9.226780990173847e-10, -9.648921296913828e-11, -9.112870113751948e-12,
        -7.84840488265718e-13, -6.213320532103601e-14, -4.551883173702272e-15, -3.103556709342458e-16,
        -1.979079640740118e-17, -1.1853862431516333e-18);
    r = r * s + horner(sigma, 0.002777777777777778, 0.002380952380952381, 0.0010416666666666667,
        0.00030864197530864197, 6.944444444444444e-05, 1.2626262626262626e-05, 1.9290123456790124e-06,
        2.5437525437525436e-07, 2.952569916855631e-08, 3.0619243582206544e-09, 2.8705540858318635e-10,
        2.4560890573962468e-11, 1.9330330544322313e-12, 1.4086880558615452e-13, 9.558954664774771e-15,
        6.069177564936363e-16, 3.6208161608995344e-17, 2.0372878654677687e-18, 1.0846671505962658e-19);
    r = r * s + horner(sigma, -0.041666666666666664, -0.03333333333333333, -0.013888888888888888,
        -0.003968253968253968, -0.0008680555555555555, -0.00015432098765432098, -2.3148148148148147e-05,
        -3.006253006253006e-06, -3.4446649029982366e-07, -3.532989644100755e-08, -3.2806332409507015e-09,
        -2.783567598382413e-10, -2.1746621862362604e-11, -1.5744160624334915e-12, -1.0621060738638634e-13,
        -6.708038361245453e-15, -3.982897776989488e-16, -2.2313152812266037e-17, -1.1832732551959262e-18,
        -5.956982062771253e-20, -2.8543872384112254e-21);
    return r;
  } else {
    T r = horner(sigma, -3.3456341326711696e-13);
    r = r * s + horner(sigma, 6.882447358637835e-11, 6.423617534728645e-11, 3.0110707194040527e-11);
    r = r * s + horner(sigma, -1.043837849393405e-08, -9.635426302092969e-09, -4.473590783114593e-09,
        -1.3917837991912067e-09, -3.2619932793543907e-10);
    r = r * s + horner(sigma, 1.1022927689594355e-06, 1.0020843354176687e-06, 4.592886537330982e-07,
        1.413195857640302e-07, 3.2806332409507015e-08, 6.123848716441309e-09, 9.568513619439546e-10);
    r = r * s + horner(sigma, -7.440476190476191e-05, -6.613756613756614e-05, -2.9761904761904762e-05,
        -9.018759018759019e-06, -2.066798941798942e-06, -3.8156288156288156e-07, -5.905139833711262e-08,
        -7.873519778281684e-09, -9.226780990173847e-10);
    r = r * s + horner(sigma, 0.002777777777777778, 0.002380952380952381, 0.0010416666666666667,
        0.00030864197530864197, 6.944444444444444e-05, 1.2626262626262626e-05, 1.9290123456790124e-06,
        2.5437525437525436e-07, 2.952569916855631e-08, 3.0619243582206544e-09, 2.8705540858318635e-10);
    r = r * s + horner(sigma, -0.041666666666666664, -0.03333333333333333, -0.013888888888888888,
        -0.003968253968253968, -0.0008680555555555555, -0.00015432098765432098, -2.3148148148148147e-05,
        -3.006253006253006e-06, -3.4446649029982366e-07, -3.532989644100755e-08, -3.2806332409507015e-09,
        -2.783567598382413e-10, -2.1746621862362604e-11);
    return r;
  }
}

// Sim(3): the series of c_s (torchlie/sim3.py _W_KEYS) in σ and s = θ², in the precision of T
template <typename T>
C10_HOST_DEVICE inline T sim3_series_c_s(T sigma, T s) {
  if constexpr (sizeof(typename Real<T>::type) == sizeof(double)) {
    T r = horner(sigma, -7.091645312822921e-25);
    r = r * s + horner(sigma, 3.868170170630684e-22, 3.7069964135210724e-22, 1.7793582784901148e-22);
    r = r * s + horner(sigma, -1.7615646957052136e-19, -1.6814935731731584e-19, -8.041925784741192e-20,
        -2.568948514570103e-20, -6.165476434968248e-21);
    r = r * s + horner(sigma, 6.576508197299464e-17, 6.24768278743449e-17, 2.9750870416354715e-17,
        9.46618604156741e-18, 2.263653183853076e-18, 4.338668602385063e-19, 6.9418697638161e-20);
    r = r * s + horner(sigma, -1.9680200780418645e-14, -1.858685629261761e-14, -8.804300349134657e-15,
        -2.7880284438926416e-15, -6.638162961649146e-16, -1.267285656314837e-16, -2.0203104665888705e-17,
        -2.7659012340204774e-18, -3.319081480824573e-19);
    r = r * s + horner(sigma, 4.58829823909189e-12, 4.301529599148647e-12, 2.024249223128775e-12,
        6.372636443183181e-13, 1.509308631280227e-13, 2.867686399432431e-14, 4.551883173702272e-15,
        6.207113418684916e-16, 7.421548652775442e-17, 7.902574954344222e-18, 7.586471956170453e-19);
    r = r * s + horner(sigma, -8.029521918410807e-10, -7.455984638524321e-10, -3.4794594979780167e-10,
        -1.0873310931181302e-10, -2.558426101454424e-11, -4.8325826360805786e-12, -7.630393635916703e-13,
        -1.0355534220172669e-13, -1.2328016928776986e-14, -1.3075169469914984e-15, -1.2506683840788247e-16,
        -1.0895974558262487e-17, -8.71677964660999e-19);
    r = r * s + horner(sigma, 1.0020843354176688e-07, 9.185773074661964e-08, 4.2395875729209064e-08,
        1.3122532963802806e-08, 3.0619243582206544e-09, 5.741108171663727e-10, 9.005659877119572e-11,
        1.2150493485002597e-11, 1.4388742284871496e-12, 1.5188116856253247e-13, 1.4464873196431662e-14,
        1.2552162691118387e-15, 1.0005347072630597e-16, 7.375736624054606e-18, 5.057647970780301e-19);
    r = r * s + horner(sigma, -8.267195767195768e-06, -7.4404761904761905e-06, -3.382034632034632e-06,
        -1.033399470899471e-06, -2.38476800976801e-07, -4.428854875283447e-08, -6.889329805996473e-09,
        -9.226780990173847e-10, -1.0855036459028056e-10, -1.1391087642189935e-11, -1.0791556713653623e-12,
        -9.319980798155401e-14, -7.396810157266192e-15, -5.431224241349302e-16, -3.710774326387721e-17,
        -2.3707724863032666e-18, -1.42246349178196e-19);
    r = r * s + horner(sigma, 0.0003968253968253968, 0.00034722222222222224, 0.00015432098765432098,
        4.6296296296296294e-05, 1.0521885521885522e-05, 1.9290123456790124e-06, 2.9677113010446346e-07,
        3.936759889140842e-08, 4.5928865373309815e-09, 4.784256809719773e-10, 4.502829938559786e-11,
        3.8660661088644625e-12, 3.052157454366681e-13, 2.2304227551141133e-14, 1.5172943912340905e-15,
        9.655509762398758e-17, 5.7723156188253445e-18, 3.254001451788797e-19, 1.735467440954025e-20);
    r = r * s + horner(sigma, -0.008333333333333333, -0.006944444444444444, -0.002976190476190476,
        -0.0008680555555555555, -0.00019290123456790122, -3.472222222222222e-05, -5.260942760942761e-06,
        -6.889329805996473e-07, -7.9492266992267e-08, -8.201583102376754e-09, -7.654810895551636e-10,
        -6.523986558708781e-11, -5.116852202908848e-12, -3.717371258523522e-13, -2.515514385467045e-14,
        -1.5931591107957952e-15, -9.483089945213066e-17, -5.324729648381668e-18, -2.829566479816345e-19,
        -1.427193619205613e-20, -6.8505293721869415e-22);
    return r;
  } else {
    T r = horner(sigma, -1.9680200780418645e-14);
    r = r * s + horner(sigma, 4.58829823909189e-12, 4.301529599148647e-12, 2.024249223128775e-12);
    r = r * s + horner(sigma, -8.029521918410807e-10, -7.455984638524321e-10, -3.4794594979780167e-10,
        -1.0873310931181302e-10, -2.558426101454424e-11);
    r = r * s + horner(sigma, 1.0020843354176688e-07, 9.185773074661964e-08, 4.2395875729209064e-08,
        1.3122532963802806e-08, 3.0619243582206544e-09, 5.741108171663727e-10, 9.005659877119572e-11);
    r = r * s + horner(sigma, -8.267195767195768e-06, -7.4404761904761905e-06, -3.382034632034632e-06,
        -1.033399470899471e-06, -2.38476800976801e-07, -4.428854875283447e-08, -6.889329805996473e-09,
        -9.226780990173847e-10, -1.0855036459028056e-10);
    r = r * s + horner(sigma, 0.0003968253968253968, 0.00034722222222222224, 0.00015432098765432098,
        4.6296296296296294e-05, 1.0521885521885522e-05, 1.9290123456790124e-06, 2.9677113010446346e-07,
        3.936759889140842e-08, 4.5928865373309815e-09, 4.784256809719773e-10, 4.502829938559786e-11);
    r = r * s + horner(sigma, -0.008333333333333333, -0.006944444444444444, -0.002976190476190476,
        -0.0008680555555555555, -0.00019290123456790122, -3.472222222222222e-05, -5.260942760942761e-06,
        -6.889329805996473e-07, -7.9492266992267e-08, -8.201583102376754e-09, -7.654810895551636e-10,
        -6.523986558708781e-11, -5.116852202908848e-12);
    return r;
  }
}

// Sim(3): the series of b_sigma (torchlie/sim3.py _W_KEYS) in σ and s = θ², in the precision of T
template <typename T>
C10_HOST_DEVICE inline T sim3_series_b_sigma(T sigma, T s) {
  if constexpr (sizeof(typename Real<T>::type) == sizeof(double)) {
    T r = horner(sigma, 8.509974375387505e-22);
    r = r * s + horner(sigma, -3.9145882126782523e-19, -3.7366523848292405e-19, -1.787094618831376e-19);
    r = r * s + horner(sigma, 1.4797143443923793e-16, 1.4057286271727604e-16, 6.693945843679812e-17,
        2.1298918593526672e-17, 5.093219663669421e-18);
    r = r * s + horner(sigma, -4.498331606952833e-14, -4.2484242954554536e-14, -2.012411508373636e-14,
        -6.372636443183181e-15, -1.5172943912340905e-15, -2.8966529287196275e-16, -4.6178524950602756e-17);
    r = r * s + horner(sigma, 1.0706029224547743e-11, 1.0036902398013508e-11, 4.723248187300475e-12,
        1.4869485034094089e-12, 3.521720139653863e-13, 6.69126826534234e-14, 1.0621060738638634e-14,
        1.4483264643598138e-15, 1.7316946856476033e-16);
    r = r * s + horner(sigma, -1.9270852604185937e-09, -1.789436313245837e-09, -8.350702795147239e-10,
        -2.6095946234835125e-10, -6.140222643490618e-11, -1.1598198326593388e-11, -1.831294472620009e-12,
        -2.4853282128414406e-13, -2.958724062906477e-14, -3.1380406727795963e-15, -3.0016041217891794e-16);
    r = r * s + horner(sigma, 2.505210838544172e-07, 2.296443268665491e-07, 1.0598968932302265e-07,
        3.2806332409507015e-08, 7.654810895551637e-09, 1.4352770429159319e-09, 2.251414969279893e-10,
        3.0376233712506496e-11, 3.5971855712178744e-12, 3.7970292140633116e-13, 3.6162182991079156e-14,
        3.1380406727795963e-15, 2.5013367681576494e-16);
    r = r * s + horner(sigma, -2.2045855379188714e-05, -1.984126984126984e-05, -9.018759018759019e-06,
        -2.7557319223985893e-06, -6.35938135938136e-07, -1.1810279667422524e-07, -1.8371546149323926e-08,
        -2.460474930713026e-09, -2.8946763890741483e-10, -3.0376233712506496e-11, -2.8777484569742993e-12,
        -2.4853282128414406e-13, -1.9724827086043178e-14, -1.4483264643598138e-15, -9.895398203700591e-17);
    r = r * s + horner(sigma, 0.0011904761904761906, 0.0010416666666666667, 0.000462962962962963,
        0.0001388888888888889, 3.1565656565656566e-05, 5.787037037037037e-06, 8.903133903133903e-07,
        1.1810279667422524e-07, 1.3778659611992945e-08, 1.4352770429159319e-09, 1.3508489815679357e-10,
        1.1598198326593388e-11, 9.156472363100044e-13, 6.69126826534234e-14, 4.551883173702272e-15,
        2.8966529287196275e-16, 1.7316946856476034e-17);
    r = r * s + horner(sigma, -0.03333333333333333, -0.027777777777777776, -0.011904761904761904,
        -0.003472222222222222, -0.0007716049382716049, -0.0001388888888888889, -2.1043771043771045e-05,
        -2.7557319223985893e-06, -3.17969067969068e-07, -3.2806332409507015e-08, -3.0619243582206544e-09,
        -2.6095946234835125e-10, -2.0467408811635392e-11, -1.4869485034094089e-12, -1.006205754186818e-13,
        -6.372636443183181e-15, -3.793235978085226e-16, -2.1298918593526672e-17, -1.131826591926538e-18);
    r = r * s + horner(sigma, 0.3333333333333333, 0.25, 0.1, 0.027777777777777776, 0.005952380952380952,
        0.0010416666666666667, 0.00015432098765432098, 1.984126984126984e-05, 2.2546897546897547e-06,
        2.296443268665491e-07, 2.1197937864604532e-08, 1.789436313245837e-09, 1.3917837991912066e-10,
        1.0036902398013508e-11, 6.74749741042925e-13, 4.2484242954554536e-14, 2.515514385467045e-15,
        1.4057286271727604e-16, 7.437717604088679e-18, 3.7366523848292405e-19, 1.787094618831376e-20);
    return r;
  } else {
    T r = horner(sigma, 1.0706029224547743e-11);
    r = r * s + horner(sigma, -1.9270852604185937e-09, -1.789436313245837e-09, -8.350702795147239e-10);
    r = r * s + horner(sigma, 2.505210838544172e-07, 2.296443268665491e-07, 1.0598968932302265e-07,
        3.2806332409507015e-08, 7.654810895551637e-09);
    r = r * s + horner(sigma, -2.2045855379188714e-05, -1.984126984126984e-05, -9.018759018759019e-06,
        -2.7557319223985893e-06, -6.35938135938136e-07, -1.1810279667422524e-07, -1.8371546149323926e-08);
    r = r * s + horner(sigma, 0.0011904761904761906, 0.0010416666666666667, 0.000462962962962963,
        0.0001388888888888889, 3.1565656565656566e-05, 5.787037037037037e-06, 8.903133903133903e-07,
        1.1810279667422524e-07, 1.3778659611992945e-08);
    r = r * s + horner(sigma, -0.03333333333333333, -0.027777777777777776, -0.011904761904761904,
        -0.003472222222222222, -0.0007716049382716049, -0.0001388888888888889, -2.1043771043771045e-05,
        -2.7557319223985893e-06, -3.17969067969068e-07, -3.2806332409507015e-08, -3.0619243582206544e-09);
    r = r * s + horner(sigma, 0.3333333333333333, 0.25, 0.1, 0.027777777777777776, 0.005952380952380952,
        0.0010416666666666667, 0.00015432098765432098, 1.984126984126984e-05, 2.2546897546897547e-06,
        2.296443268665491e-07, 2.1197937864604532e-08, 1.789436313245837e-09, 1.3917837991912066e-10);
    return r;
  }
}

// Sim(3): the series of c_sigma (torchlie/sim3.py _W_KEYS) in σ and s = θ², in the precision of T
template <typename T>
C10_HOST_DEVICE inline T sim3_series_c_sigma(T sigma, T s) {
  if constexpr (sizeof(typename Real<T>::type) == sizeof(double)) {
    T r = horner(sigma, 3.706996413521072e-23);
    r = r * s + horner(sigma, -1.8683261924146203e-20, -1.787094618831376e-20, -8.563161715233676e-21);
    r = r * s + horner(sigma, 7.809603484293113e-18, 7.437717604088679e-18, 3.5498197655877784e-18,
        1.131826591926538e-18, 2.711667876490664e-19);
    r = r * s + horner(sigma, -2.6552651846596585e-15, -2.515514385467045e-15, -1.1948693330968464e-15,
        -3.793235978085226e-16, -9.052040402248836e-17, -1.7316946856476034e-17, -2.7659012340204774e-18);
    r = r * s + horner(sigma, 7.169215998581078e-13, 6.74749741042925e-13, 3.1863182215915903e-13,
        1.006205754186818e-13, 2.3897386661936926e-14, 4.551883173702272e-15, 7.241632321799069e-16,
        9.895398203700591e-17, 1.1853862431516332e-17);
    r = r * s + horner(sigma, -1.4911969277048643e-10, -1.3917837991912066e-10, -6.523986558708781e-11,
        -2.0467408811635392e-11, -4.8325826360805786e-12, -9.156472363100044e-13, -1.4497747908241734e-13,
        -1.9724827086043178e-14, -2.353530504584697e-15, -2.5013367681576494e-16, -2.3971144028177474e-17);
    r = r * s + horner(sigma, 2.296443268665491e-08, 2.1197937864604532e-08, 9.841899722852104e-09,
        3.0619243582206544e-09, 7.176385214579659e-10, 1.3508489815679357e-10, 2.1263363598754546e-11,
        2.8777484569742993e-12, 3.4173262926569807e-13, 3.6162182991079156e-14, 3.451844740057556e-15,
        3.0016041217891794e-16, 2.3971144028177474e-17);
    r = r * s + horner(sigma, -2.48015873015873e-06, -2.2546897546897547e-06, -1.033399470899471e-06,
        -3.17969067969068e-07, -7.381424792139078e-08, -1.3778659611992945e-08, -2.1529155643738975e-09,
        -2.8946763890741483e-10, -3.417326292656981e-11, -3.5971855712178744e-12, -3.4173262926569807e-13,
        -2.958724062906477e-14, -2.353530504584697e-15, -1.7316946856476033e-16, -1.1853862431516332e-17);
    r = r * s + horner(sigma, 0.00017361111111111112, 0.00015432098765432098, 6.944444444444444e-05,
        2.1043771043771045e-05, 4.822530864197531e-06, 8.903133903133903e-07, 1.3778659611992944e-07,
        1.8371546149323926e-08, 2.1529155643738975e-09, 2.251414969279893e-10, 2.1263363598754546e-11,
        1.831294472620009e-12, 1.4497747908241734e-13, 1.0621060738638634e-14, 7.241632321799069e-16,
        4.6178524950602756e-17, 2.7659012340204774e-18);
    r = r * s + horner(sigma, -0.006944444444444444, -0.005952380952380952, -0.0026041666666666665,
        -0.0007716049382716049, -0.00017361111111111112, -3.1565656565656566e-05, -4.822530864197531e-06,
        -6.35938135938136e-07, -7.381424792139078e-08, -7.654810895551637e-09, -7.176385214579659e-10,
        -6.140222643490618e-11, -4.8325826360805786e-12, -3.521720139653863e-13, -2.3897386661936926e-14,
        -1.5172943912340905e-15, -9.052040402248836e-17, -5.093219663669421e-18, -2.711667876490664e-19);
    r = r * s + horner(sigma, 0.125, 0.1, 0.041666666666666664, 0.011904761904761904, 0.0026041666666666665,
        0.000462962962962963, 6.944444444444444e-05, 9.018759018759019e-06, 1.033399470899471e-06,
        1.0598968932302265e-07, 9.841899722852104e-09, 8.350702795147239e-10, 6.523986558708781e-11,
        4.723248187300475e-12, 3.1863182215915903e-13, 2.012411508373636e-14, 1.1948693330968464e-15,
        6.693945843679812e-17, 3.5498197655877784e-18, 1.787094618831376e-19, 8.563161715233676e-21);
    return r;
  } else {
    T r = horner(sigma, 7.169215998581078e-13);
    r = r * s + horner(sigma, -1.4911969277048643e-10, -1.3917837991912066e-10, -6.523986558708781e-11);
    r = r * s + horner(sigma, 2.296443268665491e-08, 2.1197937864604532e-08, 9.841899722852104e-09,
        3.0619243582206544e-09, 7.176385214579659e-10);
    r = r * s + horner(sigma, -2.48015873015873e-06, -2.2546897546897547e-06, -1.033399470899471e-06,
        -3.17969067969068e-07, -7.381424792139078e-08, -1.3778659611992945e-08, -2.1529155643738975e-09);
    r = r * s + horner(sigma, 0.00017361111111111112, 0.00015432098765432098, 6.944444444444444e-05,
        2.1043771043771045e-05, 4.822530864197531e-06, 8.903133903133903e-07, 1.3778659611992944e-07,
        1.8371546149323926e-08, 2.1529155643738975e-09);
    r = r * s + horner(sigma, -0.006944444444444444, -0.005952380952380952, -0.0026041666666666665,
        -0.0007716049382716049, -0.00017361111111111112, -3.1565656565656566e-05, -4.822530864197531e-06,
        -6.35938135938136e-07, -7.381424792139078e-08, -7.654810895551637e-09, -7.176385214579659e-10);
    r = r * s + horner(sigma, 0.125, 0.1, 0.041666666666666664, 0.011904761904761904, 0.0026041666666666665,
        0.000462962962962963, 6.944444444444444e-05, 9.018759018759019e-06, 1.033399470899471e-06,
        1.0598968932302265e-07, 9.841899722852104e-09, 8.350702795147239e-10, 6.523986558708781e-11);
    return r;
  }
}

}  // namespace torchlie
