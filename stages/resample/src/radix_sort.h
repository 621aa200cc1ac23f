// LSD radix sort of unsigned keys with a payload (private to
// facestream_resample): the engine's Morton order and the incremental
// sampler's rank order sort 10^4-10^6 integer keys, where comparison sorts
// spend most of their time on mispredicted branches.
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <utility>
#include <vector>

namespace facestream::resample_detail {

/// Sorts `keys` ascending, stably, moving `values` (same length) along; only
/// the low `bits` bits of a key may be set. 11-bit digits, all digit
/// histograms from one read of the keys; a digit with a single value is
/// skipped. KeyVec and ValueVec are std::vector-like (resize, swap, []).
template <typename KeyVec, typename ValueVec>
void radix_sort_by_key(KeyVec& keys, ValueVec& values, std::uint32_t bits) {
  using Key = typename KeyVec::value_type;
  constexpr std::uint32_t kDigitBits = 11;
  constexpr std::size_t kBuckets = std::size_t{1} << kDigitBits;
  const std::size_t n = keys.size();
  const std::uint32_t passes = (std::max(bits, 1u) + kDigitBits - 1) / kDigitBits;
  std::vector<std::size_t> histogram(passes * kBuckets, 0);
  for (const Key k : keys)
    for (std::uint32_t p = 0; p < passes; ++p) ++histogram[p * kBuckets + ((k >> (p * kDigitBits)) & (kBuckets - 1))];
  KeyVec keys_tmp;
  ValueVec values_tmp;
  for (std::uint32_t p = 0; p < passes; ++p) {
    std::size_t* start = histogram.data() + p * kBuckets;
    if (std::count(start, start + kBuckets, n) == 1) continue;  // one digit value: the pass would not move anything
    keys_tmp.resize(n);
    values_tmp.resize(n);
    std::size_t offset = 0;
    for (std::size_t b = 0; b < kBuckets; ++b) offset += std::exchange(start[b], offset);
    const std::uint32_t shift = p * kDigitBits;
    for (std::size_t i = 0; i < n; ++i) {
      const std::size_t to = start[(keys[i] >> shift) & (kBuckets - 1)]++;
      keys_tmp[to] = keys[i];
      values_tmp[to] = values[i];
    }
    keys.swap(keys_tmp);
    values.swap(values_tmp);
  }
}

/// A payload that is not there, for sorting keys alone.
struct NoPayload {
  using value_type = std::uint32_t;
  void resize(std::size_t) {}
  void swap(NoPayload&) {}
  std::uint32_t& operator[](std::size_t) { return sink; }
  std::uint32_t sink = 0;
};

/// radix_sort_by_key without a payload.
template <typename KeyVec>
void radix_sort(KeyVec& keys, std::uint32_t bits) {
  NoPayload none;
  radix_sort_by_key(keys, none, bits);
}

}  // namespace facestream::resample_detail
