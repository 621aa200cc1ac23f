// configs/resample.yaml parses, has no unknown keys and states the C++ defaults.
#include "facestream/resample/resample_config.h"

#include <gtest/gtest.h>

#include "facestream/core/data_root.h"
#include "test_support.h"

namespace facestream {
namespace {

TEST(ResampleConfig, ShippedFileMatchesTheDefaults) {
  const ResampleConfig c = ResampleConfig::load(project_config_dir() / "resample.yaml");
  const SpectralSamplerConfig d;
  EXPECT_EQ(c.spectral.sigma_p_mm, d.sigma_p_mm);
  EXPECT_EQ(c.spectral.sigma_n, d.sigma_n);
  EXPECT_EQ(c.spectral.sigma_c_rgb, d.sigma_c_rgb);
  EXPECT_EQ(c.spectral.tau, d.tau);
  EXPECT_EQ(c.spectral.neighbourhood_radius, d.neighbourhood_radius);
  EXPECT_EQ(c.spectral.max_neighbours, d.max_neighbours);
  EXPECT_EQ(c.spectral.arithmetic, d.arithmetic);
  EXPECT_EQ(c.spectral.seed, d.seed);
  EXPECT_EQ(c.spectral.target_tolerance_rel, d.target_tolerance_rel);
  EXPECT_EQ(c.spectral.target_max_passes, d.target_max_passes);
  EXPECT_EQ(c.spectral.top_up_tau_step, d.top_up_tau_step);
  EXPECT_EQ(c.spectral.oversample_rel, d.oversample_rel);
  EXPECT_EQ(c.spectral.pilot_min_points, d.pilot_min_points);
  EXPECT_EQ(c.spectral.pilot_block_stride, d.pilot_block_stride);
  EXPECT_EQ(c.spectral.selection, d.selection);
  EXPECT_EQ(c.spectral.relaxation, d.relaxation);
  EXPECT_EQ(c.spectral.elimination_reach, d.elimination_reach);
  EXPECT_EQ(c.spectral.elimination_limit_rel, d.elimination_limit_rel);
  EXPECT_EQ(c.spectral.elimination_stop_spacing, d.elimination_stop_spacing);
  EXPECT_EQ(c.spectral.elimination_pool_fraction, d.elimination_pool_fraction);
  EXPECT_EQ(c.spectral.positions, d.positions);
  EXPECT_EQ(c.spectral.surface_iterations, d.surface_iterations);
  EXPECT_EQ(c.spectral.surface_incremental_iterations, d.surface_incremental_iterations);
  EXPECT_EQ(c.spectral.surface_step, d.surface_step);
  EXPECT_EQ(c.spectral.surface_momentum, d.surface_momentum);
  EXPECT_EQ(c.spectral.surface_reach, d.surface_reach);
  EXPECT_EQ(c.spectral.surface_sharpness, d.surface_sharpness);
  EXPECT_EQ(c.spectral.surface_fit_radius, d.surface_fit_radius);
  EXPECT_EQ(c.spectral.surface_max_move, d.surface_max_move);
  EXPECT_EQ(c.spectral.surface_fit_sigma_n, d.surface_fit_sigma_n);
  EXPECT_EQ(c.spectral.surface_still_below_weight, d.surface_still_below_weight);
  EXPECT_EQ(c.spectral.surface_still_sweeps, d.surface_still_sweeps);
  EXPECT_EQ(c.spectral.surface_still_step_radius, d.surface_still_step_radius);
  const ColorRegressionConfig r;
  EXPECT_EQ(c.color_regression.radius, r.radius);
  EXPECT_EQ(c.color_regression.tolerance_rgb, r.tolerance_rgb);
  EXPECT_EQ(c.color_regression.max_iterations, r.max_iterations);
  EXPECT_EQ(c.incremental.halo_cells, IncrementalConfig{}.halo_cells);
  const BaselineConfig b;
  EXPECT_EQ(c.baselines.seed, b.seed);
  EXPECT_EQ(c.baselines.target_tolerance_rel, b.target_tolerance_rel);
  EXPECT_EQ(c.baselines.max_search_passes, b.max_search_passes);
}

TEST(ResampleConfig, RejectsOutOfRangeAndUnknownKeys) {
  EXPECT_FACESTREAM_ERROR(ResampleConfig::from_config(ConfigNode::parse("resample:\n  spectral:\n    tau: 1.5\n", "t.yaml")),
                          ErrorCode::kConfig, "tau");
  const ConfigNode root = ConfigNode::parse("resample:\n  spectral:\n    sigma_q_mm: 1\n", "t.yaml");
  ResampleConfig::from_config(root);
  EXPECT_FACESTREAM_ERROR(root.reject_unknown_keys(), ErrorCode::kConfig, "sigma_q_mm");
  EXPECT_FACESTREAM_ERROR(
      ResampleConfig::from_config(ConfigNode::parse("resample:\n  spectral:\n    arithmetic: half\n", "t.yaml")),
      ErrorCode::kConfig, "float, double");
  EXPECT_FACESTREAM_ERROR(
      ResampleConfig::from_config(ConfigNode::parse("resample:\n  spectral:\n    selection: fps\n", "t.yaml")),
      ErrorCode::kConfig, "threshold, greedy");
  EXPECT_FACESTREAM_ERROR(
      ResampleConfig::from_config(ConfigNode::parse("resample:\n  spectral:\n    positions: moved\n", "t.yaml")),
      ErrorCode::kConfig, "input, surface");
  EXPECT_FACESTREAM_ERROR(
      ResampleConfig::from_config(ConfigNode::parse("resample:\n  spectral:\n    surface_step: 0\n", "t.yaml")),
      ErrorCode::kConfig, "surface_step");
  // Momentum 1 never lets a move die out.
  EXPECT_FACESTREAM_ERROR(
      ResampleConfig::from_config(ConfigNode::parse("resample:\n  spectral:\n    surface_momentum: 1\n", "t.yaml")),
      ErrorCode::kConfig, "surface_momentum");
  EXPECT_FACESTREAM_ERROR(
      ResampleConfig::from_config(ConfigNode::parse("resample:\n  spectral:\n    surface_still_below_weight: 2\n", "t.yaml")),
      ErrorCode::kConfig, "surface_still_below_weight");
  EXPECT_EQ(ResampleConfig::from_config(ConfigNode::parse("resample:\n  spectral:\n    selection: greedy\n", "t.yaml"))
                .spectral.selection,
            SpectralSelection::kGreedy);
  EXPECT_EQ(ResampleConfig::from_config(ConfigNode::parse("resample:\n  spectral:\n    selection: elimination\n", "t.yaml"))
                .spectral.selection,
            SpectralSelection::kElimination);
  // The elimination's pairs must fit in the neighbourhood the grid covers,
  // and its stop spacing inside its reach.
  EXPECT_FACESTREAM_ERROR(ResampleConfig::from_config(ConfigNode::parse(
                              "resample:\n  spectral:\n    neighbourhood_radius: 2\n    elimination_reach: 2.5\n", "t.yaml")),
                          ErrorCode::kConfig, "elimination_reach");
  EXPECT_FACESTREAM_ERROR(ResampleConfig::from_config(ConfigNode::parse(
                              "resample:\n  spectral:\n    elimination_stop_spacing: 1.5\n", "t.yaml")),
                          ErrorCode::kConfig, "elimination_stop_spacing");
  EXPECT_FACESTREAM_ERROR(ResampleConfig::from_config(ConfigNode::parse(
                              "resample:\n  spectral:\n    elimination_pool_fraction: 0\n", "t.yaml")),
                          ErrorCode::kConfig, "elimination_pool_fraction");
}

}  // namespace
}  // namespace facestream
