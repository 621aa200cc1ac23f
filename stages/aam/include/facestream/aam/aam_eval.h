// The IMM evaluation of issue 3: Table 1 of Kim et al. (ETRI J. 2012)
// reproduced with a 4-fold-by-subject protocol, every feature variant of our
// AAM, and OpenCV contrib's cv::face::FacemarkAAM as the anchor in the same run.
//
// Protocol ("imm-4fold-subject"): subjects 1–40 in `folds` contiguous groups;
// per fold, train on the other subjects' images of `train_types` (never type
// 5), test on the held-out subjects' type 5 (spotlight), types 1, 2, 6
// (welllit) and types 3, 4 (rotated: the head turned about 30° to the
// subject's left and right, IMM's only real turned faces; the link between
// the synthetic rig's turned heads and real cameras). Other subjects' rotated
// photos may be in training (train_types); a test subject's never are. Every method starts from the same Viola–Jones detection; images
// without a matching detection count as detection failures and are excluded
// from the error statistics (reported separately).
// Metrics per subset: mean point-to-point error in pixels at 640×480, NME
// (mean error / distance between the outer eye corners, points 13 and 21),
// the CED, AUC up to NME 0.08 (normalised to [0, 1]), failure rates at NME
// 0.08 and 0.1, median fit time and iterations. Spotlight also reports the
// subset without the three off annotations (06-5m, 36-5m, 40-5m).
//
// YAML block: aam.eval (see configs/aam.yaml) plus every block the trainer,
// fitter and detector read.
#pragma once

#include <filesystem>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include "facestream/aam/aam_training.h"
#include "facestream/aam/ic_aam_fitter.h"
#include "facestream/core/config.h"
#include "facestream/core/progress.h"
#include "facestream/detect/face_detector.h"

namespace facestream {

struct AamEvalConfig {
  int folds = 4;                                 ///< aam.eval.folds: 2..40, subjects split into contiguous groups
  std::vector<int> train_types{1, 2, 3, 4, 6};   ///< aam.eval.train_types
  std::vector<int> spotlight_types{5};           ///< aam.eval.spotlight_types
  std::vector<int> welllit_types{1, 2, 6};       ///< aam.eval.welllit_types
  std::vector<int> rotated_types{3, 4};          ///< aam.eval.rotated_types (about 30° of yaw)
  std::vector<std::string> variants{"intensity", "dog", "canny", "igo"};  ///< aam.eval.variants
  float ced_max_nme = 0.1f;                      ///< aam.eval.ced_max_nme: x range of the CED plot
  float tracked_shift_px = 2.0f;                 ///< aam.eval.tracked_shift_px: simulated inter-frame motion
  // The FacemarkAAM anchor (aam.eval.facemark): its training is slow, so
  // these bound its cost; the values are recorded in the report.
  bool facemark_enabled = true;                  ///< aam.eval.facemark.enabled
  int facemark_folds = 4;                        ///< aam.eval.facemark.folds: folds it is trained on (1..folds)
  int facemark_shape_components = 10;            ///< aam.eval.facemark.shape_components (Params::n, max_n)
  int facemark_texture_components = 40;          ///< aam.eval.facemark.texture_components (Params::m, max_m)
  int facemark_iterations = 15;                  ///< aam.eval.facemark.iterations (Params::n_iter, fixed count)
  std::vector<float> facemark_scales{1.0f};       ///< aam.eval.facemark.scales (Params::scales)

  static AamEvalConfig from_config(const ConfigNode& eval);
};

/// Per-image outcome of one method.
struct AamEvalImage {
  std::string stem;
  int fold = 0;
  bool detected = false;
  bool fit_failed = false;     ///< our fitter's own failure flag (residual/shape), informational
  float mean_px = 0;           ///< mean point-to-point error, pixels
  float nme = 0;               ///< mean_px / outer-eye-corner distance
  /// Mean error over the paper's features only (eyes, brows, outer lips: the
  /// 34 IMM points 13-46; no jaw, no nose), pixels.
  float features_px = 0;
  float fit_ms = 0;            ///< wall clock
  float fit_cpu_ms = 0;        ///< CPU time of the fitting thread (robust to a loaded machine)
  int iterations = 0;
  float initial_nme = 0;       ///< NME of the initial shape placed in the detection box (before fitting)
};

struct AamSubsetMetrics {
  int images = 0;               ///< test images in the subset
  int detection_failures = 0;   ///< of those, without a matching detection
  double mean_px = 0, nme = 0, auc08 = 0, fail08 = 0, fail10 = 0;
  double features_mean_px = 0;  ///< mean of AamEvalImage::features_px
  double initial_nme = 0;       ///< mean NME of the initial shapes: what the fit starts from
  std::vector<double> ced_nme;  ///< sorted NMEs of the detected images (the CED's steps)
};

struct AamMethodResult {
  std::string name;
  std::vector<AamEvalImage> spotlight, welllit, rotated;
  AamSubsetMetrics spotlight_metrics, spotlight_clean_metrics, welllit_metrics, rotated_metrics;
  double fit_ms_median = 0;          ///< from detection, all levels (wall clock)
  double tracked_fit_ms_median = 0;  ///< from the previous result moved by tracked_shift_px (0 if n/a)
  double fit_cpu_ms_median = 0;      ///< the same two as thread CPU time: on a shared machine the
  double tracked_fit_cpu_ms_median = 0;  ///< wall clock includes waiting for a core
  double iterations_median = 0;
  double train_seconds = 0;          ///< summed over folds
  int folds_run = 0;
};

struct AamEvalReport {
  std::vector<AamMethodResult> methods;  ///< our variants, then "opencv_facemark_aam" if enabled
  int detection_failures = 0;            ///< over all test images (each counted once)
  int test_images = 0;
  AamEvalConfig config;
};

/// One test image's fit by a method under evaluation.
struct AamEvalFit {
  Landmarks landmarks;  ///< IMM-58, pixels; empty: the fit gave nothing and `initial` is scored instead
  Landmarks initial;    ///< the shape the fit started from (scored as initial_nme)
  int iterations = 0;
  bool failed = false;  ///< the method's own failure flag (informational)
  /// Optional timing of a tracked re-fit (from the result moved by
  /// tracked_shift_px), milliseconds wall and thread CPU; < 0: not measured.
  double tracked_ms = -1, tracked_cpu_ms = -1;
};

/// A method's fit of one test image: grey image and the Viola–Jones box
/// matching its face. Called on the evaluating thread, timed around the call.
using AamEvalImageFit = std::function<AamEvalFit(const cv::Mat& gray, const cv::Rect2f& detection)>;

/// A method row of the evaluation beside our 2D AAM variants (the seam for,
/// e.g., a monocular 2D+3D fitter): per fold, `train_fold` gets that fold's
/// training images (the other subjects' train_types photos, with their
/// annotations and matching detections) and returns the fit of one test
/// image; evaluate_imm scores it on every subset like the variants.
struct AamEvalMethod {
  std::string name;  ///< the report's key under "variants", and the plot's variant colour
  std::function<AamEvalImageFit(const std::vector<AamTrainingSample>& train)> train_fold;
};

/// Runs the protocol on the IMM directory `imm_dir`: every variant of
/// eval.variants, then each of `extra_methods`, then FacemarkAAM if enabled.
/// Throws Error(kData) if the dataset is incomplete; reports progress per
/// fold and method. Timings are wall-clock on the calling thread (the caller
/// fixes the thread count).
AamEvalReport evaluate_imm(const std::filesystem::path& imm_dir, const AamEvalConfig& eval,
                           const AamTrainingConfig& training, const IcAamFitter::Config& fit,
                           const FaceDetector::Config& detect, const ProgressFn& progress = {},
                           const std::vector<AamEvalMethod>& extra_methods = {});

/// Metrics of a list of per-image outcomes (exposed for tests).
AamSubsetMetrics subset_metrics(const std::vector<AamEvalImage>& images);

/// Writes the report JSON ({"protocol": "imm-4fold-subject", "variants":
/// {...}, "opencv_facemark_aam": {...}, ...}). Throws Error(kIo) naming the file.
void write_eval_report_json(const AamEvalReport& report, const std::filesystem::path& file);

/// Draws the CED curves into a PNG of one panel per subset (welllit,
/// spotlight, rotated), every method in each, and a legend panel, two
/// columns of 640 x 480 px panels, via write_plot_grid_png. Throws Error(kIo) naming the file (also when no
/// method has a CED).
void write_eval_ced_plot(const AamEvalReport& report, const std::filesystem::path& png);

}  // namespace facestream
