// The hard-light evaluation of issue 25 (see illumination_eval.h). Anchor:
// Kim et al., ETRI J. 2012, Table 1 (DoG_AAM 4.11 px against the original's
// 7.57 px on a database with strongly directional light).
#include "facestream/aam/illumination_eval.h"

#include <algorithm>
#include <cmath>
#include <set>

#include <nlohmann/json.hpp>

#include "facestream/aam/aam_training.h"
#include "facestream/core/clock.h"
#include "facestream/core/error.h"
#include "facestream/core/plot.h"

namespace facestream {

IlluminationEvalConfig IlluminationEvalConfig::from_config(const ConfigNode& e) {
  IlluminationEvalConfig c;
  e.read("variants", c.variants);
  e.read("close_nme", c.close_nme);
  e.read("tracked_shift_px", c.tracked_shift_px);
  e.read("heatmap_max_nme", c.heatmap_max_nme);
  e.read("init_hypotheses", c.init_hypotheses);
  if (c.init_hypotheses != 0 && c.init_hypotheses != 1 && c.init_hypotheses != 3 && c.init_hypotheses != 5)
    e.fail("init_hypotheses", fmt::format("must be 0 (aam.fit's), 1, 3 or 5, got {}", c.init_hypotheses));
  for (const auto& v : c.variants) {
    try {
      (void)parse_feature_variant(v);
    } catch (const Error& err) {
      e.fail("variants", err.message());
    }
  }
  if (!(c.close_nme > 0 && c.close_nme <= 1)) e.fail("close_nme", fmt::format("must be in (0, 1], got {}", c.close_nme));
  if (!(c.tracked_shift_px >= 0)) e.fail("tracked_shift_px", fmt::format("must be >= 0, got {}", c.tracked_shift_px));
  if (!(c.heatmap_max_nme > 0)) e.fail("heatmap_max_nme", fmt::format("must be > 0, got {}", c.heatmap_max_nme));
  return c;
}

Landmarks illumination_fit_points(const Landmarks& fit) {
  Landmarks out;
  out.x.assign(68, std::nanf(""));
  out.y.assign(68, std::nanf(""));
  if (fit.size() == 68) {
    for (const LandmarkCorrespondence& k : imm_to_ibug68()) {
      const auto i = static_cast<std::size_t>(k.ibug);
      out.x[i] = fit.x[i];
      out.y[i] = fit.y[i];
    }
    return out;
  }
  if (fit.size() != imm::kPointCount)
    precondition_failed("evaluate_illumination: a fit of {} points (the IMM-58 or iBUG-68 markup expected)", fit.size());
  for (const LandmarkCorrespondence& k : imm_to_ibug68()) {
    const cv::Point2d p = ibug_from_imm(k, [&](std::size_t i) { return cv::Point2d(fit.x[i], fit.y[i]); });
    out.x[static_cast<std::size_t>(k.ibug)] = static_cast<float>(p.x);
    out.y[static_cast<std::size_t>(k.ibug)] = static_cast<float>(p.y);
  }
  return out;
}

namespace {

double median(std::vector<double> v) {
  if (v.empty()) return std::nan("");
  std::sort(v.begin(), v.end());
  const std::size_t h = v.size() / 2;
  return v.size() % 2 ? v[h] : 0.5 * (v[h - 1] + v[h]);
}

double thread_cpu_ms() { return static_cast<double>(thread_cpu_now_ns()) * 1e-6; }

// Mean distance over the points both sets have (and `mask` allows), over `iod`.
float mean_distance(const Landmarks& a, const Landmarks& b, const std::vector<std::uint8_t>* mask, float iod) {
  double sum = 0;
  int n = 0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    if (!std::isfinite(a.x[i]) || !std::isfinite(b.x[i]) || (mask && !(*mask)[i])) continue;
    sum += std::hypot(a.x[i] - b.x[i], a.y[i] - b.y[i]);
    ++n;
  }
  return n ? static_cast<float>(sum / n) / iod : std::nanf("");
}

float outer_eye_distance(const Landmarks& ibug) { return std::hypot(ibug.x[36] - ibug.x[45], ibug.y[36] - ibug.y[45]); }

std::uint64_t pair_key(const IlluminationImage& i) {
  return (static_cast<std::uint64_t>(static_cast<std::uint32_t>(i.face)) << 32) | static_cast<std::uint32_t>(i.view);
}

IlluminationSummary summarise(const std::vector<const IlluminationImageResult*>& results, float close_nme) {
  IlluminationSummary s;
  s.images = static_cast<int>(results.size());
  std::vector<double> nme, to_frontal;
  int detected = 0, close = 0;
  for (const IlluminationImageResult* r : results) {
    detected += r->detected ? 1 : 0;
    if (!r->fitted) continue;
    nme.push_back(r->nme);
    to_frontal.push_back(r->nme_to_frontal_fit);
    close += r->nme_to_frontal_fit < close_nme ? 1 : 0;
  }
  s.median_nme = median(nme);
  s.median_nme_to_frontal_fit = median(to_frontal);
  s.fraction_close = to_frontal.empty() ? 0.0 : static_cast<double>(close) / static_cast<double>(to_frontal.size());
  s.detected_fraction = results.empty() ? 0.0 : static_cast<double>(detected) / static_cast<double>(results.size());
  return s;
}

}  // namespace

IlluminationReport evaluate_illumination(const std::vector<IlluminationImage>& images,
                                         const std::vector<IlluminationModel>& models, const IcAamFitter::Config& fit,
                                         FaceDetector& detector, const IlluminationEvalConfig& config,
                                         const ProgressFn& progress) {
  IlluminationReport out;
  out.config = config;
  // The reference image and start box of every (face, view).
  std::map<std::uint64_t, std::size_t> reference;
  for (std::size_t i = 0; i < images.size(); ++i) {
    if (images[i].truth.size() != 68 || images[i].visible.size() != 68)
      precondition_failed("evaluate_illumination: image {} has {} truth points, expected the 68 iBUG ones", i,
                          images[i].truth.size());
    if (images[i].reference && !reference.emplace(pair_key(images[i]), i).second)
      precondition_failed("evaluate_illumination: face {} view {} has two reference images", images[i].face, images[i].view);
  }
  for (const IlluminationImage& im : images)
    if (!im.reference && !reference.count(pair_key(im)))
      precondition_failed("evaluate_illumination: face {} view {} has no reference image", im.face, im.view);

  // Detection once per image: it does not depend on the variant.
  std::vector<bool> detected(images.size(), false);
  std::vector<std::optional<cv::Rect2f>> match(images.size());
  std::vector<double> detect_ms;
  for (std::size_t i = 0; i < images.size(); ++i) {
    Landmarks shape;
    for (std::size_t p = 0; p < 68; ++p)
      if (images[i].visible[p]) shape.x.push_back(images[i].truth.x[p]), shape.y.push_back(images[i].truth.y[p]);
    const double c0 = thread_cpu_ms();
    const std::vector<cv::Rect2f> boxes = detector.detect(images[i].gray);
    detect_ms.push_back(thread_cpu_ms() - c0);
    for (const cv::Rect2f& b : boxes)
      if (detection_matches_shape(b, shape)) {
        match[i] = b;
        break;
      }
    detected[i] = match[i].has_value();
    report(progress, 0.2 * static_cast<double>(i + 1) / static_cast<double>(images.size()), "detection");
  }
  out.detect_cpu_ms_median = median(detect_ms);
  if (!detect_ms.empty()) {
    std::vector<double> sorted = detect_ms;
    std::sort(sorted.begin(), sorted.end());
    out.detect_cpu_ms_p90 = sorted[static_cast<std::size_t>(0.9 * static_cast<double>(sorted.size() - 1))];
    out.detect_cpu_ms_max = sorted.back();
  }
  out.pairs = static_cast<int>(reference.size());
  for (const auto& [key, index] : reference) out.pairs_without_start_box += match[index] ? 0 : 1;

  IcAamFitter::Config fit_config = fit;
  if (config.init_hypotheses > 0) fit_config.init_hypotheses = config.init_hypotheses;
  for (std::size_t m = 0; m < models.size(); ++m) {
    const IcAamFitter fitter(models[m].model, fit_config);
    IlluminationVariantResult v;
    v.name = models[m].name;
    v.images.resize(images.size());
    std::map<std::uint64_t, Landmarks> reference_fit;
    std::map<std::uint64_t, double> reference_nme_of;
    std::vector<double> reference_nme, tracked_ms, fit_ms;
    for (const auto& [key, index] : reference) {
      reference_nme_of[key] = std::nan("");
      if (!match[index]) continue;
      const AamFitResult f = fitter.fit_from_box(images[index].gray, *match[index]);
      if (f.landmarks.empty()) continue;
      reference_fit[key] = illumination_fit_points(f.landmarks);
      reference_nme.push_back(mean_distance(reference_fit[key], images[index].truth, &images[index].visible,
                                            outer_eye_distance(images[index].truth)));
      reference_nme_of[key] = reference_nme.back();
    }
    for (std::size_t i = 0; i < images.size(); ++i) {
      const IlluminationImage& im = images[i];
      IlluminationImageResult& r = v.images[i];
      r.detected = detected[i];
      const auto key = pair_key(im);
      const auto ref = reference_fit.find(key);
      if (im.reference || ref == reference_fit.end()) continue;
      const double c0 = thread_cpu_ms();
      const AamFitResult f = fitter.fit_from_box(im.gray, *match[reference.at(key)]);
      fit_ms.push_back(thread_cpu_ms() - c0);
      if (f.landmarks.empty()) continue;
      const Landmarks ibug = illumination_fit_points(f.landmarks);
      const float iod = outer_eye_distance(im.truth);
      r.fitted = true;
      r.nme = mean_distance(ibug, im.truth, &im.visible, iod);
      r.nme_to_frontal_fit = mean_distance(ibug, ref->second, nullptr, iod);
      Landmarks moved = f.landmarks;
      for (auto& x : moved.x) x += config.tracked_shift_px;
      for (auto& y : moved.y) y += config.tracked_shift_px;
      const double c1 = thread_cpu_ms();
      (void)fitter.fit(im.gray, moved, 0);
      tracked_ms.push_back(thread_cpu_ms() - c1);
    }
    v.reference_median_nme = median(reference_nme);
    v.tracked_fit_cpu_ms_median = median(tracked_ms);
    v.fit_cpu_ms_median = median(fit_ms);
    std::vector<const IlluminationImageResult*> all;
    std::vector<std::pair<double, double>> cell_order;
    std::map<std::pair<double, double>, std::vector<const IlluminationImageResult*>> cells;
    for (std::size_t i = 0; i < images.size(); ++i) {
      if (images[i].reference) continue;
      all.push_back(&v.images[i]);
      const std::pair<double, double> cell{images[i].azimuth_deg, images[i].elevation_deg};
      if (!cells.count(cell)) cell_order.push_back(cell);
      cells[cell].push_back(&v.images[i]);
    }
    v.overall = summarise(all, config.close_nme);
    for (const auto& [key, index] : reference) {
      std::vector<const IlluminationImageResult*> of_pair;
      for (std::size_t i = 0; i < images.size(); ++i)
        if (!images[i].reference && pair_key(images[i]) == key) of_pair.push_back(&v.images[i]);
      v.pairs.push_back({images[index].face, images[index].view, reference_nme_of[key], summarise(of_pair, config.close_nme)});
    }
    for (const auto& cell : cell_order) {
      IlluminationSummary s = summarise(cells[cell], config.close_nme);
      s.azimuth_deg = cell.first;
      s.elevation_deg = cell.second;
      v.cells.push_back(s);
    }
    out.grid_images = static_cast<int>(all.size());
    out.variants.push_back(std::move(v));
    report(progress, 0.2 + 0.8 * static_cast<double>(m + 1) / static_cast<double>(models.size()), "fitting");
  }
  return out;
}

std::string illumination_report_json(const IlluminationReport& report, const std::string& extra) {
  const auto num = [](double x) { return std::isfinite(x) ? nlohmann::json(x) : nlohmann::json(nullptr); };
  nlohmann::json j = extra.empty() ? nlohmann::json::object() : nlohmann::json::parse(extra);
  j["grid_images"] = report.grid_images;
  j["face_view_pairs"] = report.pairs;
  j["pairs_without_start_box"] = report.pairs_without_start_box;
  j["detect_cpu_ms_median"] = num(report.detect_cpu_ms_median);
  j["detect_cpu_ms_p90"] = num(report.detect_cpu_ms_p90);
  j["detect_cpu_ms_max"] = num(report.detect_cpu_ms_max);
  j["close_nme"] = report.config.close_nme;
  j["init_hypotheses"] = report.config.init_hypotheses;
  j["definitions"] = {
      {"median_nme", "median over grid images of the mean error to the ground truth (mapped, visible iBUG points) / outer-eye-corner distance"},
      {"median_nme_to_frontal_fit", "the same against the fit of the same face and view under the frontal reference light"},
      {"fraction_below_0_05", "fraction of fitted grid images whose nme_to_frontal_fit < close_nme"},
      {"detected_fraction", "fraction of grid images where the detector frames the ground-truth shape"}};
  // Each row's ratio is to the intensity row trained the same way: "intensity"
  // for the IMM-trained rows, "intensity_rig68" for "<variant>_rig68".
  const auto intensity_of = [&](const std::string& name) -> const IlluminationVariantResult* {
    const std::string suffix = name.ends_with("_rig68") ? "_rig68" : "";
    for (const auto& v : report.variants)
      if (v.name == "intensity" + suffix) return &v;
    return nullptr;
  };
  for (const auto& v : report.variants) {
    const IlluminationVariantResult* intensity = intensity_of(v.name);
    nlohmann::json o;
    o["median_nme"] = num(v.overall.median_nme);
    o["median_nme_to_frontal_fit"] = num(v.overall.median_nme_to_frontal_fit);
    o["fraction_below_0_05"] = v.overall.fraction_close;
    o["detected_fraction"] = v.overall.detected_fraction;
    if (intensity) {
      o["nme_to_frontal_fit_vs_intensity"] = num(v.overall.median_nme_to_frontal_fit / intensity->overall.median_nme_to_frontal_fit);
      o["intensity_row"] = intensity->name;
    }
    o["reference_median_nme"] = num(v.reference_median_nme);
    o["fit_cpu_ms_median"] = num(v.fit_cpu_ms_median);
    o["tracked_fit_cpu_ms_median"] = num(v.tracked_fit_cpu_ms_median);
    nlohmann::json cells = nlohmann::json::array();
    for (const auto& c : v.cells)
      cells.push_back({{"azimuth_deg", c.azimuth_deg},
                       {"elevation_deg", c.elevation_deg},
                       {"images", c.images},
                       {"median_nme", num(c.median_nme)},
                       {"median_nme_to_frontal_fit", num(c.median_nme_to_frontal_fit)},
                       {"fraction_below_0_05", c.fraction_close},
                       {"detected_fraction", c.detected_fraction}});
    o["cells"] = cells;
    nlohmann::json pairs = nlohmann::json::array();
    for (const auto& p : v.pairs)
      pairs.push_back({{"face", p.face},
                       {"view", p.view},
                       {"reference_nme", num(p.reference_nme)},
                       {"median_nme", num(p.grid.median_nme)},
                       {"median_nme_to_frontal_fit", num(p.grid.median_nme_to_frontal_fit)},
                       {"fraction_below_0_05", p.grid.fraction_close}});
    o["pairs"] = pairs;
    j["variants"][v.name] = o;
  }
  return j.dump(2);
}

void write_illumination_heatmaps(const IlluminationReport& report, const std::filesystem::path& png) {
  if (report.variants.empty()) precondition_failed("write_illumination_heatmaps: no variants for '{}'", png.string());
  std::set<double> az, el;
  for (const auto& c : report.variants.front().cells) az.insert(c.azimuth_deg), el.insert(c.elevation_deg);
  const std::vector<double> x(az.begin(), az.end()), y(el.begin(), el.end());
  const auto grid = [&](const IlluminationVariantResult& v, auto value) {
    std::vector<double> g(x.size() * y.size(), std::nan(""));
    for (const auto& c : v.cells) {
      const auto ix = static_cast<std::size_t>(std::find(x.begin(), x.end(), c.azimuth_deg) - x.begin());
      const auto iy = static_cast<std::size_t>(std::find(y.begin(), y.end(), c.elevation_deg) - y.begin());
      g[iy * x.size() + ix] = value(c);
    }
    return g;
  };
  std::vector<HeatMapSpec> panels;
  for (const auto& v : report.variants) {
    HeatMapSpec h;
    h.title = fmt::format("{}: median NME to the frontal-light fit {:.3f}, {:.0f} % within {:.2f}", v.name,
                          v.overall.median_nme_to_frontal_fit, 100.0 * v.overall.fraction_close, report.config.close_nme);
    h.x_label = "light azimuth (deg)";
    h.y_label = "light elevation (deg)";
    h.value_label = "NME to frontal fit (unitless)";
    h.x = x;
    h.y = y;
    h.values = grid(v, [](const IlluminationSummary& c) { return c.median_nme_to_frontal_fit; });
    h.value_range = {0.0, report.config.heatmap_max_nme};
    panels.push_back(std::move(h));
  }
  HeatMapSpec d;
  d.title = fmt::format("detector: {:.0f} % of the images found", 100.0 * report.variants.front().overall.detected_fraction);
  d.x_label = "light azimuth (deg)";
  d.y_label = "light elevation (deg)";
  d.value_label = "detected fraction (0-1)";
  d.x = x;
  d.y = y;
  d.values = grid(report.variants.front(), [](const IlluminationSummary& c) { return c.detected_fraction; });
  d.value_range = {0.0, 1.0};
  d.value_format = "%.2f";
  panels.push_back(std::move(d));
  const int columns = 3;
  const int rows = (static_cast<int>(panels.size()) + columns - 1) / columns;
  write_heatmap_grid_png(panels, columns, 1500, 400 * rows, png);
}

}  // namespace facestream
