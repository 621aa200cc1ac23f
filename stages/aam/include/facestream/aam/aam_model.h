// AamModel: a trained active appearance model, everything the project-out
// inverse compositional fitter needs, precomputed at training time, and its
// compact binary file format.
//
// Matthews & Baker, "Active Appearance Models Revisited", IJCV 60(2), 2004:
//  * the shape model (ShapeModel, sec. 2.1 and 4.2);
//  * per resolution level: the reference frame (the mean shape s0 scaled to
//    frame pixels), the piecewise-affine warp as a per-pixel table (triangle
//    id and barycentric coordinates in s0, sec. 4.1.1), the mean appearance
//    A0 and the orthonormal appearance basis A_i (sec. 2.2), and the
//    project-out update matrix H⁻¹·SDᵀ with SD the steepest-descent images
//    ∇A0·∂W/∂p projected out of span(A_i) (sec. 4.2, eq. 41–44);
//  * the detection-box → initial-shape similarity learned with the detector.
//
// File: "FSAAMMDL", u32 version, u64 payload bytes, payload (little-endian
// float32/int32 arrays), u32 CRC-32 of the payload. load() rejects a wrong
// magic, another version, a truncated file and a checksum mismatch with
// Error(kModel) naming the file.
#pragma once

#include <cstdint>
#include <filesystem>
#include <vector>

#include "facestream/aam/feature_image.h"
#include "facestream/aam/shape_model.h"

namespace facestream {

/// One resolution level. P = pixel_index.size(), C = channels,
/// K = 4 + n shape parameters, m = appearance components.
struct AamLevel {
  float frame_scale = 0;     ///< reference-frame pixels per model unit
  float frame_offset_x = 0;  ///< base shape = frame_scale · s0 + offset
  float frame_offset_y = 0;
  int frame_width = 0;       ///< reference frame size in pixels
  int frame_height = 0;
  int channels = 1;          ///< feature channels C
  std::vector<float> base_shape;               ///< 2N: s0 in frame pixels
  std::vector<std::int32_t> pixel_index;       ///< P: y·frame_width + x of each pixel inside s0
  std::vector<std::int32_t> pixel_triangle;    ///< P: triangle containing the pixel
  std::vector<float> pixel_barycentric;        ///< 3P: weights of the triangle's corners (sum 1)
  std::vector<float> mean_appearance;          ///< P·C: A0, pixel-major (channels interleaved)
  std::vector<float> appearance_basis;         ///< m × P·C row-major, orthonormal rows
  std::vector<float> appearance_eigenvalues;   ///< m: variances, descending
  /// 2 × P·C: the bias (constant) and gain (A0) directions, orthonormalised
  /// against the A_i. Normalising each warped appearance removes exactly these
  /// two directions, so the SD images are projected out of them too; without
  /// that, the gain mismatch at the optimum reads as a scale update and the
  /// fit drifts off the optimum.
  std::vector<float> normalisation_basis;
  /// K × P·C: M·SD'ᵀ with M = (H + σ²Λ⁻¹)⁻¹, H = SD'ᵀSD' (M&B eq. 43–44)
  /// regularised by the Gaussian shape prior Λ = diag(0,0,0,0, λ_i) in
  /// frame pixels² (σ² = aam.appearance.residual_variance; σ² = 0 gives the
  /// plain project-out update). Δp = update_matrix·e + prior_matrix·p.
  std::vector<float> update_matrix;
  std::vector<float> inverse_hessian;          ///< K × K: M
  std::vector<float> prior_matrix;             ///< K × K: M·σ²Λ⁻¹ (zero columns for the similarity)

  std::size_t pixel_count() const { return pixel_index.size(); }
  std::size_t appearance_components() const { return appearance_eigenvalues.size(); }
};

/// Detection box → initial pose, learned on the training images with the
/// same detector: scale = scale_per_box_width · w, centre = box centre +
/// (dx, dy)·w, no rotation.
struct BoxInitialisation {
  float scale_per_box_width = 0;
  float dx_per_box_width = 0;
  float dy_per_box_width = 0;
  std::int32_t samples = 0;  ///< training images it was learned from
};

struct AamModel {
  FeatureVariant variant = FeatureVariant::kIntensity;
  FeatureConfig features;
  float crop_margin = 0.3f;  ///< aam.reference.crop_margin: face-crop margin as a fraction of the shape's size
  ShapeModel shape;
  std::vector<AamLevel> levels;  ///< finest first
  BoxInitialisation box_init;

  /// Returns the initial pose for a detection box (BoxInitialisation).
  Similarity pose_from_box(float x, float y, float width, float height) const;

  /// Writes the model file. Throws Error(kIo) naming the file on failure.
  void save(const std::filesystem::path& file) const;
  /// Reads a model file. Throws Error(kIo) if unreadable and Error(kModel)
  /// naming the file for a wrong magic ("not a facestream AAM model"), a
  /// wrong version ("version"), a truncated file ("truncated"), a checksum
  /// mismatch ("checksum") or inconsistent sizes ("corrupt").
  static AamModel load(const std::filesystem::path& file);
};

/// Written; 2 added features.dog_gamma, 3 canny_distance_px, the lcn_*
/// settings and dog_lcn, 4 canny_map, canny_falloff_px, lcn_dog_sigma_px
/// and lcn_dog_k, 5 lcn_dog_coarse_sigma_px.
inline constexpr std::uint32_t kAamModelVersion = 5;
inline constexpr std::uint32_t kAamModelOldestVersion = 1;  ///< still read (dog_gamma = 1)

/// CRC-32 (IEEE 802.3, reflected, as zlib) of `size` bytes.
std::uint32_t crc32(const void* data, std::size_t size);

}  // namespace facestream
