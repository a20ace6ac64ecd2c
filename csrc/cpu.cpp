// The CPU kernels of every group's ops (exp, log, their backward and forward-mode derivatives) and of the
// losses' reductions; the element ops' are in cpu_element.cpp (csrc/cpu.h has the loops both use).
#include <torch/library.h>

#include <cstring>
#include <limits>
#include <type_traits>
#include <utility>

#include "cpu.h"
#include "simd.h"

namespace torchlie {

namespace {

// The chordal loss ‖R1 − R2‖²_F summed over the batch is a sum over entries, and its gradient 2ḡ(R1 − R2) is
// entry-wise: over the flat entries, with no transposes between the (N, 3, 3) layout and the SIMD packs of the
// element kernel (which bound it: 513 µs at 10⁵ on 2 threads, torch.add of the same tensors 136 µs).
// The entries go in blocks of kBlockElements elements; each block's squares are summed in double in kLanes
// independent partial sums (vectorisable), the blocks' sums in order with Neumaier's compensation: the same result
// for every thread count. The gradient entries are g2·(R1 − R2) and −g2·(R1 − R2), g2 = 2·(1/N or 1) as
// unit_cotangent has it, the products the element kernels compute. The non-finite rule: a block with a non-finite
// entry (its Σ (x − x) is NaN) has each element's gradients marked as the element kernels mark them, and the loss is
// NaN (as the sum of marked per-element values is).
constexpr int64_t kBlockElements = 64;
constexpr int kLanes = 8;

template <typename T>
struct ChordalBlock {
  double sum;
  T marker;
};

// No fused multiply-adds in the sums: each caller's loop is compiled on its own (with and without the gradients), and
// a contraction in one and not the other would give the three ops different rounding
#if defined(__GNUC__) && !defined(__clang__)
#define TORCHLIE_NO_CONTRACT __attribute__((optimize("fp-contract=off")))
#else
#define TORCHLIE_NO_CONTRACT  // Clang contracts within one expression only
#endif

template <typename T>
TORCHLIE_NO_CONTRACT ChordalBlock<T> chordal_block(const T* a, const T* b, T* g1, T* g2, T scale,
                                                   int64_t entries) {
  double acc[kLanes] = {0, 0, 0, 0, 0, 0, 0, 0};
  T marks[kLanes] = {0, 0, 0, 0, 0, 0, 0, 0};
  int64_t i = 0;
  for (; i + kLanes <= entries; i += kLanes) {
    for (int j = 0; j < kLanes; ++j) {
      const T x = a[i + j], y = b[i + j], d = x - y;
      if (g1) g1[i + j] = scale * d;
      if (g2) g2[i + j] = -(scale * d);
      acc[j] += static_cast<double>(d * d);
      marks[j] += (x - x) + (y - y);
    }
  }
  for (int j = 0; i < entries; ++i, ++j) {
    const T x = a[i], y = b[i], d = x - y;
    if (g1) g1[i] = scale * d;
    if (g2) g2[i] = -(scale * d);
    acc[j] += static_cast<double>(d * d);
    marks[j] += (x - x) + (y - y);
  }
  double s = 0;
  T m = 0;
  for (int j = 0; j < kLanes; ++j) {
    s += acc[j];
    m += marks[j];
  }
  return {s, m};
}

#ifdef TORCHLIE_HAVE_SIMD
// The same for float32, 8 entries at a time with GCC/Clang vector extensions (the scalar loop above does not
// vectorise: 680 against 390 µs of the element kernel at 10⁵), the squares widened to double
typedef float chordal_f8 __attribute__((vector_size(32)));
typedef double chordal_d4 __attribute__((vector_size(32)));

template <>
TORCHLIE_NO_CONTRACT ChordalBlock<float> chordal_block<float>(const float* a, const float* b, float* g1,
                                                               float* g2, float scale, int64_t entries) {
  chordal_d4 acc0 = {0, 0, 0, 0}, acc1 = {0, 0, 0, 0};
  chordal_f8 marks = {0, 0, 0, 0, 0, 0, 0, 0};
  const chordal_f8 sc = chordal_f8{} + scale;
  int64_t i = 0;
  for (; i + 8 <= entries; i += 8) {
    chordal_f8 x, y;
    std::memcpy(&x, a + i, sizeof x);
    std::memcpy(&y, b + i, sizeof y);
    const chordal_f8 d = x - y;
    if (g1) {
      const chordal_f8 g = sc * d;
      std::memcpy(g1 + i, &g, sizeof g);
    }
    if (g2) {
      const chordal_f8 g = -(sc * d);
      std::memcpy(g2 + i, &g, sizeof g);
    }
    const chordal_f8 q = d * d;
    acc0 += __builtin_convertvector(__builtin_shufflevector(q, q, 0, 1, 2, 3), chordal_d4);
    acc1 += __builtin_convertvector(__builtin_shufflevector(q, q, 4, 5, 6, 7), chordal_d4);
    marks += (x - x) + (y - y);
  }
  double s = 0;
  float m = 0;
  for (int j = 0; j < 4; ++j) s += acc0[j] + acc1[j];
  for (int j = 0; j < 8; ++j) m += marks[j];
  for (; i < entries; ++i) {
    const float x = a[i], y = b[i], d = x - y;
    if (g1) g1[i] = scale * d;
    if (g2) g2[i] = -(scale * d);
    s += static_cast<double>(d * d);
    m += (x - x) + (y - y);
  }
  return {s, m};
}

// float64, 4 entries at a time
typedef double chordal_d4u __attribute__((vector_size(32)));

template <>
TORCHLIE_NO_CONTRACT ChordalBlock<double> chordal_block<double>(const double* a, const double* b, double* g1,
                                                                 double* g2, double scale, int64_t entries) {
  chordal_d4u acc0 = {0, 0, 0, 0}, acc1 = {0, 0, 0, 0}, marks = {0, 0, 0, 0};
  const chordal_d4u sc = chordal_d4u{} + scale;
  int64_t i = 0;
  for (; i + 8 <= entries; i += 8) {
    for (int h = 0; h < 2; ++h) {
      chordal_d4u x, y;
      std::memcpy(&x, a + i + 4 * h, sizeof x);
      std::memcpy(&y, b + i + 4 * h, sizeof y);
      const chordal_d4u d = x - y;
      if (g1) {
        const chordal_d4u g = sc * d;
        std::memcpy(g1 + i + 4 * h, &g, sizeof g);
      }
      if (g2) {
        const chordal_d4u g = -(sc * d);
        std::memcpy(g2 + i + 4 * h, &g, sizeof g);
      }
      (h ? acc1 : acc0) += d * d;
      marks += (x - x) + (y - y);
    }
  }
  double s = 0, m = 0;
  for (int j = 0; j < 4; ++j) {
    s += acc0[j] + acc1[j];
    m += marks[j];
  }
  for (; i < entries; ++i) {
    const double x = a[i], y = b[i], d = x - y;
    if (g1) g1[i] = scale * d;
    if (g2) g2[i] = -(scale * d);
    s += d * d;
    m += (x - x) + (y - y);
  }
  return {s, m};
}
#endif

template <typename T>
void chordal_flat(const T* a, const T* b, T* g1, T* g2, T scale, int64_t N, bool mean, T* value) {
  const int64_t blocks = (N + kBlockElements - 1) / kBlockElements;
  c10::SmallVector<ChordalBlock<T>, 64> parts(blocks);
  at::parallel_for(0, blocks, 16, [&](int64_t begin, int64_t end) {  // 1024 elements per thread or more
    for (int64_t k = begin; k < end; ++k) {
      const int64_t first = k * kBlockElements * 9, entries = std::min(kBlockElements, N - k * kBlockElements) * 9;
      parts[k] = chordal_block(a + first, b + first, g1 ? g1 + first : nullptr, g2 ? g2 + first : nullptr, scale,
                               entries);
    }
  });
  CompensatedSum sum;  // the blocks' sums, in order
  bool finite = true;
  for (int64_t k = 0; k < blocks; ++k) {
    sum.add(parts[k].sum);
    if (!(parts[k].marker == T(0))) {  // a non-finite entry in this block: mark its elements' gradients
      finite = false;
      for (int64_t e = k * kBlockElements; e < std::min(N, (k + 1) * kBlockElements); ++e) {
        const T p = nonfinite<9>(a + 9 * e) + nonfinite<9>(b + 9 * e);
        if (g1) mark<9>(g1 + 9 * e, p);
        if (g2) mark<9>(g2 + 9 * e, p);
      }
    }
  }
  double r = finite ? sum.value() : std::numeric_limits<double>::quiet_NaN();
  if (mean) r /= static_cast<double>(N);
  *value = static_cast<T>(r);
}

#if TORCHLIE_HAVE_SIMD
// Lane l of pack j of a block of L elements' K entries belongs to element (j·L + l)/K: its multiplier from the
// block's L multipliers g
template <int K, int J, typename V, int... l>
inline V spread(V g, std::integer_sequence<int, l...>) {
  return __builtin_shufflevector(g, g, ((J * static_cast<int>(sizeof...(l)) + l) / K)...);
}

// the K packs of L elements' K entries at out, each times its element's multiplier in g
template <int K, typename T, typename V, int... j>
inline void scale_block(T* out, V g, std::integer_sequence<int, j...>) {
  constexpr int L = sizeof(V) / sizeof(T);
  const auto one = [&](auto pack) {
    constexpr int J = decltype(pack)::value;
    V x;
    std::memcpy(&x, out + J * L, sizeof x);
    x *= spread<K, J>(g, std::make_integer_sequence<int, L>{});
    std::memcpy(out + J * L, &x, sizeof x);
  };
  (one(std::integral_constant<int, j>{}), ...);
}
#endif

// out (N, K) scaled in place, row i by by[i]: L rows at a time as K packs times their rows' multipliers spread
// across the lanes (no gathers), the rest row by row
template <int K, typename T>
void scale_rows(T* out, const T* by, int64_t N) {
  at::parallel_for(0, N, 4096, [&](int64_t begin, int64_t end) {
    int64_t i = begin;
#if TORCHLIE_HAVE_SIMD
    using V = typename std::conditional_t<std::is_same_v<T, float>, FloatPack, DoublePack>::v;
    constexpr int L = sizeof(V) / sizeof(T);
    for (; i + L <= end; i += L) {
      V g;
      std::memcpy(&g, by + i, sizeof g);
      scale_block<K>(out + i * K, g, std::make_integer_sequence<int, K>{});
    }
#endif
    for (; i < end; ++i)
      for (int k = 0; k < K; ++k) out[i * K + k] *= by[i];
  });
}

}  // namespace

bool scale_per_element(at::Tensor& grad, const at::Tensor& g) {
  const auto dtype = grad.scalar_type();
  if (!(grad.is_cpu() && g.is_cpu() && (dtype == at::kFloat || dtype == at::kDouble) && g.scalar_type() == dtype &&
        grad.is_contiguous() && grad.numel() == 9 * g.numel()))
    return false;
  const at::Tensor by = g.contiguous();
  AT_DISPATCH_FLOATING_TYPES(dtype, "scale_per_element", [&] {
    scale_rows<9>(grad.data_ptr<scalar_t>(), by.const_data_ptr<scalar_t>(), by.numel());
  });
  return true;
}

bool flat_loss(const char* name, const at::Tensor& X, const at::Tensor& Y, bool mean, int grads,
               std::array<at::Tensor, 3>& out) {
  if (std::strcmp(name, "so3_chordal") != 0) return false;
  const auto dtype = X.scalar_type();
  if (!(X.is_cpu() && Y.is_cpu() && (dtype == at::kFloat || dtype == at::kDouble) && Y.scalar_type() == dtype &&
        X.dim() >= 2 && X.size(-1) == 3 && X.size(-2) == 3 && X.sizes() == Y.sizes() && X.is_contiguous() &&
        Y.is_contiguous() && X.numel() > 0))
    return false;
  const int64_t N = X.numel() / 9;
  out[0] = new_tensor({}, X, dtype);
  for (int k = 0; k < grads; ++k) out[1 + k] = new_tensor(X.sizes(), X, dtype);
  AT_DISPATCH_FLOATING_TYPES(dtype, "so3_chordal_flat", [&] {
    // g2 = 2·g with g the unit cotangent's value
    const auto unit = static_cast<scalar_t>(unit_cotangent_value(N, dtype, mean));
    chordal_flat<scalar_t>(X.const_data_ptr<scalar_t>(), Y.const_data_ptr<scalar_t>(),
                           grads >= 1 ? out[1].data_ptr<scalar_t>() : nullptr,
                           grads >= 2 ? out[2].data_ptr<scalar_t>() : nullptr, scalar_t(2) * unit, N, mean,
                           out[0].data_ptr<scalar_t>());
  });
  return true;
}

TORCH_LIBRARY_IMPL(torchlie, CPU, m) {
  TORCHLIE_GROUPS(TORCHLIE_IMPL_GROUP, m, cpu::cpu_kernel)
  TORCHLIE_LOSS_OPS(TORCHLIE_IMPL_LOSS, m, cpu::cpu_kernel)
}

}  // namespace torchlie
