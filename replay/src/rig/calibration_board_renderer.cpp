// Calibration-board scenes of the virtual rig (calibration_board_renderer.h):
// the pose trajectory, the exact distorted-pinhole renderer and the recorder.
#include "facestream/replay/calibration_board_renderer.h"

#include <array>
#include <chrono>
#include <cmath>
#include <limits>
#include <optional>
#include <tuple>

#include <fmt/format.h>
#include <glm/geometric.hpp>
#include <glm/mat2x2.hpp>
#include <glm/matrix.hpp>
#include <opencv2/core/utility.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "facestream/core/error.h"
#include "facestream/replay/sequence_writer.h"
#include "rig_preview.h"

namespace facestream {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr std::int64_t kCaptureOriginNs = 1'000'000'000'000;  // the face rig's origin (1000 s), for alike sequences

double deg(double d) { return d * kPi / 180.0; }

void check(const ConfigNode& node, std::string_view key, double value, double low, double high) {
  if (!(value >= low && value <= high))
    node.fail(key, fmt::format("must be in [{}, {}], got {}", low, high, value));
}

glm::dmat3 rotation_x(double a) { return glm::dmat3(1, 0, 0, 0, std::cos(a), std::sin(a), 0, -std::sin(a), std::cos(a)); }
glm::dmat3 rotation_y(double a) { return glm::dmat3(std::cos(a), 0, -std::sin(a), 0, 1, 0, std::sin(a), 0, std::cos(a)); }
glm::dmat3 rotation_z(double a) { return glm::dmat3(std::cos(a), std::sin(a), 0, -std::sin(a), std::cos(a), 0, 0, 0, 1); }

// OpenCV's distortion of a normalised point, and its Jacobian d(xd, yd)/d(x, y).
glm::dvec2 distort(const std::array<double, 5>& k, glm::dvec2 p, glm::dmat2* jacobian) {
  const double k1 = k[0], k2 = k[1], p1 = k[2], p2 = k[3], k3 = k[4];
  const double x = p.x, y = p.y, r2 = x * x + y * y;
  const double radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3));
  if (jacobian) {
    const double g = k1 + r2 * (2 * k2 + 3 * k3 * r2);  // d radial / d r2
    // glm: [column][row]; column 0 = d/dx, column 1 = d/dy.
    (*jacobian)[0][0] = radial + 2 * g * x * x + 2 * p1 * y + 6 * p2 * x;
    (*jacobian)[0][1] = 2 * g * x * y + 2 * p1 * x + 2 * p2 * y;
    (*jacobian)[1][0] = 2 * g * x * y + 2 * p1 * x + 2 * p2 * y;
    (*jacobian)[1][1] = radial + 2 * g * y * y + 6 * p1 * y + 2 * p2 * x;
  }
  return {x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x), y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y};
}

// The undistorted normalised point whose distortion is `target`, by Newton's
// method (converges in a few steps for lens distortion; exact to ~1e-15,
// unlike cv::undistortPoints' fixed five iterations). nullopt where the
// model does not invert (beyond its fold-over radius).
std::optional<glm::dvec2> undistort(const std::array<double, 5>& k, glm::dvec2 target, glm::dmat2* jacobian) {
  glm::dvec2 p = target;
  for (int it = 0; it < 50; ++it) {
    glm::dmat2 J;
    const glm::dvec2 r = distort(k, p, &J) - target;
    if (glm::length(r) < 1e-15) break;
    if (std::abs(glm::determinant(J)) < 1e-12) return std::nullopt;
    p -= glm::inverse(J) * r;
  }
  glm::dmat2 J;
  if (glm::length(distort(k, p, &J) - target) > 1e-10 || glm::determinant(J) <= 0) return std::nullopt;
  if (jacobian) *jacobian = glm::inverse(J);
  return p;
}

}  // namespace

// ---------------------------------------------------------------- config

BoardSceneConfig BoardSceneConfig::from_config(const ConfigNode& node) {
  BoardSceneConfig c;
  c.board = CalibrationBoard::from_config(node);
  std::uint64_t views = c.views;
  node.read("views", views);
  check(node, "views", static_cast<double>(views), 1, 100000);
  c.views = static_cast<std::size_t>(views);
  for (const auto& [key, field, low, high] :
       {std::tuple{"margin_m", &c.margin_m, 0.0, 1.0}, {"distance_min_m", &c.distance_min_m, 0.05, 50.0},
        {"distance_max_m", &c.distance_max_m, 0.05, 50.0}, {"tilt_max_deg", &c.tilt_max_deg, 0.0, 80.0},
        {"roll_max_deg", &c.roll_max_deg, 0.0, 60.0}, {"coverage", &c.coverage, 0.0, 1.0},
        {"ink_level", &c.ink_level, 0.0, 255.0}, {"paper_level", &c.paper_level, 0.0, 255.0},
        {"background_level", &c.background_level, 0.0, 255.0}, {"blur_sigma_px", &c.blur_sigma_px, 0.0, 5.0},
        {"edge_margin_px", &c.edge_margin_px, 0.0, 1000.0}, {"max_view_angle_deg", &c.max_view_angle_deg, 1.0, 89.0}}) {
    node.read(key, *field);
    check(node, key, *field, low, high);
  }
  if (c.distance_max_m < c.distance_min_m)
    node.fail("distance_max_m", fmt::format("must be >= distance_min_m ({}), got {}", c.distance_min_m, c.distance_max_m));
  if (c.paper_level <= c.ink_level)
    node.fail("paper_level", fmt::format("must be > ink_level ({}), got {}", c.ink_level, c.paper_level));
  node.read("supersampling", c.supersampling);
  check(node, "supersampling", c.supersampling, 1, 16);
  node.read("max_pose_attempts", c.max_pose_attempts);
  check(node, "max_pose_attempts", c.max_pose_attempts, 1, 1e7);
  return c;
}

BoardRigConfig BoardRigConfig::load(const std::filesystem::path& file) {
  const ConfigNode root = ConfigNode::load_file(file);
  const ConfigNode rig = root.child("rig");
  for (const char* key : {"duration_s", "face", "motion", "expressions", "blink_interval_s", "lighting"})
    if (rig.has(key)) rig.fail(key, "not used by a board scene (it has no face; its length is board.views)");
  BoardRigConfig c;
  c.rig = RigConfig::from_config(rig);
  c.scene = BoardSceneConfig::from_config(root.child("board"));
  c.rig.duration_s = static_cast<double>(c.scene.views) / c.rig.fps;
  root.reject_unknown_keys();
  return c;
}

bool BoardRigConfig::describes_board(const std::filesystem::path& file) { return ConfigNode::load_file(file).has("board"); }

// ---------------------------------------------------------------- trajectory

std::vector<BoardPose> board_trajectory(const std::vector<PinholeCamera>& cameras, const BoardSceneConfig& scene,
                                        std::uint64_t seed) {
  if (cameras.empty()) precondition_failed("board_trajectory: no cameras");
  const double front = BoardPattern(scene.board, scene.margin_m).front_normal_z();
  // The rig's reference view: the camera centroid looking along the mean
  // optical axis, with the mean image "down" (rows of R are the camera axes
  // in world coordinates: x right, y down, z forward).
  glm::dvec3 centre(0.0), forward(0.0), down(0.0);
  for (const PinholeCamera& cam : cameras) {
    centre += cam.center();
    forward += glm::dvec3(cam.R[0][2], cam.R[1][2], cam.R[2][2]);
    down += glm::dvec3(cam.R[0][1], cam.R[1][1], cam.R[2][1]);
  }
  centre /= static_cast<double>(cameras.size());
  forward = glm::normalize(forward);
  down = glm::normalize(down - glm::dot(down, forward) * forward);
  const glm::dvec3 right = glm::cross(down, forward);
  const glm::dmat3 ref_to_world(right, down, forward);  // columns: the reference camera's axes in the world
  const double tan_x = 0.5 * cameras[0].width / cameras[0].fx, tan_y = 0.5 * cameras[0].height / cameras[0].fy;
  // Seen from the printed side: the board's x to the right and y down when
  // the print faces −z (camera looking along +z), or y up when it faces +z.
  const glm::dmat3 base = front < 0 ? glm::dmat3(1.0) : rotation_x(kPi);
  const cv::Point2d grid = scene.board.grid_size_m();
  const glm::dvec3 board_centre(0.5 * grid.x, 0.5 * grid.y, 0.0);
  const double paper = 0.5 * scene.margin_m;  // the corners checked: the grid plus half the white border
  const glm::dvec3 outline[4] = {{-paper, -paper, 0}, {grid.x + paper, -paper, 0}, {grid.x + paper, grid.y + paper, 0},
                                 {-paper, grid.y + paper, 0}};
  const double min_cos = std::cos(deg(scene.max_view_angle_deg));

  cv::RNG rng(seed * 0x9E3779B97F4A7C15ull + 0xB0A2Dull);
  std::vector<BoardPose> poses;
  for (std::size_t v = 0; v < scene.views; ++v) {
    bool placed = false;
    for (int attempt = 0; attempt < scene.max_pose_attempts && !placed; ++attempt) {
      const double distance = rng.uniform(scene.distance_min_m, scene.distance_max_m);
      const double ox = rng.uniform(-scene.coverage, scene.coverage), oy = rng.uniform(-scene.coverage, scene.coverage);
      const double tilt_x = deg(rng.uniform(-scene.tilt_max_deg, scene.tilt_max_deg));
      const double tilt_y = deg(rng.uniform(-scene.tilt_max_deg, scene.tilt_max_deg));
      const double roll = deg(rng.uniform(-scene.roll_max_deg, scene.roll_max_deg));
      BoardPose pose;
      pose.R = ref_to_world * rotation_z(roll) * rotation_y(tilt_y) * rotation_x(tilt_x) * base;
      const glm::dvec3 target = centre + distance * (forward + ox * tan_x * right + oy * tan_y * down);
      pose.t = target - pose.R * board_centre;
      const glm::dvec3 normal = pose.R * glm::dvec3(0, 0, front);  // the printed side's outward normal
      placed = true;
      for (const PinholeCamera& cam : cameras) {
        const glm::dvec3 to_camera = glm::normalize(cam.center() - target);
        if (glm::dot(to_camera, normal) < min_cos) {
          placed = false;
          break;
        }
        for (const glm::dvec3& corner : outline) {
          const glm::dvec3 world = pose.R * corner + pose.t;
          const auto px = cam.to_camera(world).z > 0.05 ? cam.project(world) : std::nullopt;
          const double m = scene.edge_margin_px;
          if (!px || px->x < m || px->y < m || px->x > cam.width - 1 - m || px->y > cam.height - 1 - m) {
            placed = false;
            break;
          }
        }
        if (!placed) break;
      }
      if (placed) poses.push_back(pose);
    }
    if (!placed)
      fail(ErrorCode::kConfig,
           "board: no pose for view {} shows the whole {} to all {} cameras after {} tries (distance {}..{} m, "
           "tilt ±{}°, coverage {}); use a smaller board or larger distances",
           v, scene.board.describe(), cameras.size(), scene.max_pose_attempts, scene.distance_min_m, scene.distance_max_m,
           scene.tilt_max_deg, scene.coverage);
  }
  return poses;
}

// ---------------------------------------------------------------- renderer

CalibrationBoardRenderer::CalibrationBoardRenderer(std::vector<PinholeCamera> cameras, const BoardSceneConfig& scene,
                                                   const RigConfig::Noise& noise)
    : cameras_(std::move(cameras)), scene_(scene), noise_(noise), pattern_(scene.board, scene.margin_m) {
  if (cameras_.empty()) precondition_failed("CalibrationBoardRenderer: no cameras");
  for (const PinholeCamera& cam : cameras_) {
    std::vector<float> rays(static_cast<std::size_t>(cam.width) * static_cast<std::size_t>(cam.height) * 6);
    cv::parallel_for_(cv::Range(0, cam.height), [&](const cv::Range& range) {
      for (int y = range.start; y < range.end; ++y)
        for (int x = 0; x < cam.width; ++x) {
          float* r = &rays[(static_cast<std::size_t>(y) * static_cast<std::size_t>(cam.width) + static_cast<std::size_t>(x)) * 6];
          glm::dmat2 J;  // d(undistorted)/d(distorted), normalised coordinates
          const auto p = undistort(cam.distortion, {(x - cam.cx) / cam.fx, (y - cam.cy) / cam.fy}, &J);
          if (!p) {  // beyond the lens model's range: the ray is marked invalid
            r[0] = r[1] = std::numeric_limits<float>::quiet_NaN();
            continue;
          }
          r[0] = static_cast<float>(p->x);
          r[1] = static_cast<float>(p->y);
          r[2] = static_cast<float>(J[0][0] / cam.fx);  // dx/du
          r[3] = static_cast<float>(J[1][0] / cam.fy);  // dx/dv
          r[4] = static_cast<float>(J[0][1] / cam.fx);  // dy/du
          r[5] = static_cast<float>(J[1][1] / cam.fy);  // dy/dv
        }
    });
    rays_.push_back(std::move(rays));
  }
}

cv::Mat CalibrationBoardRenderer::render(std::size_t camera, const BoardPose& pose, std::uint64_t noise_seed) const {
  if (camera >= cameras_.size()) precondition_failed("CalibrationBoardRenderer::render: camera {} >= {}", camera, cameras_.size());
  const PinholeCamera& cam = cameras_[camera];
  const std::vector<float>& rays = rays_[camera];
  // Board → camera: x_c = Rc·x_b + tc; a camera ray d (camera frame) is
  // Rcᵀ·d in board coordinates, from the camera centre o = −Rcᵀ·tc.
  const glm::dmat3 Rc = cam.R * pose.R;
  const glm::dvec3 tc = cam.R * pose.t + cam.t;
  const glm::dmat3 to_board = glm::transpose(Rc);
  const glm::dvec3 o = -(to_board * tc);
  const int S = scene_.supersampling;
  const double ink = scene_.ink_level, paper = scene_.paper_level, background = scene_.background_level;
  cv::Mat1f ideal(cam.height, cam.width);
  cv::parallel_for_(cv::Range(0, cam.height), [&](const cv::Range& range) {
    for (int y = range.start; y < range.end; ++y)
      for (int x = 0; x < cam.width; ++x) {
        const float* r = &rays[(static_cast<std::size_t>(y) * static_cast<std::size_t>(cam.width) + static_cast<std::size_t>(x)) * 6];
        if (std::isnan(r[0])) {
          ideal(y, x) = static_cast<float>(background);
          continue;
        }
        double sum = 0;
        for (int sy = 0; sy < S; ++sy)
          for (int sx = 0; sx < S; ++sx) {
            // Stratified sample offsets, symmetric about the pixel centre.
            const double du = (sx + 0.5) / S - 0.5, dv = (sy + 0.5) / S - 0.5;
            const glm::dvec3 d(r[0] + r[2] * du + r[3] * dv, r[1] + r[4] * du + r[5] * dv, 1.0);
            const glm::dvec3 db = to_board * d;
            double value = background;
            if (std::abs(db.z) > 1e-12) {
              const double s = -o.z / db.z;
              if (s > 0) {
                const float refl = pattern_.reflectance(o.x + s * db.x, o.y + s * db.y);
                if (refl >= 0) value = ink + (paper - ink) * refl;
              }
            }
            sum += value;
          }
        ideal(y, x) = static_cast<float>(sum / (S * S));
      }
  });
  if (scene_.blur_sigma_px > 0) cv::GaussianBlur(ideal, ideal, cv::Size(), scene_.blur_sigma_px, 0, cv::BORDER_REPLICATE);
  // Sensor: read noise plus shot noise (variance ∝ signal), as VirtualRig.
  cv::Mat noise(ideal.size(), CV_32FC3);
  cv::RNG rng(noise_seed * 0x9E3779B97F4A7C15ull + 1315423911ull * (camera + 1));
  rng.fill(noise, cv::RNG::NORMAL, 0.0, 1.0);
  const float read2 = static_cast<float>(noise_.read_sigma * noise_.read_sigma);
  const float gain = static_cast<float>(noise_.shot_gain);
  cv::Mat out(ideal.size(), CV_8UC3);
  for (int y = 0; y < out.rows; ++y)
    for (int x = 0; x < out.cols; ++x) {
      const float value = ideal(y, x);
      const float sigma = std::sqrt(read2 + gain * value);
      for (int ch = 0; ch < 3; ++ch)
        out.at<cv::Vec3b>(y, x)[ch] = cv::saturate_cast<std::uint8_t>(value + noise.at<cv::Vec3f>(y, x)[ch] * sigma);
    }
  return out;
}

std::vector<glm::dvec2> CalibrationBoardRenderer::project_corners(std::size_t camera, const BoardPose& pose) const {
  if (camera >= cameras_.size())
    precondition_failed("CalibrationBoardRenderer::project_corners: camera {} >= {}", camera, cameras_.size());
  std::vector<glm::dvec2> out;
  for (const cv::Point3f& c : scene_.board.corner_points()) {
    const glm::dvec3 world = pose.R * glm::dvec3(c.x, c.y, c.z) + pose.t;
    out.push_back(cameras_[camera].project(world).value_or(glm::dvec2(-1, -1)));
  }
  return out;
}

// ---------------------------------------------------------------- recorder

RigReport run_board_rig(const BoardRigConfig& config, const std::filesystem::path& out_dir, const std::string& source_label,
                        const ProgressFn& progress) {
  const auto start = std::chrono::steady_clock::now();
  const std::vector<PinholeCamera> cameras = rig_cameras(config.rig);
  const std::vector<BoardPose> poses = board_trajectory(cameras, config.scene, config.rig.seed);
  const CalibrationBoardRenderer renderer(cameras, config.scene, config.rig.noise);
  const std::vector<cv::Point3f> corners = config.scene.board.corner_points();

  SequenceDescription description;
  description.source = source_label;
  for (const PinholeCamera& cam : cameras) {
    SequenceCamera sc;
    sc.camera = cam;
    sc.pixel_format = PixelFormat::kBgr24;
    sc.fps = config.rig.fps;
    description.cameras.push_back(sc);
  }
  description.ground_truth = GroundTruthSchema{"board-corners", corners.size(), {}, "board->world"};
  SequenceWriter writer(out_dir, description);

  RigReport result;
  result.face_model = config.scene.board.describe();
  result.points = corners.size();
  result.cameras = cameras.size();
  for (std::size_t f = 0; f < poses.size(); ++f) {
    const auto time_ns = kCaptureOriginNs + static_cast<std::int64_t>(std::llround(static_cast<double>(f) * 1e9 / config.rig.fps));
    FrameGroundTruth truth;
    truth.frame_index = f;
    truth.head_R = poses[f].R;
    truth.head_t = poses[f].t;
    for (const cv::Point3f& c : corners) truth.landmarks_world.push_back(poses[f].R * glm::dvec3(c.x, c.y, c.z) + poses[f].t);
    std::vector<cv::Mat> images;
    for (std::size_t c = 0; c < cameras.size(); ++c) {
      images.push_back(renderer.render(c, poses[f], config.rig.seed * 1000003ull + f));
      writer.write_frame(c, images.back(), time_ns, f, kFrameSynthetic);
      std::vector<glm::dvec2> px = renderer.project_corners(c, poses[f]);
      std::vector<std::uint8_t> visible;
      for (const glm::dvec2& p : px)
        visible.push_back(p.x >= -0.5 && p.y >= -0.5 && p.x < cameras[c].width - 0.5 && p.y < cameras[c].height - 0.5);
      truth.landmarks_px.push_back(std::move(px));
      truth.landmarks_visible.push_back(std::move(visible));
    }
    writer.write_ground_truth(truth);
    if (f == 0) result.files.push_back(rig_detail::write_rig_preview(images, out_dir, 0).string());
    report(progress, static_cast<double>(f + 1) / static_cast<double>(poses.size()), "rendering board views");
  }
  writer.close();
  result.frames = poses.size();
  result.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return result;
}

}  // namespace facestream
