#include "timestamps_file.h"

#include <charconv>
#include <fstream>
#include <sstream>

#include <fmt/format.h>

#include "facestream/core/error.h"

namespace facestream::timestamps_file {

std::string format_record(const FrameTimestamp& r) {
  return fmt::format("{},{},{},{}\n", r.frame_index, r.capture_time_ns, r.device_sequence, r.flags);
}

std::string format_end_marker(std::uint64_t frame_count) {
  return fmt::format("{}{}\n", kEndMarkerPrefix, frame_count);
}

namespace {

template <typename T>
bool parse_integer(std::string_view text, T& out) {
  if (text.empty()) return false;
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), out);
  return ec == std::errc{} && end == text.data() + text.size();
}

}  // namespace

Contents read(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) fail(ErrorCode::kIo, "'{}' is missing or unreadable (camera timestamps)", path.string());
  std::ostringstream buffer;
  buffer << in.rdbuf();
  if (in.bad()) fail(ErrorCode::kIo, "cannot read '{}'", path.string());
  const std::string text = buffer.str();
  const std::string file = path.string();

  Contents contents;
  std::size_t pos = 0;
  std::size_t line_number = 0;
  while (pos < text.size()) {
    const std::size_t newline = text.find('\n', pos);
    ++line_number;
    if (newline == std::string::npos) {
      // The writer only ever appends whole lines; a line without its '\n' is
      // the one a crash interrupted.
      contents.torn_last_line = true;
      break;
    }
    std::string_view line(text.data() + pos, newline - pos);
    pos = newline + 1;
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    if (line_number == 1) {
      if (line != kHeaderLine)
        fail(ErrorCode::kFormat, "{}:1: not a facestream timestamp file (expected the header '{}')", file, kHeaderLine);
      continue;
    }
    if (contents.end_marker_count)
      fail(ErrorCode::kFormat, "{}:{}: data after the end marker", file, line_number);
    if (line.starts_with(kEndMarkerPrefix)) {
      std::uint64_t count = 0;
      if (!parse_integer(line.substr(kEndMarkerPrefix.size()), count))
        fail(ErrorCode::kFormat, "{}:{}: malformed end marker '{}'", file, line_number, line);
      if (count != contents.records.size())
        fail(ErrorCode::kFormat, "{}:{}: end marker says {} frames, the file lists {}", file, line_number, count,
             contents.records.size());
      contents.end_marker_count = count;
      continue;
    }
    if (line.starts_with('#')) continue;  // comments are allowed (hand-edited files)
    std::string_view fields[4];
    std::size_t field = 0;
    std::size_t start = 0;
    for (std::size_t i = 0; i <= line.size(); ++i) {
      if (i == line.size() || line[i] == ',') {
        if (field < 4) fields[field] = line.substr(start, i - start);
        ++field;
        start = i + 1;
      }
    }
    FrameTimestamp r;
    if (field != 4 || !parse_integer(fields[0], r.frame_index) || !parse_integer(fields[1], r.capture_time_ns) ||
        !parse_integer(fields[2], r.device_sequence) || !parse_integer(fields[3], r.flags))
      fail(ErrorCode::kFormat, "{}:{}: expected four integers '{}', got '{}'", file, line_number, kHeaderLine, line);
    if (r.capture_time_ns < 0 || r.capture_time_ns > kMaxCaptureTimeNs)
      fail(ErrorCode::kFormat, "{}:{}: frame {}: capture_time_ns {} is outside [0, {}]", file, line_number,
           r.frame_index, r.capture_time_ns, kMaxCaptureTimeNs);
    const std::uint64_t expected_index = contents.records.size();
    if (r.frame_index != expected_index)
      fail(ErrorCode::kFormat, "{}:{}: frame index {} where {} was expected (indices must be 0, 1, 2, ...)", file,
           line_number, r.frame_index, expected_index);
    if (!contents.records.empty() && r.capture_time_ns <= contents.records.back().capture_time_ns)
      fail(ErrorCode::kFormat, "{}:{}: frame {}: timestamps out of order: capture_time_ns {} is not after {} (frame {})",
           file, line_number, r.frame_index, r.capture_time_ns, contents.records.back().capture_time_ns,
           r.frame_index - 1);
    if (r.flags & ~static_cast<std::uint32_t>(kKnownFrameFlags))
      fail(ErrorCode::kFormat, "{}:{}: frame {}: unknown flag bits 0x{:x}", file, line_number, r.frame_index,
           r.flags & ~static_cast<std::uint32_t>(kKnownFrameFlags));
    contents.records.push_back(r);
  }
  if (line_number == 0 || (line_number == 1 && contents.torn_last_line))
    fail(ErrorCode::kFormat, "{}: empty timestamp file (no header line)", file);
  return contents;
}

}  // namespace facestream::timestamps_file
