// The hard-light evaluation (issue 25): how far each AAM feature variant's
// fit moves when a face that does not move is lit from another direction.
//
// Input: stills of a few faces from a few views, each under the frontal
// reference light and under every light of an azimuth × elevation grid, with
// the 68 iBUG ground-truth landmarks (the virtual rig's benchmark,
// facestream/replay/illumination_benchmark.h, or any light-stage database).
// Every fit of one face and view starts from the same box, the detection on
// its reference image, so the only thing that changes between its fits is
// the light. Per image and variant:
//  * nme: mean distance of the fit to the ground truth over the iBUG points
//    the IMM markup maps to (imm_to_ibug68) that are visible, over the
//    ground truth's outer-eye-corner distance (points 36, 45). A model may
//    be IMM-58 (trained on IMM photos, its fit mapped by the table) or
//    iBUG-68 (trained on the rig's renders); both are scored on the same
//    46 points;
//  * nme_to_frontal_fit: the same mean distance to the fit of the reference
//    image (over all mapped points): the consistency the paper's
//    illumination claim is about;
//  * detected: the detector (its own config) finds a box that frames the
//    ground-truth shape (detection_matches_shape).
// Summaries per variant over the grid images: medians, the fraction with
// nme_to_frontal_fit below close_nme, the detected fraction, and all of them
// per light direction; plus the tracked-frame fit cost.
//
// YAML: `illumination.eval` of configs/eval-illumination.yaml (IlluminationEvalConfig).
#pragma once

#include <filesystem>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include <opencv2/core/mat.hpp>

#include "facestream/aam/aam_model.h"
#include "facestream/aam/ic_aam_fitter.h"
#include "facestream/aam/landmarks.h"
#include "facestream/core/config.h"
#include "facestream/core/progress.h"
#include "facestream/detect/face_detector.h"

namespace facestream {

struct IlluminationEvalConfig {
  /// illumination.eval.variants: the feature variants to train on IMM photos
  /// and compare (may be empty when render-trained models are compared).
  std::vector<std::string> variants{"intensity", "dog", "canny", "igo", "dog_lcn"};
  /// illumination.eval.close_nme: a fit within this NME of the reference fit
  /// counts as holding (fraction_below_0_05 with the default), (0, 1].
  float close_nme = 0.05f;
  /// illumination.eval.tracked_shift_px: inter-frame motion of the
  /// tracked-frame timing (as aam.eval.tracked_shift_px), >= 0.
  float tracked_shift_px = 2.0f;
  /// illumination.eval.heatmap_max_nme: top of the heat maps' colour scale, > 0.
  float heatmap_max_nme = 0.1f;
  /// illumination.eval.init_hypotheses: starts of every fit from its box
  /// (aam.fit.init_hypotheses for this benchmark only): 0 keeps aam.yaml's,
  /// else 1, 3 or 5. Every still is an acquisition, and one reference fit
  /// that lands wrong makes all 45 of its face's and view's grid fits count
  /// as moved however well they fit.
  int init_hypotheses = 0;

  static IlluminationEvalConfig from_config(const ConfigNode& eval);
};

/// One benchmark image, in the stage's own terms (no dependency on the rig).
struct IlluminationImage {
  int face = 0;
  int view = 0;
  double view_yaw_deg = 0;
  double azimuth_deg = 0;
  double elevation_deg = 0;
  bool reference = false;   ///< the frontal reference light of (face, view); exactly one per pair
  cv::Mat gray;             ///< CV_8UC1
  Landmarks truth;          ///< the 68 iBUG points, pixels
  std::vector<std::uint8_t> visible;  ///< per truth point: 1 seen, 0 occluded
};

/// A variant's model under test.
struct IlluminationModel {
  std::string name;
  std::shared_ptr<const AamModel> model;
};

struct IlluminationImageResult {
  bool detected = false;
  bool fitted = false;           ///< its (face, view) had a start box and the fit returned a shape
  float nme = 0;
  float nme_to_frontal_fit = 0;
};

/// A summary over a set of grid images (all of them, or one light direction's).
struct IlluminationSummary {
  double azimuth_deg = 0, elevation_deg = 0;  ///< the cell's (0 for the whole set)
  int images = 0;
  double median_nme = 0;
  double median_nme_to_frontal_fit = 0;
  double fraction_close = 0;     ///< nme_to_frontal_fit < close_nme, of the fitted images
  double detected_fraction = 0;  ///< of all images
};

/// One (face, view): how its reference fit did and how its grid fits held to it.
struct IlluminationPairSummary {
  int face = 0, view = 0;
  double reference_nme = 0;      ///< the reference-light fit against the ground truth (NaN: no fit)
  IlluminationSummary grid;      ///< over its grid images
};

struct IlluminationVariantResult {
  std::string name;
  IlluminationSummary overall;
  std::vector<IlluminationSummary> cells;     ///< per light direction, in the images' order of first appearance
  std::vector<IlluminationPairSummary> pairs; ///< per (face, view): a face whose reference fit is off shows here
  double reference_median_nme = 0;            ///< of the reference-light fits
  double tracked_fit_cpu_ms_median = 0;       ///< finest level from the previous fit moved by tracked_shift_px
  double fit_cpu_ms_median = 0;               ///< from the box, all levels
  std::vector<IlluminationImageResult> images;  ///< per input image
};

struct IlluminationReport {
  std::vector<IlluminationVariantResult> variants;
  int grid_images = 0;                        ///< non-reference images
  int pairs = 0, pairs_without_start_box = 0; ///< (face, view) pairs; of those, no detection on the reference image
  double detect_cpu_ms_median = 0;            ///< the detector's CPU per image (whole frame)
  double detect_cpu_ms_p90 = 0;               ///< its 90th percentile: the images that needed more than one pass
  double detect_cpu_ms_max = 0;
  IlluminationEvalConfig config;
};

/// The 68 iBUG points a fit is scored on: the 46 that the IMM markup maps to
/// (imm_to_ibug68), NaN elsewhere. An IMM-58 fit is mapped by the table; a
/// 68-point (iBUG) fit keeps those 46 of its own, so IMM-trained and
/// render-trained models are scored on the same points. Another point count
/// is a precondition failure.
Landmarks illumination_fit_points(const Landmarks& fit);

/// Runs the evaluation. `images` must hold exactly one reference image per
/// (face, view) that has grid images (std::invalid_argument otherwise).
/// Progress is reported per variant.
IlluminationReport evaluate_illumination(const std::vector<IlluminationImage>& images,
                                         const std::vector<IlluminationModel>& models, const IcAamFitter::Config& fit,
                                         FaceDetector& detector, const IlluminationEvalConfig& config,
                                         const ProgressFn& progress = {});

/// The report as JSON text: {"variants": {v: {"median_nme", "median_nme_to_frontal_fit",
/// "fraction_below_0_05", "detected_fraction", ..., "cells": [...]}}, ...}.
/// `extra` (a JSON object's text, may be empty) is merged in at the top level.
std::string illumination_report_json(const IlluminationReport& report, const std::string& extra);

/// Heat maps of median nme_to_frontal_fit per light azimuth × elevation, one
/// panel per variant, and one of the detected fraction. Throws as write_heatmap_grid_png.
void write_illumination_heatmaps(const IlluminationReport& report, const std::filesystem::path& png);

}  // namespace facestream
