// write_plot_png draws through gnuplot; the PNG must exist and decode size.
// The palette and style rules (plot.h) are checked here; every plot kind the
// commands write is drawn in tests/cli/report_plots_test.cpp.
#include "facestream/core/plot.h"

#include <cmath>
#include <fstream>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include <gtest/gtest.h>

#include "test_support.h"

namespace facestream {
namespace {

// Width and height from the PNG's IHDR chunk; {0, 0} if `file` is no PNG.
std::pair<int, int> png_size(const std::filesystem::path& file) {
  std::ifstream in(file, std::ios::binary);
  unsigned char h[24] = {};
  in.read(reinterpret_cast<char*>(h), 24);
  if (!in || h[1] != 'P') return {0, 0};
  const auto be32 = [&](int o) { return (h[o] << 24) | (h[o + 1] << 16) | (h[o + 2] << 8) | h[o + 3]; };
  return {be32(16), be32(20)};
}

TEST(Plot, WritesAPngOfTheRequestedSize) {
  const auto dir = test::temp_dir("plot");
  PlotSpec spec;
  spec.title = "CED (it's a test)";
  spec.x_label = "NME";
  spec.y_label = "fraction";
  spec.width_px = 640;
  spec.height_px = 400;
  spec.series.push_back({"a", {0, 0.05, 0.1}, {0, 0.7, 1.0}, PlotStyle::kLines, "", PlotShade::kBase});
  spec.series.push_back({"b's", {0, 0.05, 0.1}, {0, 0.5, 0.9}, PlotStyle::kSteps, "", PlotShade::kBase});
  write_plot_png(spec, dir / "ced.png");
  std::ifstream in(dir / "ced.png", std::ios::binary);
  unsigned char header[24] = {};
  in.read(reinterpret_cast<char*>(header), 24);
  ASSERT_TRUE(in) << "PNG too short";
  EXPECT_EQ(header[1], 'P');
  const auto be32 = [&](int o) { return (header[o] << 24) | (header[o + 1] << 16) | (header[o + 2] << 8) | header[o + 3]; };
  EXPECT_EQ(be32(16), 640);
  EXPECT_EQ(be32(20), 400);
}

// The hard-light benchmark's heat maps (issue 25): a 3 x 2 grid per panel with
// a blank (NaN) cell, two panels side by side at the requested size.
TEST(Plot, HeatMapGridWritesAPngOfTheRequestedSize) {
  const auto dir = test::temp_dir("plot");
  HeatMapSpec h;
  h.title = "error vs light";
  h.x_label = "azimuth (deg)";
  h.y_label = "elevation (deg)";
  h.value_label = "NME (unitless)";
  h.x = {-65, 0, 65};
  h.y = {-7.5, 25};
  h.values = {0.08, 0.01, 0.07, 0.12, std::nan(""), 0.05};
  h.value_range = {0.0, 0.1};
  HeatMapSpec d = h;
  d.title = "detected";
  d.values = {1, 1, 0.5, 0, 1, 1};
  d.value_range = {0.0, 1.0};
  write_heatmap_grid_png({h, d}, 2, 800, 300, dir / "heat.png");
  EXPECT_EQ(png_size(dir / "heat.png"), std::make_pair(800, 300));
  h.values.pop_back();
  EXPECT_THROW(write_heatmap_grid_png({h}, 1, 400, 300, dir / "bad.png"), std::invalid_argument);
}

// Small multiples whose data fill every corner: the panels draw no key
// (kNone), one legend-only panel (series without data) names their series,
// and a panel after it gets its axes back. gnuplot accepts all of it.
TEST(Plot, GridWithALegendPanelAndKeylessPanels) {
  const auto dir = test::temp_dir("plot");
  PlotSpec data;
  data.title = "spectrum";
  data.x_label = "frequency (cycles / mm)";
  data.y_label = "power (1 = white noise)";
  data.legend = LegendPlace::kNone;
  data.series.push_back({"greedy (0.8)", {0, 1, 2}, {0, 1, 0.5}, PlotStyle::kLines, "spectral greedy"});
  data.series.push_back({"voxel (0.7)", {0, 1, 2}, {1, 0, 0.5}, PlotStyle::kSteps, "voxel grid"});
  PlotSpec legend;
  legend.legend_only = true;
  legend.title = "samplers";
  legend.series.push_back({"greedy: 0.8", {}, {}, PlotStyle::kLines, "spectral greedy"});
  legend.series.push_back({"voxel: 0.7", {}, {}, PlotStyle::kSteps, "voxel grid"});
  PlotSpec above = data;
  above.legend = LegendPlace::kAbove;
  write_plot_grid_png({data, legend, above}, 3, 900, 300, dir / "grid.png");
  EXPECT_EQ(png_size(dir / "grid.png"), std::make_pair(900, 300));
}

TEST(Plot, MismatchedSeriesIsAPreconditionError) {
  PlotSpec spec;
  spec.series.push_back({"a", {0, 1}, {0}, PlotStyle::kLines, "", PlotShade::kBase});
  EXPECT_THROW(write_plot_png(spec, test::temp_dir("p") / "x.png"), std::invalid_argument);
}

TEST(Plot, UnwritableOutputNamesTheFile) {
  PlotSpec spec;
  spec.series.push_back({"a", {0, 1}, {0, 1}, PlotStyle::kLines, "", PlotShade::kBase});
  EXPECT_FACESTREAM_ERROR(write_plot_png(spec, "/nonexistent/dir/x.png"), ErrorCode::kIo, "/nonexistent/dir/x.png");
}

TEST(PlotPalette, VariantsShownTogetherHaveDistinctColours) {
  // The groups that share a plot: aam eval's methods, bench render's methods
  // and the paper, the Fig. 4 methods, bench pipeline's camera counts.
  const std::vector<std::vector<std::string>> groups{
      {"intensity", "dog", "canny", "igo", "dog_lcn", "opencv_facemark_aam", "dog_2d3d", "igo_2d3d"},
      {"splat", "points", "compute", "paper"},
      {"original", "feature_adaptive", "uniform", "random"},
      {"1 cam", "2 cam", "4 cam", "soak"}};
  for (const auto& group : groups) {
    std::set<std::uint32_t> colours;
    for (const std::string& variant : group) {
      const auto rgb = variant_rgb(variant);
      ASSERT_TRUE(rgb.has_value()) << variant << " is not in the palette";
      colours.insert(*rgb);
    }
    EXPECT_EQ(colours.size(), group.size()) << "two variants of one plot share a colour: " << group.front() << "...";
  }
  EXPECT_FALSE(variant_rgb("no such variant").has_value());
}

TEST(PlotPalette, ShadesAreTintsOfTheBaseColour) {
  // 35 % towards white or black, channel by channel.
  EXPECT_EQ(shaded_rgb(0x0072B2, PlotShade::kBase), 0x0072B2u);
  EXPECT_EQ(shaded_rgb(0x0072B2, PlotShade::kLight), 0x59A3CDu);  // 0+0.35*255, 114+0.35*141, 178+0.35*77, rounded
  EXPECT_EQ(shaded_rgb(0x0072B2, PlotShade::kDark), 0x004A74u);   // 0, 114*0.65, 178*0.65
}

TEST(PlotPalette, TwoSeriesOfOneVariantAndShadeAreAPreconditionError) {
  PlotSpec spec;
  spec.series.push_back({"dog, fold 1", {0, 1}, {0, 1}, PlotStyle::kLines, "dog", PlotShade::kBase});
  spec.series.push_back({"dog, fold 2", {0, 1}, {0, 1}, PlotStyle::kLines, "dog", PlotShade::kBase});
  EXPECT_THROW(write_plot_png(spec, test::temp_dir("p") / "x.png"), std::invalid_argument);
  spec.series[1].shade = PlotShade::kLight;
  EXPECT_NO_THROW(write_plot_png(spec, test::temp_dir("p") / "x.png"));
}

TEST(Plot, BarsNeedOneValuePerCategory) {
  PlotSpec spec;
  spec.categories = {"sync", "track", "render"};
  spec.series.push_back({"1 cam realtime", {}, {0.2, 6.0}, PlotStyle::kBars, "1 cam", PlotShade::kBase});
  EXPECT_THROW(write_plot_png(spec, test::temp_dir("p") / "x.png"), std::invalid_argument);
}

TEST(Plot, LegendBesideWidensTheCanvasInsteadOfShrinkingTheData) {
  const auto dir = test::temp_dir("plot");
  PlotSpec spec;
  spec.title = "stage p50";
  spec.x_label = "stage";
  spec.y_label = "p50 latency, ms";
  spec.width_px = 640;
  spec.height_px = 400;
  spec.legend = LegendPlace::kBeside;
  spec.categories = {"sync", "track", "render"};
  spec.series.push_back({"1 cam realtime", {}, {0.2, 6.0, 4.0}, PlotStyle::kBars, "1 cam", PlotShade::kBase});
  spec.series.push_back({"1 cam fast", {}, {0.3, 9.0, 4.5}, PlotStyle::kBars, "1 cam", PlotShade::kLight});
  write_plot_png(spec, dir / "bars.png");
  const auto [width, height] = png_size(dir / "bars.png");
  EXPECT_GT(width, 640);
  EXPECT_EQ(height, 400);
}

}  // namespace
}  // namespace facestream

namespace facestream {
namespace {

std::size_t occurrences(const std::string& text, const std::string& what) {
  std::size_t n = 0;
  for (std::size_t at = text.find(what); at != std::string::npos; at = text.find(what, at + 1)) ++n;
  return n;
}

// The SVG writer draws without gnuplot: one polyline per series, a point per
// finite value (the log axis drops the non-positive one), escaped titles.
TEST(Plot, WritesAnSvgWithOneLinePerSeries) {
  const auto file = test::temp_dir("plot_svg") / "fps.svg";
  PlotSpec spec;
  spec.title = "fps <llvmpipe> & co";
  spec.log_y = true;
  spec.series.push_back({"splat", {33, 186, 471, 1004}, {168, 120, 76, 28}, PlotStyle::kLinesPoints});
  spec.series.push_back({"points", {33, 186, 471, 1004}, {300, 0, 150, 60}, PlotStyle::kLinesPoints});
  write_plot_svg(spec, file);
  std::ifstream in(file);
  const std::string svg((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_EQ(svg.rfind("<svg ", 0), 0u);
  EXPECT_EQ(occurrences(svg, "<polyline "), 2u);
  EXPECT_EQ(occurrences(svg, "<circle "), 7u);  // 4 + 3: fps 0 has no place on a log axis
  EXPECT_NE(svg.find("fps &lt;llvmpipe&gt; &amp; co"), std::string::npos);
  EXPECT_NE(svg.find(">points</text>"), std::string::npos);
}

TEST(Plot, SvgOfMismatchedSeriesIsAPreconditionError) {
  PlotSpec spec;
  spec.series.push_back({"a", {0, 1}, {0}, PlotStyle::kLines});
  EXPECT_THROW(write_plot_svg(spec, test::temp_dir("p") / "x.svg"), std::invalid_argument);
}

}  // namespace
}  // namespace facestream
