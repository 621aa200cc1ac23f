// LSD radix sort of unsigned keys with a payload (private to
// facestream_resample): the engine's Morton order and the incremental
// sampler's rank order sort 10^4-10^6 integer keys, where comparison sorts
// spend most of their time on mispredicted branches.
#pragma once

#include <algorithm>
#include <bit>
#include <cstddef>
#include <cstdint>
#include <utility>
#include <vector>

namespace facestream::resample_detail {

/// Sorts `keys` ascending, stably, moving `values` (same length, at most
/// 2^32 - 1 entries) along; only the low `bits` bits of a key may be set.
/// All digit histograms come from one read of the keys; a digit with a
/// single value is skipped. Digits are 11 bits wide for large inputs and
/// narrower for small ones, so a histogram never outweighs its keys (the
/// spectral pass sorts every batch of a few hundred candidates, and clearing
/// and scanning 2 x 2048 counters was most of those sorts). KeyVec and
/// ValueVec are std::vector-like (resize, swap, []).
template <typename KeyVec, typename ValueVec>
void radix_sort_by_key(KeyVec& keys, ValueVec& values, std::uint32_t bits) {
  using Key = typename KeyVec::value_type;
  const std::size_t n = keys.size();
  // ~n / 2 buckets per digit, between 2^4 and 2^11.
  const std::uint32_t digit_bits = std::clamp<std::uint32_t>(static_cast<std::uint32_t>(std::bit_width(n)) - 1, 4u, 11u);
  const std::size_t buckets = std::size_t{1} << digit_bits;
  const Key mask = static_cast<Key>(buckets - 1);
  const std::uint32_t passes = (std::max(bits, 1u) + digit_bits - 1) / digit_bits;
  std::vector<std::uint32_t> histogram(passes * buckets, 0u);
  for (const Key k : keys)
    for (std::uint32_t p = 0; p < passes; ++p) ++histogram[p * buckets + ((k >> (p * digit_bits)) & mask)];
  KeyVec keys_tmp;
  ValueVec values_tmp;
  for (std::uint32_t p = 0; p < passes; ++p) {
    std::uint32_t* start = histogram.data() + p * buckets;
    if (std::count(start, start + buckets, static_cast<std::uint32_t>(n)) == 1) continue;  // one digit value: nothing moves
    keys_tmp.resize(n);
    values_tmp.resize(n);
    std::uint32_t offset = 0;
    for (std::size_t b = 0; b < buckets; ++b) offset += std::exchange(start[b], offset);
    const std::uint32_t shift = p * digit_bits;
    for (std::size_t i = 0; i < n; ++i) {
      const std::uint32_t to = start[(keys[i] >> shift) & mask]++;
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
