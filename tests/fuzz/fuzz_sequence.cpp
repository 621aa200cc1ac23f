// Fuzz target: the recorded-sequence reader (replay/FORMAT.md): sequence.yaml,
// a camera's timestamp file, ground_truth.jsonl and its Matroska video. The
// input is split into those files (sequence_container.h), written into one
// per-process directory that every run overwrites, and opened with
// SequenceReader; if it opens, a few frames of every camera are decoded.
// Any input must give a reader or a facestream::Error (std::invalid_argument
// for a violated precondition), never a crash, UB, a hang or another
// exception type.
#include <unistd.h>

#include <cstdint>
#include <filesystem>
#include <fstream>
#include <stdexcept>
#include <string>
#include <string_view>
#include <system_error>
#include <vector>

#include <opencv2/core/mat.hpp>

#include "facestream/core/config.h"
#include "facestream/core/error.h"
#include "facestream/replay/sequence.h"
#include "facestream/replay/sequence_reader.h"
#include "sequence_container.h"

namespace {

namespace fs = std::filesystem;

// Decoding is skipped for frames above this many pixels: a mutated size that
// the video header repeats would otherwise spend the run in the decoder
// (libavcodec is not what this target fuzzes) and the RSS limit.
constexpr long long kMaxDecodedPixels = 1 << 20;
constexpr int kFramesPerCamera = 3;

// The per-process directory every run rewrites, removed at exit.
struct WorkDir {
  fs::path path = fs::temp_directory_path() / ("facestream_fuzz_sequence." + std::to_string(::getpid()));
  WorkDir() { fs::create_directories(path); }
  ~WorkDir() {
    std::error_code ec;
    fs::remove_all(path, ec);
  }
};

const fs::path& work_dir() {
  static const WorkDir dir;
  return dir.path;
}

void write_file(const fs::path& path, std::string_view bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

void exercise(const fs::path& dir) {
  facestream::SequenceReader::Config config;
  config.decoder_threads = 1;  // deterministic and cheap; slice threading is libavcodec's business
  const facestream::SequenceReader reader(dir, config);
  (void)reader.ground_truth_for(0);
  for (std::size_t c = 0; c < reader.camera_count(); ++c) {
    const auto& timestamps = reader.timestamps(c);
    if (timestamps.size() != reader.frame_count(c)) __builtin_trap();  // the reader's own invariant
    (void)facestream::summarize_timestamps(timestamps);
    const facestream::PinholeCamera& cam = reader.description().cameras[c].camera;
    if (static_cast<long long>(cam.width) * cam.height > kMaxDecodedPixels) continue;
    facestream::CameraFrameReader frames = reader.open_camera(c);
    cv::Mat image;
    for (int i = 0; i < kFramesPerCamera && frames.read(image); ++i)
      if (image.cols != cam.width || image.rows != cam.height) __builtin_trap();
    frames.rewind();
    std::vector<std::uint8_t> stored;
    (void)frames.read_stored(stored);
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view input(reinterpret_cast<const char*>(data), size);
  const std::vector<std::string_view> parts = facestream::fuzz::split_sequence_parts(input);
  const fs::path& dir = work_dir();
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(dir, ec)) fs::remove(entry.path(), ec);  // the last run's files

  // Camera 0's file names come from the description itself; a description
  // that does not parse fails the same way inside the reader, so stop here.
  facestream::SequenceDescription description;
  try {
    description = facestream::parse_sequence_yaml(facestream::ConfigNode::parse(parts[0], "sequence.yaml"));
  } catch (const facestream::Error&) {
    return 0;
  } catch (const std::invalid_argument&) {
    return 0;
  }
  const facestream::SequenceCamera& cam0 = description.cameras.at(0);
  if (parts.size() > 1) write_file(dir / cam0.timestamps_file, parts[1]);
  if (parts.size() > 2) write_file(dir / facestream::kGroundTruthFileName, parts[2]);
  if (parts.size() > 3) write_file(dir / cam0.video_file, parts[3]);
  // Last, so that sequence.yaml is what was parsed above even where a file
  // name of the description is "sequence.yaml".
  write_file(dir / facestream::kSequenceFileName, parts[0]);

  try {
    exercise(dir);
  } catch (const facestream::Error&) {
  } catch (const std::invalid_argument&) {
  }
  return 0;
}
