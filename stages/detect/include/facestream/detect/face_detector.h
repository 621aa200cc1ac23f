// FaceDetector: Viola–Jones face detection for initialising the AAM.
//
// Viola & Jones, "Robust Real-Time Face Detection", IJCV 57(2), 2004, as
// implemented by cv::CascadeClassifier with the Haar cascades Debian ships in
// opencv-data (/usr/share/opencv4/haarcascades).
//
// Input: an 8-bit grey or BGR image. Output: face boxes in the input image's
// pixel coordinates, largest first. The image is optionally downscaled before
// the cascade runs (detect_downscale), because a 640×480 frame at full
// resolution costs ~4× more for boxes that the AAM refines anyway.
//
// YAML block (configs/aam.yaml):
//   detect:
//     cascade_path: /usr/share/opencv4/haarcascades/haarcascade_frontalface_alt2.xml
//     scale_factor: 1.1        # pyramid step of the cascade, > 1
//     min_neighbors: 3         # overlapping hits needed for a face, >= 0
//     min_face_size_px: 60     # smallest face side in input pixels, > 0
//     detect_downscale: 0.5    # image scale the cascade runs at, (0, 1]
//     contrast_passes: [equalize]  # tried in order until one finds a face
//     clahe_clip_limit: 2.0    # contrast limit of the clahe pass
//     clahe_tiles: 8           # tiles per image side of the clahe pass
//     lift_gamma: 0.4          # power law of the lift pass, (0, 1)
//     profile_cascade_path: "" # a profile cascade run (both ways round) after the frontal one finds nothing
//
// Hard light (issue 25): a face half in shadow defeats a cascade trained on
// evenly lit faces, so the detector can try several contrast normalisations
// of the frame in turn, stopping at the first that finds a face (a well-lit
// frame costs one pass as before):
//  * equalize: global histogram equalisation (what the cascades were trained on);
//  * clahe: contrast-limited adaptive equalisation, which lifts the shadowed
//    half of the face to the contrast of the lit one;
//  * lift: grey levels raised to lift_gamma (< 1 brightens the shadows), then equalised.
// Then, if nothing was found and a profile cascade is configured, the
// profile cascade runs on the same passes, on the image and its mirror.
#pragma once

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/objdetect.hpp>

#include "facestream/core/config.h"

namespace facestream {

class FaceDetector {
 public:
  struct Config {
    /// detect.cascade_path: an OpenCV cascade XML file.
    std::filesystem::path cascade_path = "/usr/share/opencv4/haarcascades/haarcascade_frontalface_alt2.xml";
    double scale_factor = 1.1;     ///< detect.scale_factor: > 1, smaller = slower and more thorough
    int min_neighbors = 3;         ///< detect.min_neighbors: >= 0
    int min_face_size_px = 60;     ///< detect.min_face_size_px: > 0, in input-image pixels
    double detect_downscale = 0.5; ///< detect.detect_downscale: (0, 1]
    /// The contrast normalisations before the cascade, tried in order.
    enum class Pass { kEqualize, kClahe, kLift };
    std::vector<Pass> contrast_passes{Pass::kEqualize};  ///< detect.contrast_passes: equalize | clahe | lift, >= 1
    double clahe_clip_limit = 2.0;  ///< detect.clahe_clip_limit: OpenCV's clip limit (histogram multiple), > 0
    int clahe_tiles = 8;            ///< detect.clahe_tiles: tiles along each image side, [1, 64]
    double lift_gamma = 0.4;        ///< detect.lift_gamma: power law on grey levels 0..1 of the lift pass, (0, 1)
    /// detect.profile_cascade_path: an OpenCV profile-face cascade (Debian's
    /// haarcascade_profileface.xml finds faces turned to one side; the mirror
    /// image covers the other); empty = no profile search.
    std::filesystem::path profile_cascade_path;

    /// Reads the `detect` mapping (every key optional); errors name file, line and key.
    static Config from_config(const ConfigNode& detect);
  };

  /// Loads the cascade. Throws Error(kIo) naming the file if it is missing or
  /// not a cascade (and says which Debian package ships it).
  explicit FaceDetector(Config config);

  /// Returns all faces in `image` (CV_8UC1 or CV_8UC3), largest first; empty
  /// if none or if `image` is empty. Not const: the cascade keeps scratch state.
  std::vector<cv::Rect2f> detect(const cv::Mat& image);

  /// Returns the largest face, or nullopt.
  std::optional<cv::Rect2f> detect_largest(const cv::Mat& image);

  /// The largest face near `around` (a face box, input-image pixels): the
  /// cascade searches only `around` grown by `margin_rel` of its size on each
  /// side (clipped to the image) and only faces between 1/(1 + margin_rel)
  /// and (1 + margin_rel) times its size. A tracker's check that its face is
  /// still a face: at margin 0.5 a few times cheaper than a whole-frame
  /// search, whose cost shows as a latency spike every time it runs.
  /// nullopt if none. `margin_rel` > 0.
  std::optional<cv::Rect2f> detect_near(const cv::Mat& image, const cv::Rect2f& around, double margin_rel);

  const Config& config() const { return config_; }

 private:
  /// Faces in `gray_roi` (8-bit grey) with sides in [min_side, max_side]
  /// input pixels (max_side 0: no bound), offset by `origin`.
  std::vector<cv::Rect2f> run_cascade(const cv::Mat& gray_roi, cv::Point2f origin, int min_side, int max_side);

  enum class Mirror { kNo, kYes };  ///< run the cascade on the image or on its left-right mirror
  /// Faces of one cascade on one pass image (already scaled by detect_downscale).
  std::vector<cv::Rect2f> run_one(cv::CascadeClassifier& cascade, const cv::Mat& small, Mirror mirror, cv::Point2f origin,
                                  int min_side, int max_side) const;

  Config config_;
  cv::CascadeClassifier cascade_;
  cv::CascadeClassifier profile_;  ///< empty unless profile_cascade_path is set
};

}  // namespace facestream
