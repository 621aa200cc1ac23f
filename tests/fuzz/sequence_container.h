// The fuzz_sequence input container, shared by the fuzz target and the seed
// generator (make_seeds.cpp): the files of a recorded sequence joined by a
// delimiter line, in this order:
//   0  sequence.yaml
//   1  the timestamp file of camera 0      (absent: the file is missing)
//   2  ground_truth.jsonl                  (absent: the file is missing)
//   3  the video of camera 0, to the end   (absent: the file is missing)
// A delimiter is used rather than length prefixes so that a mutation inside
// one part leaves the others where they are. The last part takes the rest of
// the input, delimiters included (Matroska bytes are arbitrary).
#pragma once

#include <string>
#include <string_view>
#include <vector>

namespace facestream::fuzz {

inline constexpr std::string_view kPartDelimiter = "\n--8<-- fuzz part --8<--\n";
inline constexpr std::size_t kSequenceParts = 4;

inline std::vector<std::string_view> split_sequence_parts(std::string_view input) {
  std::vector<std::string_view> parts;
  while (parts.size() + 1 < kSequenceParts) {
    const std::size_t at = input.find(kPartDelimiter);
    if (at == std::string_view::npos) break;
    parts.push_back(input.substr(0, at));
    input.remove_prefix(at + kPartDelimiter.size());
  }
  parts.push_back(input);
  return parts;
}

inline std::string join_sequence_parts(const std::vector<std::string>& parts) {
  std::string out;
  for (std::size_t i = 0; i < parts.size(); ++i) {
    if (i > 0) out += kPartDelimiter;
    out += parts[i];
  }
  return out;
}

}  // namespace facestream::fuzz
