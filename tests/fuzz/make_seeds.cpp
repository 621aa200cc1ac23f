// Writes the seed corpora of fuzz_sequence and fuzz_aam_model from the
// project's own writers, small enough to fuzz fast (a few KB each):
//
//   ninja -C build fuzz_make_seeds && build/tests/fuzz/fuzz_make_seeds tests/fuzz/corpus
//
// fuzz_sequence: tiny synthetic recordings (tests/replay/sequence_fixtures.h)
// packed as sequence_container.h describes. fuzz_aam_model: models trained
// on a handful of synthetic 7-point "faces" with one or two tiny levels.
// Not built by default; the seeds it wrote are committed.
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <random>
#include <string>
#include <vector>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "facestream/aam/aam_training.h"
#include "facestream/replay/sequence_reader.h"
#include "sequence_container.h"
#include "sequence_fixtures.h"

namespace fs = std::filesystem;
using namespace facestream;

namespace {

std::string read_all(const fs::path& f) {
  std::ifstream in(f, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), {}};
}

void write_all(const fs::path& f, const std::string& bytes) {
  std::ofstream out(f, std::ios::binary);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  std::printf("%s: %zu bytes\n", f.c_str(), bytes.size());
}

fs::path fresh_dir(const fs::path& root, const std::string& name) {
  const fs::path d = root / name;
  fs::remove_all(d);
  return d;
}

FrameGroundTruth truth_for(const SequenceDescription& d, std::uint64_t frame) {
  FrameGroundTruth t;
  t.frame_index = frame;
  t.head_t = {0.01 * static_cast<double>(frame), 0.0, 0.5};
  t.expression_weights.assign(d.ground_truth->expressions.size(), 0.25f);
  for (std::size_t i = 0; i < d.ground_truth->landmark_count; ++i)
    t.landmarks_world.push_back({0.01 * static_cast<double>(i), -0.02, 0.03});
  for (const SequenceCamera& cam : d.cameras) {
    std::vector<glm::dvec2> px;
    std::vector<std::uint8_t> visible;
    for (std::size_t i = 0; i < d.ground_truth->landmark_count; ++i) {
      px.push_back({1.5 + static_cast<double>(i), 2.25});
      visible.push_back(i % 2 == 0 ? 1 : 0);
    }
    (void)cam;
    t.landmarks_px.push_back(std::move(px));
    t.landmarks_visible.push_back(std::move(visible));
  }
  return t;
}

// The container of one recorded sequence directory (camera 0's files).
std::string pack(const fs::path& dir) {
  const SequenceDescription d = load_sequence_description(dir);  // with the file names filled in
  return fuzz::join_sequence_parts({read_all(dir / kSequenceFileName), read_all(dir / d.cameras[0].timestamps_file),
                                    read_all(dir / kGroundTruthFileName), read_all(dir / d.cameras[0].video_file)});
}

void sequence_seeds(const fs::path& out, const fs::path& tmp) {
  fs::create_directories(out);
  SequenceWriter::Config config;
  config.ffv1_slices = 1;  // the fewest bytes per frame

  // 1. bgr24, 3 frames, closed cleanly, with ground truth.
  SequenceDescription d;
  d.source = "tests/fuzz/make_seeds";
  d.cameras.push_back(test::synthetic_camera("cam0", 16, 8, PixelFormat::kBgr24, 30.0, 0.0));
  d.ground_truth = GroundTruthSchema{"multipie68", 3, {"jawOpen", "browDown_L"}, "head->world"};
  fs::path dir = fresh_dir(tmp, "bgr24");
  std::string header_only_video;
  {
    SequenceWriter w(dir, d, config);
    w.flush();
    header_only_video = read_all(dir / "cam0.mkv");  // what a crash before the first frame leaves
    for (std::uint64_t i = 0; i < 3; ++i) {
      w.write_frame(0, test::synthetic_frame(0, i, 16, 8, CV_8UC3), test::synthetic_capture_ns(0, i, 30.0), 100 + i,
                    kFrameSynthetic);
      w.write_ground_truth(truth_for(d, i));
    }
    w.close();
  }
  write_all(out / "bgr24_truth.seq", pack(dir));
  // 4. the same with a video that ends before its first cluster, so the
  // reader serves no frames but still parses the ground truth.
  {
    std::vector<std::string> parts{read_all(dir / kSequenceFileName), read_all(dir / "cam0.timestamps.csv"),
                                   read_all(dir / kGroundTruthFileName), header_only_video};
    write_all(out / "header_only_video_truth.seq", fuzz::join_sequence_parts(parts));
  }

  // 5. two cameras sharing camera 0's files (the video/timestamps keys).
  SequenceDescription two = d;
  two.ground_truth.reset();
  two.cameras.push_back(two.cameras[0]);
  two.cameras[1].camera.id = "cam1";
  for (SequenceCamera& cam : two.cameras) {
    cam.video_file = "cam0.mkv";
    cam.timestamps_file = "cam0.timestamps.csv";
  }
  {
    std::vector<std::string> parts{sequence_to_yaml(two), read_all(dir / "cam0.timestamps.csv"), "",
                                   read_all(dir / "cam0.mkv")};
    write_all(out / "two_cameras_shared.seq", fuzz::join_sequence_parts(parts));
  }

  // 2. gray8, 2 frames, the writer "died": no end marker, a torn CSV line.
  SequenceDescription g;
  g.source = "tests/fuzz/make_seeds";
  g.cameras.push_back(test::synthetic_camera("g", 8, 8, PixelFormat::kGray8, 25.0, 10.0));
  dir = fresh_dir(tmp, "gray8");
  test::write_synthetic_sequence(dir, g, 2, config);
  {
    std::string csv = read_all(dir / "g.timestamps.csv");
    csv.erase(csv.find("# end"));
    csv += "2,1000080000000,10";
    std::vector<std::string> parts{read_all(dir / kSequenceFileName), csv, "", read_all(dir / "g.mkv")};
    write_all(out / "gray8_torn.seq", fuzz::join_sequence_parts(parts));
  }

  // 3. mjpeg, 2 JPEG frames stored untouched.
  SequenceDescription m;
  m.source = "tests/fuzz/make_seeds";
  m.cameras.push_back(test::synthetic_camera("mj", 16, 16, PixelFormat::kMjpeg, 30.0, -10.0));
  dir = fresh_dir(tmp, "mjpeg");
  {
    SequenceWriter w(dir, m, config);
    for (std::uint64_t i = 0; i < 2; ++i) {
      std::vector<std::uint8_t> jpeg;
      cv::imencode(".jpg", test::synthetic_frame(0, i, 16, 16, CV_8UC3), jpeg, {cv::IMWRITE_JPEG_QUALITY, 50});
      w.write_compressed_frame(0, jpeg, test::synthetic_capture_ns(0, i, 30.0), i, 0);
    }
    w.close();
  }
  write_all(out / "mjpeg.seq", pack(dir));
}

// A 7-point face (four corners, two eyes, a mouth) under a random
// similarity and two deformations, drawn into a 64×64 image so the
// appearance follows the shape.
AamTrainingSample synthetic_face(std::mt19937& rng) {
  std::normal_distribution<float> n(0.0f, 1.0f);
  const float open = 0.15f * n(rng), wide = 0.1f * n(rng);
  std::vector<float> xy{-1 - wide, -1, 1 + wide, -1, 1, 1, -1, 1, -0.4f, -0.3f, 0.4f, -0.3f, 0, 0.5f + open};
  const float s = 14 + n(rng), a = 0.1f * n(rng);
  Similarity t{s * std::cos(a), s * std::sin(a), 32 + 2 * n(rng), 32 + 2 * n(rng)};
  t.apply(xy);
  cv::Mat image(64, 64, CV_8UC1);
  for (int y = 0; y < 64; ++y)
    for (int x = 0; x < 64; ++x) image.at<std::uint8_t>(y, x) = static_cast<std::uint8_t>(60 + x + y / 2);
  for (std::size_t i = 4; i < 7; ++i)
    cv::circle(image, {static_cast<int>(xy[2 * i]), static_cast<int>(xy[2 * i + 1])}, 3, 20 + 60 * (i - 4), -1);
  Landmarks l = Landmarks::from_interleaved(xy);
  float x0 = 1e9f, y0 = 1e9f, x1 = -1e9f, y1 = -1e9f;
  for (std::size_t i = 0; i < l.size(); ++i) {
    x0 = std::min(x0, l.x[i]), x1 = std::max(x1, l.x[i]);
    y0 = std::min(y0, l.y[i]), y1 = std::max(y1, l.y[i]);
  }
  return {image, l, cv::Rect2f(x0, y0, x1 - x0, y1 - y0)};
}

void aam_seeds(const fs::path& out) {
  fs::create_directories(out);
  std::mt19937 rng(11);
  std::vector<AamTrainingSample> samples;
  for (int i = 0; i < 8; ++i) samples.push_back(synthetic_face(rng));
  AamTrainingConfig c;
  c.mean_shape_width_px = 16;
  c.frame_margin_px = 1;
  c.appearance_max_components = 3;
  c.shape.max_components = 2;
  c.levels = 1;
  c.variant = FeatureVariant::kIntensity;
  const fs::path a = out / "intensity_1level.fsaam";
  train_aam(samples, c).save(a);
  std::printf("%s: %ju bytes\n", a.c_str(), static_cast<std::uintmax_t>(fs::file_size(a)));
  c.levels = 2;
  c.variant = FeatureVariant::kIgo;
  const fs::path b = out / "igo_2levels.fsaam";
  train_aam(samples, c).save(b);
  std::printf("%s: %ju bytes\n", b.c_str(), static_cast<std::uintmax_t>(fs::file_size(b)));
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: fuzz_make_seeds CORPUS_ROOT (tests/fuzz/corpus)\n");
    return 2;
  }
  const fs::path root = argv[1];
  const fs::path tmp = fs::temp_directory_path() / "facestream_fuzz_make_seeds";
  fs::remove_all(tmp);
  fs::create_directories(tmp);
  sequence_seeds(root / "fuzz_sequence", tmp);
  aam_seeds(root / "fuzz_aam_model");
  fs::remove_all(tmp);
  return 0;
}
