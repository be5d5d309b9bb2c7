#pragma once
/// @file
/// A small, fully specified random source, so that the same seed gives the same
/// numbers with any standard library (std::normal_distribution is not portable).

#include <array>
#include <cmath>
#include <cstdint>
#include <optional>
#include <string_view>

namespace gpmpc {

/// SplitMix64 step: also a good 64-bit mixing function.
constexpr std::uint64_t splitmix64(std::uint64_t& state) noexcept {
  std::uint64_t z = (state += 0x9E3779B97F4A7C15ULL);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  return z ^ (z >> 31);
}

/// FNV-1a hash of a name, used to derive distinct per-component seeds from one run seed.
constexpr std::uint64_t fnv1a(std::string_view text) noexcept {
  std::uint64_t h = 0xCBF29CE484222325ULL;
  for (char c : text) {
    h ^= static_cast<unsigned char>(c);
    h *= 0x100000001B3ULL;
  }
  return h;
}

/// The seed a component named `instance` gets from the run seed: distinct streams for
/// distinct names, in [0, 2^31).
constexpr std::int32_t derive_seed(std::uint64_t run_seed, std::string_view instance) noexcept {
  std::uint64_t state = run_seed ^ fnv1a(instance);
  return static_cast<std::int32_t>(splitmix64(state) & 0x7FFFFFFFULL);
}

/// xoshiro256** generator with Box–Muller normal deviates.
class Random {
 public:
  /// The generator's whole state, for saving and restoring it field by field.
  struct State {
    std::array<std::uint64_t, 4> words{};
    double spare = 0;
    bool has_spare = false;
  };
  [[nodiscard]] State state() const noexcept { return {{s_[0], s_[1], s_[2], s_[3]}, spare_, has_spare_}; }
  /// Nullopt for the all-zero words, from which xoshiro256** gives only zeros.
  static std::optional<Random> from_state(const State& state) noexcept {
    if (state.words == std::array<std::uint64_t, 4>{}) return std::nullopt;
    Random r(0);
    for (int i = 0; i < 4; ++i) r.s_[i] = state.words[static_cast<std::size_t>(i)];
    r.spare_ = state.spare;
    r.has_spare_ = state.has_spare;
    return r;
  }

  explicit Random(std::uint64_t seed) noexcept {
    for (auto& s : s_) s = splitmix64(seed);
  }
  std::uint64_t next() noexcept {
    const std::uint64_t result = rotl(s_[1] * 5, 7) * 9;
    const std::uint64_t t = s_[1] << 17;
    s_[2] ^= s_[0];
    s_[3] ^= s_[1];
    s_[1] ^= s_[2];
    s_[0] ^= s_[3];
    s_[2] ^= t;
    s_[3] = rotl(s_[3], 45);
    return result;
  }
  /// Uniform in (0, 1]: 53 random bits, never 0 so that log() is finite.
  double uniform() noexcept {
    return static_cast<double>((next() >> 11) + 1) * 0x1.0p-53;
  }
  /// Standard normal deviate (Box–Muller; the second value of each pair is kept).
  double normal() noexcept {
    if (has_spare_) {
      has_spare_ = false;
      return spare_;
    }
    const double r = std::sqrt(-2.0 * std::log(uniform()));
    const double angle = 6.283185307179586 * uniform();
    spare_ = r * std::sin(angle);
    has_spare_ = true;
    return r * std::cos(angle);
  }

 private:
  static constexpr std::uint64_t rotl(std::uint64_t x, int k) noexcept {
    return (x << k) | (x >> (64 - k));
  }
  std::uint64_t s_[4]{};
  double spare_ = 0;
  bool has_spare_ = false;
};

}  // namespace gpmpc
