#include "facestream/track/landmark_fusion.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>

namespace facestream {
namespace {

glm::dmat3 to_glm(const cv::Matx33d& m) {
  glm::dmat3 r;  // glm is column-major: r[col][row]
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) r[j][i] = m(i, j);
  return r;
}

bool finite(glm::dvec2 p) { return std::isfinite(p.x) && std::isfinite(p.y); }

glm::dvec2 point(const Landmarks& l, int i) {
  return {l.x[static_cast<std::size_t>(i)], l.y[static_cast<std::size_t>(i)]};
}

}  // namespace

LandmarkFusionConfig LandmarkFusionConfig::from_config(const ConfigNode& node) {
  LandmarkFusionConfig c;
  node.read("min_pose_anchors", c.min_pose_anchors);
  node.read("max_reprojection_px", c.max_reprojection_px);
  node.read("max_pose_rms_m", c.max_pose_rms_m);
  node.read("max_triangulation_offset_m", c.max_triangulation_offset_m);
  node.reject_unknown_keys();
  if (c.min_pose_anchors < 4) node.fail("min_pose_anchors", "must be at least 4");
  if (!(c.max_reprojection_px > 0)) node.fail("max_reprojection_px", "must be > 0");
  if (!(c.max_pose_rms_m > 0)) node.fail("max_pose_rms_m", "must be > 0");
  if (!(c.max_triangulation_offset_m > 0)) node.fail("max_triangulation_offset_m", "must be > 0");
  return c;
}

RigidTransform fit_rigid_transform(std::span<const glm::dvec3> from, std::span<const glm::dvec3> to) {
  if (from.size() != to.size() || from.size() < 3)
    throw std::invalid_argument("fit_rigid_transform: need >= 3 pairs of equal count, got " +
                                std::to_string(from.size()) + " and " + std::to_string(to.size()));
  glm::dvec3 cf(0.0), ct(0.0);
  for (std::size_t i = 0; i < from.size(); ++i) {
    cf += from[i];
    ct += to[i];
  }
  cf /= static_cast<double>(from.size());
  ct /= static_cast<double>(to.size());
  cv::Matx33d H = cv::Matx33d::zeros();
  for (std::size_t i = 0; i < from.size(); ++i) {
    const glm::dvec3 a = from[i] - cf, b = to[i] - ct;
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) H(r, c) += a[r] * b[c];
  }
  cv::Mat w, u, vt;
  cv::SVD::compute(cv::Mat(H), w, u, vt);
  if (w.at<double>(1) <= 1e-12 * std::max(1.0, w.at<double>(0)))
    throw std::invalid_argument("fit_rigid_transform: the points are collinear");
  const cv::Matx33d U(u), Vt(vt);
  const cv::Matx33d V = Vt.t();
  const double d = cv::determinant(V * U.t()) < 0 ? -1.0 : 1.0;
  const cv::Matx33d D(1, 0, 0, 0, 1, 0, 0, 0, d);
  RigidTransform out;
  out.R = to_glm(V * D * U.t());
  out.t = ct - out.R * cf;
  return out;
}

std::optional<glm::dvec3> triangulate_dlt(std::span<const glm::dvec2> xn, std::span<const PinholeCamera* const> cameras) {
  if (xn.size() != cameras.size() || xn.size() < 2) return std::nullopt;
  cv::Mat A(static_cast<int>(2 * xn.size()), 4, CV_64F);
  for (std::size_t v = 0; v < xn.size(); ++v) {
    const PinholeCamera& c = *cameras[v];
    // P = [R | t]; rows x·P3 − P1 and y·P3 − P2.
    for (int col = 0; col < 4; ++col) {
      const double p1 = col < 3 ? c.R[col][0] : c.t.x;
      const double p2 = col < 3 ? c.R[col][1] : c.t.y;
      const double p3 = col < 3 ? c.R[col][2] : c.t.z;
      A.at<double>(static_cast<int>(2 * v), col) = xn[v].x * p3 - p1;
      A.at<double>(static_cast<int>(2 * v + 1), col) = xn[v].y * p3 - p2;
    }
  }
  cv::Mat w, u, vt;
  cv::SVD::compute(A, w, u, vt, cv::SVD::FULL_UV);
  const double h = vt.at<double>(3, 3);
  // The two smallest singular values must be distinct, else the rays are parallel.
  if (std::abs(h) < 1e-12 || w.at<double>(2) < 1e-9 * w.at<double>(0)) return std::nullopt;
  const glm::dvec3 X(vt.at<double>(3, 0) / h, vt.at<double>(3, 1) / h, vt.at<double>(3, 2) / h);
  for (const PinholeCamera* c : cameras)
    if (c->to_camera(X).z <= 0) return std::nullopt;
  return X;
}

glm::dvec2 undistort_normalized(const PinholeCamera& camera, glm::dvec2 px) {
  const cv::Matx33d K(camera.fx, 0, camera.cx, 0, camera.fy, camera.cy, 0, 0, 1);
  std::vector<cv::Point2d> in{{px.x, px.y}}, out;
  cv::undistortPoints(in, out, K, std::vector<double>(camera.distortion.begin(), camera.distortion.end()));
  return {out[0].x, out[0].y};
}

LandmarkFusion::LandmarkFusion(std::vector<PinholeCamera> cameras, std::vector<PoseAnchor> anchors,
                               LandmarkFusionConfig config)
    : cameras_(std::move(cameras)), anchors_(std::move(anchors)), config_(config) {
  if (cameras_.empty()) throw std::invalid_argument("LandmarkFusion: no cameras");
  int rigid = 0;
  std::vector<double> z_sum(imm::kPointCount, 0.0);
  std::vector<int> z_count(imm::kPointCount, 0);
  for (const PoseAnchor& a : anchors_) {
    if (a.imm.empty()) throw std::invalid_argument("LandmarkFusion: an anchor without IMM indices");
    for (int i : a.imm) {
      if (i < 0 || i >= static_cast<int>(imm::kPointCount))
        throw std::invalid_argument("LandmarkFusion: IMM index " + std::to_string(i) + " out of range [0, 58)");
      z_sum[static_cast<std::size_t>(i)] += a.model.z;
      ++z_count[static_cast<std::size_t>(i)];
    }
    rigid += a.rigid ? 1 : 0;
  }
  if (rigid < config_.min_pose_anchors)
    throw std::invalid_argument("LandmarkFusion: " + std::to_string(rigid) + " rigid anchors, need fusion.min_pose_anchors = " +
                                std::to_string(config_.min_pose_anchors));
  // Reference depth per landmark: its own anchors' mean, else the nearest
  // anchored landmark on the same contour, else the mean over all anchors.
  double all = 0;
  int all_n = 0;
  for (std::size_t i = 0; i < imm::kPointCount; ++i) {
    all += z_sum[i];
    all_n += z_count[i];
  }
  z_ref_.assign(imm::kPointCount, all / std::max(1, all_n));
  for (const imm::Range& path : imm::kPaths) {
    for (std::size_t i = path.begin; i < path.begin + path.count; ++i) {
      std::size_t best = imm::kPointCount;
      std::size_t best_d = std::numeric_limits<std::size_t>::max();
      for (std::size_t j = path.begin; j < path.begin + path.count; ++j) {
        const std::size_t d = i > j ? i - j : j - i;
        if (z_count[j] > 0 && d < best_d) {
          best = j;
          best_d = d;
        }
      }
      if (best < imm::kPointCount) z_ref_[i] = z_sum[best] / z_count[best];
    }
  }
}

std::optional<RigidTransform> LandmarkFusion::pose_from_view(std::size_t view, const Landmarks& points, double* rms_m) const {
  std::vector<cv::Point3d> object;
  std::vector<cv::Point2d> image;
  for (const PoseAnchor& a : anchors_) {
    if (!a.rigid) continue;
    glm::dvec2 mean(0.0);
    for (int i : a.imm) mean += point(points, i);
    mean /= static_cast<double>(a.imm.size());
    if (!finite(mean)) continue;
    object.emplace_back(a.model.x, a.model.y, a.model.z);
    image.emplace_back(mean.x, mean.y);
  }
  if (static_cast<int>(object.size()) < config_.min_pose_anchors) return std::nullopt;
  const PinholeCamera& cam = cameras_[view];
  const cv::Matx33d K(cam.fx, 0, cam.cx, 0, cam.fy, cam.cy, 0, 0, 1);
  const std::vector<double> dist(cam.distortion.begin(), cam.distortion.end());
  cv::Vec3d rvec, tvec;
  if (!cv::solvePnP(object, image, K, dist, rvec, tvec, false, cv::SOLVEPNP_EPNP)) return std::nullopt;
  cv::solvePnPRefineLM(object, image, K, dist, rvec, tvec);
  cv::Matx33d Rmc;
  cv::Rodrigues(rvec, Rmc);
  // model → camera, then camera → world.
  const glm::dmat3 R_mc = to_glm(Rmc);
  const glm::dvec3 t_mc(tvec[0], tvec[1], tvec[2]);
  RigidTransform m2w;
  const glm::dmat3 Rct = glm::transpose(cam.R);
  m2w.R = Rct * R_mc;
  m2w.t = Rct * (t_mc - cam.t);
  // Residual in metres: reprojection error scaled by depth / focal length.
  std::vector<cv::Point2d> reprojected;
  cv::projectPoints(object, rvec, tvec, K, dist, reprojected);
  double sum = 0;
  for (std::size_t i = 0; i < object.size(); ++i) {
    const double z = (R_mc * glm::dvec3(object[i].x, object[i].y, object[i].z) + t_mc).z;
    const double e = cv::norm(reprojected[i] - image[i]) * z / cam.fx;
    sum += e * e;
  }
  *rms_m = std::sqrt(sum / static_cast<double>(object.size()));
  if (tvec[2] <= 0) return std::nullopt;
  return m2w;
}

glm::dvec3 LandmarkFusion::ray_plane(std::size_t view, const RigidTransform& m2w, glm::dvec2 px, int landmark) const {
  const PinholeCamera& cam = cameras_[view];
  const glm::dvec2 xn = undistort_normalized(cam, px);
  // Ray in the world: from the camera centre along Rᵀ·(xn, 1); into the model frame.
  const glm::dvec3 o_w = cam.center();
  const glm::dvec3 d_w = glm::transpose(cam.R) * glm::dvec3(xn, 1.0);
  const glm::dmat3 Rt = glm::transpose(m2w.R);
  const glm::dvec3 o = Rt * (o_w - m2w.t);
  const glm::dvec3 d = Rt * d_w;
  const double z = z_ref_[static_cast<std::size_t>(landmark)];
  if (std::abs(d.z) < 1e-9) return o;  // ray parallel to the plane: no better estimate
  return o + d * ((z - o.z) / d.z);
}

RigidTransform LandmarkFusion::refine_pose(const RigidTransform& start, std::span<const ViewLandmarks> views,
                                          std::span<const std::size_t> tracked, double* rms_px) const {
  // Observations: every rigid anchor in every tracked view.
  struct Obs {
    std::size_t view;
    glm::dvec3 model;
    glm::dvec2 px;
  };
  std::vector<Obs> obs;
  for (std::size_t v : tracked)
    for (const PoseAnchor& a : anchors_) {
      if (!a.rigid) continue;
      glm::dvec2 mean(0.0);
      for (int i : a.imm) mean += point(views[v].points, i);
      mean /= static_cast<double>(a.imm.size());
      if (finite(mean)) obs.push_back({v, a.model, mean});
    }
  // Levenberg–Marquardt on (rotation vector increment, translation) of the
  // model → world motion; numeric Jacobian (a dozen anchors, two views: cheap).
  auto residuals = [&](const RigidTransform& T, std::vector<double>& r) {
    r.resize(2 * obs.size());
    for (std::size_t k = 0; k < obs.size(); ++k) {
      const auto p = cameras_[obs[k].view].project(T.R * obs[k].model + T.t);
      const glm::dvec2 d = p ? *p - obs[k].px : glm::dvec2(1e3);
      r[2 * k] = d.x;
      r[2 * k + 1] = d.y;
    }
  };
  auto apply = [](const RigidTransform& T, const cv::Vec6d& x) {
    cv::Matx33d dR;
    cv::Rodrigues(cv::Vec3d(x[0], x[1], x[2]), dR);
    RigidTransform out;
    out.R = to_glm(dR) * T.R;
    out.t = T.t + glm::dvec3(x[3], x[4], x[5]);
    return out;
  };
  auto cost = [](const std::vector<double>& r) {
    double c = 0;
    for (double v : r) c += v * v;
    return c;
  };
  RigidTransform T = start;
  std::vector<double> r, r2;
  residuals(T, r);
  double c = cost(r), lambda = 1e-3;
  for (int it = 0; it < 30 && !obs.empty(); ++it) {
    cv::Mat J(static_cast<int>(r.size()), 6, CV_64F);
    const double h[6] = {1e-6, 1e-6, 1e-6, 1e-7, 1e-7, 1e-7};
    for (int j = 0; j < 6; ++j) {
      cv::Vec6d dx = cv::Vec6d::all(0);
      dx[j] = h[j];
      residuals(apply(T, dx), r2);
      for (std::size_t i = 0; i < r.size(); ++i) J.at<double>(static_cast<int>(i), j) = (r2[i] - r[i]) / h[j];
    }
    const cv::Mat rv(static_cast<int>(r.size()), 1, CV_64F, r.data());
    cv::Mat A = J.t() * J, g = J.t() * rv;
    bool improved = false;
    for (int tries = 0; tries < 8 && !improved; ++tries) {
      cv::Mat Ad = A.clone();
      for (int j = 0; j < 6; ++j) Ad.at<double>(j, j) *= 1.0 + lambda;
      cv::Mat dx;
      if (!cv::solve(Ad, -g, dx, cv::DECOMP_CHOLESKY)) break;
      const RigidTransform Tn = apply(T, cv::Vec6d(dx.ptr<double>()));
      residuals(Tn, r2);
      const double cn = cost(r2);
      if (cn < c) {
        improved = true;
        const bool small = c - cn < 1e-10 * c;
        T = Tn;
        r.swap(r2);
        c = cn;
        lambda = std::max(1e-9, lambda * 0.3);
        if (small) it = 1000;
      } else {
        lambda *= 10;
      }
    }
    if (!improved) break;
  }
  *rms_px = obs.empty() ? 0.0 : std::sqrt(c / static_cast<double>(obs.size()));
  return T;
}

// PnP in each view, the best one refined over every view's anchors; nullopt
// if no view gives a pose or the refined one is too far off (pose_rms_m).
std::optional<RigidTransform> LandmarkFusion::estimate_pose(std::span<const ViewLandmarks> views,
                                                           std::span<const std::size_t> tracked,
                                                           FusedLandmarks& out) const {
  std::optional<RigidTransform> start;
  double best = std::numeric_limits<double>::infinity();
  for (std::size_t v : tracked) {
    double rms = 0;
    const auto T = pose_from_view(v, views[v].points, &rms);
    if (T && rms < best) {
      best = rms;
      start = T;
    }
  }
  if (!start) return std::nullopt;
  RigidTransform pose = *start;
  out.pose_rms_m = best;  // PnP's residual, already in metres at the head's depth
  if (tracked.size() > 1) {
    double rms_px = 0;
    pose = refine_pose(*start, views, tracked, &rms_px);
    out.pose_rms_m = rms_px * cameras_[tracked[0]].to_camera(pose.t).z / cameras_[tracked[0]].fx;
  }
  if (out.pose_rms_m > config_.max_pose_rms_m) return std::nullopt;
  return pose;
}

FusedLandmarks LandmarkFusion::fuse(std::span<const ViewLandmarks> views, const RigidTransform* known_pose) const {
  if (views.size() != cameras_.size())
    throw std::invalid_argument("LandmarkFusion::fuse: " + std::to_string(views.size()) + " views for " +
                                std::to_string(cameras_.size()) + " cameras");
  std::vector<std::size_t> tracked;
  for (std::size_t v = 0; v < views.size(); ++v) {
    if (!views[v].tracked) continue;
    if (views[v].points.size() != imm::kPointCount)
      throw std::invalid_argument("LandmarkFusion::fuse: view " + std::to_string(v) + " has " +
                                  std::to_string(views[v].points.size()) + " landmarks, expected 58");
    tracked.push_back(v);
  }
  FusedLandmarks out;
  out.views = static_cast<int>(tracked.size());
  if (tracked.empty()) return out;

  // 1. Pose, unless the caller knows it.
  const std::optional<RigidTransform> estimated = known_pose ? std::nullopt : estimate_pose(views, tracked, out);
  if (!known_pose && !estimated) return out;
  const RigidTransform pose = known_pose ? *known_pose : *estimated;
  out.source = tracked.size() > 1 ? FusedLandmarks::Source::kTriangulated : FusedLandmarks::Source::kMono;
  out.head_R = pose.R;
  out.head_t = pose.t;

  // 2. Landmarks: each view's ray cut at the landmark's model depth, averaged
  // over the views; where the views triangulate consistently (reprojection
  // and agreement with that estimate), the triangulated point instead.
  const glm::dmat3 Rt = glm::transpose(pose.R);
  out.model_points.resize(imm::kPointCount);
  out.world_points.resize(imm::kPointCount);
  std::vector<glm::dvec2> xn(tracked.size());
  std::vector<const PinholeCamera*> cams(tracked.size());
  for (std::size_t k = 0; k < tracked.size(); ++k) cams[k] = &cameras_[tracked[k]];
  double reproj_sum = 0;
  for (int i = 0; i < static_cast<int>(imm::kPointCount); ++i) {
    const std::size_t u = static_cast<std::size_t>(i);
    glm::dvec3 mean(0.0);
    for (std::size_t v : tracked) mean += ray_plane(v, pose, point(views[v].points, i), i);
    mean /= static_cast<double>(tracked.size());
    out.model_points[u] = mean;
    if (tracked.size() < 2) continue;
    bool ok = true;
    for (std::size_t k = 0; k < tracked.size(); ++k) {
      const glm::dvec2 px = point(views[tracked[k]].points, i);
      if (!finite(px)) ok = false;
      else xn[k] = undistort_normalized(cameras_[tracked[k]], px);
    }
    if (!ok) continue;
    const auto X = triangulate_dlt(xn, cams);
    if (!X) continue;
    double e2 = 0;
    for (std::size_t k = 0; k < tracked.size(); ++k) {
      const auto p = cameras_[tracked[k]].project(*X);
      if (!p) {
        e2 = std::numeric_limits<double>::infinity();
        break;
      }
      const glm::dvec2 d = *p - point(views[tracked[k]].points, i);
      e2 += glm::dot(d, d);
    }
    e2 /= static_cast<double>(tracked.size());
    const glm::dvec3 Xm = Rt * (*X - pose.t);
    if (std::sqrt(e2) > config_.max_reprojection_px || glm::length(Xm - mean) > config_.max_triangulation_offset_m) continue;
    out.model_points[u] = Xm;
    reproj_sum += e2;
    ++out.triangulated;
  }
  for (std::size_t u = 0; u < imm::kPointCount; ++u) out.world_points[u] = pose.R * out.model_points[u] + pose.t;
  if (out.triangulated > 0) out.reprojection_rms_px = std::sqrt(reproj_sum / static_cast<double>(out.triangulated));
  return out;
}

}  // namespace facestream
