// DeformableFaceModel: the avatar's face as a deformable, coloured point
// model — what the live system's expression weights drive.
//
// The same face the rig records (replay/RIG.md): the ICT FaceKit light model
// (26,719 vertices, centimetres converted to metres) coloured from an IMM
// photograph, densely sampled with the rig's stratified sampler, each surfel
// bound to its triangle by barycentric coordinates. Unlike the rig, which
// loads only the shapes its animation uses, this model loads all 53 ARKit
// expression shapes, and it may take one of ICT's 10 identity shapes (PCA
// modes) instead of the generic neutral. For weights w the mesh vertices are
//   v(w) = n + Σ_k w_k·Δ_k        (n: the identity's neutral, Δ_k: shape k − generic neutral)
// and each surfel is re-evaluated from its triangle's deformed vertices and
// recomputed (area-weighted, seam-smooth) vertex normals. The 68 Multi-PIE
// landmarks are mesh vertices (ICT's idx_to_landmark_verts), so they are
// exactly linear in w: landmark_model() is the ExpressionFitter's view of the
// same face, and landmarks() agrees with it.
//
// Without the datasets (face.model auto) or with face.model procedural it
// is the rig's procedural head, with the shapes that head has (jawOpen).
//
// Inputs: weights (one per expression_names() entry, any real values, not
// clamped) and sample indices into the dense points. Outputs: Surfels in the
// model frame (metres, +y up, the face looks down +z; the rig's ground-truth
// head pose maps it to the world).
//
// Thread safety: every method is const and keeps no scratch state, so one
// model may serve any number of threads at once. Movable, not copyable (it
// holds every shape's deltas); a moved-from model may only be destroyed or
// assigned to.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include <glm/vec3.hpp>
#include <glm/gtc/type_precision.hpp>

#include "facestream/avatar/expression_fitter.h"
#include "facestream/core/data_root.h"
#include "facestream/core/progress.h"
#include "facestream/geometry/surfels.h"
#include "facestream/avatar/face_model_config.h"

namespace facestream {

class DeformableFaceModel {
 public:
  /// One of the ICT FaceKit identity shapes identity000.obj … identity009.obj
  /// (PCA modes stored as full meshes): the neutral becomes
  /// generic + weight · (identity − generic) before any expression.
  struct Identity {
    int index = 0;        ///< 0 … 9
    float weight = 1.0f;  ///< in units of the stored mode; 1 is the stored mesh, any finite value
  };

  /// Deformable face model builder.
  /// Loads the face `face` describes (model, points, imm_image, texture_px,
  /// identity, identity_weight are used) with sampling seed `seed` from datasets under `data`: the ICT
  /// face when face.model is ict, or auto with both ict-facekit and imm
  /// present; the procedural head otherwise. Colours are the unlit sRGB
  /// albedo; splat radii are eq. 6 of Kim et al. 2012 (splat_radii with the
  /// default RenderConfig radius) on the neutral face, fixed under deformation.
  /// identity: nullopt = face.identity (−1 there: ICT's generic neutral);
  /// given, it must agree with face.identity unless that is −1
  /// (Error(kConfig) otherwise: one face, named once).
  /// Throws Error(kData) naming the missing dataset or file (an ict face
  /// without ict-facekit or imm, a missing shape or identity OBJ),
  /// Error(kInput) for an identity index outside 0 … 9, a non-finite
  /// identity weight, or an identity with the procedural head (face.model
  /// procedural; it has none).
  DeformableFaceModel(const FaceModelConfig& face, std::uint64_t seed, const std::optional<Identity>& identity,
                      const DataRoot& data, const ProgressFn& progress = {});
  ~DeformableFaceModel();
  DeformableFaceModel(DeformableFaceModel&&) noexcept;
  DeformableFaceModel& operator=(DeformableFaceModel&&) noexcept;
  DeformableFaceModel(const DeformableFaceModel&) = delete;
  DeformableFaceModel& operator=(const DeformableFaceModel&) = delete;

  /// "ict-facekit + imm/01-1m.jpg" (followed by " + identity003 (weight 1)"
  /// when an identity is used) or "procedural".
  const std::string& description() const noexcept;

  /// The K shape names, the order of every weight vector: for ICT the 53
  /// ARKit names of vertex_indices.json's `expressions` (the order of the
  /// rig's ground-truth `expressions` list); for the procedural head {"jawOpen"}.
  const std::vector<std::string>& expression_names() const noexcept;

  /// Number of dense points N (face.points of the config).
  std::size_t point_count() const noexcept;

  /// The N dense points at weights 0, model frame: positions, unit normals,
  /// sRGB colours, splat radii (metres). Equal, bit for bit, to deform() with
  /// all-zero weights over all samples.
  const Surfels& neutral_points() const noexcept;

  /// The model at its 68 Multi-PIE landmarks (iBUG order) for
  /// ExpressionFitter: neutral landmarks and K × 68 deltas (metres, model
  /// frame, double precision of the float data). names == expression_names().
  LandmarkBlendshapeModel landmark_model() const;

  /// Deformed point model.
  /// Writes to `out` the points `samples` (indices into the N dense points,
  /// in that order; may repeat) of the face under `weights`: out.positions
  /// and out.normals are deformed (model frame), out.colors and out.radii are
  /// the neutral points' (radii do not follow the stretch); other attributes
  /// are cleared. out is resized to samples.size(), reusing its storage.
  /// Cost: the mesh once for the shapes with non-zero weight (stored sparse,
  /// only the vertices each shape moves), its vertex normals, then one
  /// barycentric combination per sample. Measured (tests/replay, Release,
  /// shared 2-core machine): 40k samples of a 150k-point face in 0.6 ms with
  /// one shape non-zero, 0.7 ms with eight, 1.5 ms with all 53.
  /// weights: exactly K values (expression_names().size()), any real value
  /// (not clamped, as LandmarkBlendshapeModel::landmarks).
  /// Throws Error(kInput) for a wrong weight count, a non-finite weight or a
  /// sample index ≥ point_count(); `out` is then unchanged.
  void deform(std::span<const float> weights, std::span<const std::uint32_t> samples, Surfels& out) const;

  /// Deformed points in some regions.
  /// deform() of only the dense points that lie inside one of `regions`
  /// (inclusive) under `weights` and whose unit normal's z is at least
  /// `min_normal_z`: writes their indices to `indices` (each once, grouped
  /// by triangle, the triangles in no particular order) and to `out` their
  /// positions and normals, bit for bit those deform() gives them; other
  /// attributes of `out` are cleared. Only the triangles whose deformed
  /// vertices' bounds meet a region (a point lies in its triangle) and, for
  /// min_normal_z > 0, that have a vertex normal facing +z are visited, and
  /// only in the 1-cm clusters of triangles whose deformed vertices' bounds
  /// meet a region. Cost: the mesh and its normals as deform(), one bounds
  /// pass over the vertices, one test per triangle of the clusters kept, then
  /// one barycentric combination per visited point: the feature weights of
  /// the face (the weight stage) need only the eyes, brows and lips, a
  /// seventh of the points.
  /// Throws as deform() for bad weights.
  void deform_within(std::span<const float> weights, std::span<const Bounds> regions, float min_normal_z,
                     std::vector<std::uint32_t>& indices, Surfels& out) const;

  /// Returns the 68 Multi-PIE landmarks (iBUG order, model frame, metres)
  /// under `weights` (as deform: exactly K values, else Error(kInput)).
  /// Equal to landmark_model().landmarks(weights) to float precision, and to
  /// the deformed mesh vertices deform() interpolates from.
  std::vector<glm::vec3> landmarks(std::span<const float> weights) const;

  /// The head's rotation centre in the model frame, metres (the rig's pivot).
  glm::vec3 pivot() const noexcept;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace facestream
