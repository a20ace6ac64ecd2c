// Generated from torchlie/_common.py (THRESHOLDS, _TAYLOR) by
//   python -c "import torchlie._cpp as c; c.write_constants()"
// Do not edit: tests/test_cpp.py checks that this file is current.
#pragma once

#include <c10/macros/Macros.h>

namespace torchlie {

template <typename T>
struct Threshold;

// torch.float32: Taylor branch below s = θ² = small, 7 terms; SO(3) log near π below cos θ = pi_cos
template <>
struct Threshold<float> {
  static constexpr double small = 1.0;
  static constexpr double pi_cos = -0.5;
};
C10_HOST_DEVICE inline float series_A(float s) {
  float r = static_cast<float>(1.6059043836821613e-10);
  r = r * s + static_cast<float>(-2.505210838544172e-08);
  r = r * s + static_cast<float>(2.7557319223985893e-06);
  r = r * s + static_cast<float>(-0.0001984126984126984);
  r = r * s + static_cast<float>(0.008333333333333333);
  r = r * s + static_cast<float>(-0.16666666666666666);
  r = r * s + static_cast<float>(1.0);
  return r;
}
C10_HOST_DEVICE inline float series_B(float s) {
  float r = static_cast<float>(1.1470745597729725e-11);
  r = r * s + static_cast<float>(-2.08767569878681e-09);
  r = r * s + static_cast<float>(2.755731922398589e-07);
  r = r * s + static_cast<float>(-2.48015873015873e-05);
  r = r * s + static_cast<float>(0.001388888888888889);
  r = r * s + static_cast<float>(-0.041666666666666664);
  r = r * s + static_cast<float>(0.5);
  return r;
}
C10_HOST_DEVICE inline float series_C(float s) {
  float r = static_cast<float>(7.647163731819816e-13);
  r = r * s + static_cast<float>(-1.6059043836821613e-10);
  r = r * s + static_cast<float>(2.505210838544172e-08);
  r = r * s + static_cast<float>(-2.7557319223985893e-06);
  r = r * s + static_cast<float>(0.0001984126984126984);
  r = r * s + static_cast<float>(-0.008333333333333333);
  r = r * s + static_cast<float>(0.16666666666666666);
  return r;
}
C10_HOST_DEVICE inline float series_D(float s) {
  float r = static_cast<float>(1.3382536530684679e-11);
  r = r * s + static_cast<float>(5.284190138687493e-10);
  r = r * s + static_cast<float>(2.08767569878681e-08);
  r = r * s + static_cast<float>(8.267195767195768e-07);
  r = r * s + static_cast<float>(3.306878306878307e-05);
  r = r * s + static_cast<float>(0.001388888888888889);
  r = r * s + static_cast<float>(0.08333333333333333);
  return r;
}
C10_HOST_DEVICE inline float series_E(float s) {
  float r = static_cast<float>(4.779477332387385e-14);
  r = r * s + static_cast<float>(-1.1470745597729725e-11);
  r = r * s + static_cast<float>(2.08767569878681e-09);
  r = r * s + static_cast<float>(-2.755731922398589e-07);
  r = r * s + static_cast<float>(2.48015873015873e-05);
  r = r * s + static_cast<float>(-0.001388888888888889);
  r = r * s + static_cast<float>(0.041666666666666664);
  return r;
}
C10_HOST_DEVICE inline float series_F(float s) {
  float r = static_cast<float>(1.9680200780418645e-14);
  r = r * s + static_cast<float>(-4.58829823909189e-12);
  r = r * s + static_cast<float>(8.029521918410807e-10);
  r = r * s + static_cast<float>(-1.0020843354176688e-07);
  r = r * s + static_cast<float>(8.267195767195768e-06);
  r = r * s + static_cast<float>(-0.0003968253968253968);
  r = r * s + static_cast<float>(0.008333333333333333);
  return r;
}

// torch.float64: Taylor branch below s = θ² = small, 11 terms; SO(3) log near π below cos θ = pi_cos
template <>
struct Threshold<double> {
  static constexpr double small = 1.0;
  static constexpr double pi_cos = -0.5;
};
C10_HOST_DEVICE inline double series_A(double s) {
  double r = static_cast<double>(1.9572941063391263e-20);
  r = r * s + static_cast<double>(-8.22063524662433e-18);
  r = r * s + static_cast<double>(2.8114572543455206e-15);
  r = r * s + static_cast<double>(-7.647163731819816e-13);
  r = r * s + static_cast<double>(1.6059043836821613e-10);
  r = r * s + static_cast<double>(-2.505210838544172e-08);
  r = r * s + static_cast<double>(2.7557319223985893e-06);
  r = r * s + static_cast<double>(-0.0001984126984126984);
  r = r * s + static_cast<double>(0.008333333333333333);
  r = r * s + static_cast<double>(-0.16666666666666666);
  r = r * s + static_cast<double>(1.0);
  return r;
}
C10_HOST_DEVICE inline double series_B(double s) {
  double r = static_cast<double>(8.896791392450574e-22);
  r = r * s + static_cast<double>(-4.110317623312165e-19);
  r = r * s + static_cast<double>(1.5619206968586225e-16);
  r = r * s + static_cast<double>(-4.779477332387385e-14);
  r = r * s + static_cast<double>(1.1470745597729725e-11);
  r = r * s + static_cast<double>(-2.08767569878681e-09);
  r = r * s + static_cast<double>(2.755731922398589e-07);
  r = r * s + static_cast<double>(-2.48015873015873e-05);
  r = r * s + static_cast<double>(0.001388888888888889);
  r = r * s + static_cast<double>(-0.041666666666666664);
  r = r * s + static_cast<double>(0.5);
  return r;
}
C10_HOST_DEVICE inline double series_C(double s) {
  double r = static_cast<double>(3.868170170630684e-23);
  r = r * s + static_cast<double>(-1.9572941063391263e-20);
  r = r * s + static_cast<double>(8.22063524662433e-18);
  r = r * s + static_cast<double>(-2.8114572543455206e-15);
  r = r * s + static_cast<double>(7.647163731819816e-13);
  r = r * s + static_cast<double>(-1.6059043836821613e-10);
  r = r * s + static_cast<double>(2.505210838544172e-08);
  r = r * s + static_cast<double>(-2.7557319223985893e-06);
  r = r * s + static_cast<double>(0.0001984126984126984);
  r = r * s + static_cast<double>(-0.008333333333333333);
  r = r * s + static_cast<double>(0.16666666666666666);
  return r;
}
C10_HOST_DEVICE inline double series_D(double s) {
  double r = static_cast<double>(5.5090028283602295e-18);
  r = r * s + static_cast<double>(2.174868698558062e-16);
  r = r * s + static_cast<double>(8.586062056277845e-15);
  r = r * s + static_cast<double>(3.3896802963225827e-13);
  r = r * s + static_cast<double>(1.3382536530684679e-11);
  r = r * s + static_cast<double>(5.284190138687493e-10);
  r = r * s + static_cast<double>(2.08767569878681e-08);
  r = r * s + static_cast<double>(8.267195767195768e-07);
  r = r * s + static_cast<double>(3.306878306878307e-05);
  r = r * s + static_cast<double>(0.001388888888888889);
  r = r * s + static_cast<double>(0.08333333333333333);
  return r;
}
C10_HOST_DEVICE inline double series_E(double s) {
  double r = static_cast<double>(1.6117375710961184e-24);
  r = r * s + static_cast<double>(-8.896791392450574e-22);
  r = r * s + static_cast<double>(4.110317623312165e-19);
  r = r * s + static_cast<double>(-1.5619206968586225e-16);
  r = r * s + static_cast<double>(4.779477332387385e-14);
  r = r * s + static_cast<double>(-1.1470745597729725e-11);
  r = r * s + static_cast<double>(2.08767569878681e-09);
  r = r * s + static_cast<double>(-2.755731922398589e-07);
  r = r * s + static_cast<double>(2.48015873015873e-05);
  r = r * s + static_cast<double>(-0.001388888888888889);
  r = r * s + static_cast<double>(0.041666666666666664);
  return r;
}
C10_HOST_DEVICE inline double series_F(double s) {
  double r = static_cast<double>(7.091645312822921e-25);
  r = r * s + static_cast<double>(-3.868170170630684e-22);
  r = r * s + static_cast<double>(1.7615646957052136e-19);
  r = r * s + static_cast<double>(-6.576508197299464e-17);
  r = r * s + static_cast<double>(1.9680200780418645e-14);
  r = r * s + static_cast<double>(-4.58829823909189e-12);
  r = r * s + static_cast<double>(8.029521918410807e-10);
  r = r * s + static_cast<double>(-1.0020843354176688e-07);
  r = r * s + static_cast<double>(8.267195767195768e-06);
  r = r * s + static_cast<double>(-0.0003968253968253968);
  r = r * s + static_cast<double>(0.008333333333333333);
  return r;
}

}  // namespace torchlie
