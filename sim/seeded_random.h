// Portable seeded draws for the virtual prints: the same (seed, specimen) gives the same print on every
// platform, which std:: distributions do not promise (they differ between standard libraries).
#pragma once

#include <cstdint>

namespace metabench::sim {

// SplitMix64: a well-mixed sequence from one 64-bit state; advances `state`.
inline std::uint64_t splitMix64(std::uint64_t& state) {
  std::uint64_t z = (state += 0x9e3779b97f4a7c15ULL);
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}

// Uniform in (0, 1): 53 random bits, never 0 (so its logarithm is finite).
inline double unitOpen(std::uint64_t& state) {
  return (static_cast<double>(splitMix64(state) >> 11) + 0.5) * 0x1.0p-53;
}

}  // namespace metabench::sim
