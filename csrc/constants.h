// Generated from torchlie/_common.py (THRESHOLDS, _TAYLOR) by
//   python -c "import torchlie._cpp as c; c.write_constants()"
// Do not edit: tests/test_cpp.py checks that this file is current.
#pragma once

#include <c10/macros/Macros.h>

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

// The groups with C++ kernels, from torchlie/_group.py (each Group's name, dof, n and the number of
// entries of an element its maps read): X(grp, Grp, DOF, N, READ, ...) for each, the rest passed on
#define TORCHLIE_GROUPS(X, ...) \
  X(so2, SO2, 1, 2, 4, __VA_ARGS__) \
  X(so3, SO3, 3, 3, 9, __VA_ARGS__) \
  X(se2, SE2, 3, 3, 6, __VA_ARGS__) \
  X(se3, SE3, 6, 4, 12, __VA_ARGS__)

// The schemas of every group's ops (torchlie/_cpp.py SCHEMAS)
#define TORCHLIE_SCHEMA_exp "(Tensor x) -> Tensor"
#define TORCHLIE_SCHEMA_log "(Tensor X) -> Tensor"
#define TORCHLIE_SCHEMA_exp_backward "(Tensor grad, Tensor x) -> Tensor"
#define TORCHLIE_SCHEMA_log_backward "(Tensor grad, Tensor X, Tensor xi) -> Tensor"
#define TORCHLIE_SCHEMA_exp_backward_vjp "(Tensor grad_out, Tensor grad, Tensor x) -> (Tensor, Tensor)"
#define TORCHLIE_SCHEMA_log_backward_vjp "(Tensor grad_out, Tensor grad, Tensor X, Tensor xi) -> (Tensor, Tensor, Tensor)"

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

}  // namespace torchlie
