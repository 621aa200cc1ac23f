// PNG plots for reports (CED curves, latency histograms, fps over time,
// per-stage bars), drawn by gnuplot (Debian gnuplot-nox, pngcairo terminal)
// rather than by hand-written rasterisation; and the same plots as SVG
// without gnuplot, for the GPU bundle's bare machines.
//
// Every plot follows the same reading rules, enforced here rather than by
// each caller:
// - a variant (an AAM feature type, a render method, a camera count, a
//   simplification method) has one colour in every plot: variant_rgb() looks
//   it up in one table;
// - within one plot every series differs from every other in colour (a
//   variant under a second condition takes a tint of its colour, PlotShade)
//   *and* in line style (a dash pattern and point type per series; bars of a
//   tinted shade are hatched), so curves stay apart in greyscale and for
//   colour-blind readers;
// - the legend sits inside the data area where the caller says it is empty,
//   or beside it on a canvas widened for it, never by shrinking the data.
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace facestream {

enum class PlotStyle {
  kLines,
  kLinesPoints,
  kPoints,
  kSteps,
  kBoxes,
  kBars,  ///< grouped bars: y[i] is the bar of PlotSpec::categories[i]; x is ignored
};

/// Where the legend goes. Inside positions cover the data only where the
/// caller knows it is empty (a CED rises to the top left, so its bottom right
/// is free); kBeside widens the canvas so the data area keeps its size;
/// kAbove is one row between the title and the data, for grid panels whose
/// data may fill any corner (a grid panel cannot widen its canvas: kBeside
/// there falls back to the top right inside); kNone draws no legend (a grid
/// panel whose series another panel's legend_only key names).
enum class LegendPlace { kTopLeft, kTopRight, kBottomLeft, kBottomRight, kBeside, kAbove, kNone };

/// Tint of a variant's colour, for the same variant under another condition
/// (IMM spotlight vs well-lit images, fast vs realtime replay): kBase is the
/// table's colour, kLight mixes it 35% with white, kDark 35% with black (more washes a dotted line out).
enum class PlotShade { kBase, kLight, kDark };

struct PlotSeries {
  /// A constructor rather than an aggregate, so that callers that know no
  /// variant can still write {title, x, y, style} without -Wextra's
  /// missing-initializer warning.
  PlotSeries(std::string title_ = {}, std::vector<double> x_ = {}, std::vector<double> y_ = {},
             PlotStyle style_ = PlotStyle::kLines, std::string variant_ = {}, PlotShade shade_ = PlotShade::kBase)
      : title(std::move(title_)), x(std::move(x_)), y(std::move(y_)), style(style_), variant(std::move(variant_)),
        shade(shade_) {}

  std::string title;          ///< legend entry
  std::vector<double> x;      ///< same length as y (ignored for kBars)
  std::vector<double> y;
  PlotStyle style = PlotStyle::kLines;
  std::string variant;        ///< key of variant_rgb(); empty: the title is the key
  PlotShade shade = PlotShade::kBase;
  /// gnuplot dash type of lines (1 = solid, 2.. = dashes and dots); 0 = the
  /// plot's own pattern for this series' position (every series its own).
  int dash_type = 0;
  /// The dash pattern and point type of this plot position instead of the
  /// series' own position (when dash_type is 0): a variant shown in several
  /// panels, some of which lack other variants, keeps its pattern in all of
  /// them. -1 = the series' own position.
  int style_slot = -1;
  /// Point size of kPoints / kLinesPoints (gnuplot ps); 0 = the default.
  double point_size = 0.0;
};

struct PlotSpec {
  std::string title;
  std::string x_label;                            ///< with its unit: "latency, ms"
  std::string y_label;                            ///< with its unit
  std::vector<PlotSeries> series;                 ///< at least one
  std::vector<std::string> categories;            ///< x tick labels of kBars series, one per y value
  std::optional<std::pair<double, double>> x_range;
  std::optional<std::pair<double, double>> y_range;
  bool log_x = false;
  bool log_y = false;
  LegendPlace legend = LegendPlace::kTopRight;
  int width_px = 960;   ///< of the canvas without a kBeside legend
  int height_px = 600;
  bool equal_axes = false;  ///< one unit on x as long as on y (point pictures)
  /// A grid panel that is only the legend of its series (no axes, no data
  /// drawn; the series may be empty), for panels that share one set of
  /// series and have no empty corner for a key of their own.
  bool legend_only = false;
  bool key_inside = false;  ///< no legend beside the data (grid panels): `legend` kBeside becomes the top right inside
};

/// variant_rgb: the colour (0xRRGGBB) every plot and image panel uses for
/// `variant`, from one table (AAM variants intensity/dog/canny/igo and
/// opencv_facemark_aam; render methods splat/points/compute and the paper's
/// row "paper"; simplification methods feature_adaptive/uniform/random;
/// pipeline runs by camera count "1 cam", "2 cam", "4 cam", and "soak";
/// tracking traces "truth" and "estimate"; eval sampling's samplers
/// "spectral greedy" … "uniform random").
/// Returns std::nullopt for a name not in the table; write_plot_png then
/// gives that series a spare colour no other series of the plot has.
std::optional<std::uint32_t> variant_rgb(std::string_view variant);

/// The colour of `shade` of `rgb` (see PlotShade), 0xRRGGBB.
std::uint32_t shaded_rgb(std::uint32_t rgb, PlotShade shade);

/// Renders `spec` into the PNG file `png` with gnuplot. Non-finite points are
/// skipped. Throws std::invalid_argument if a series' x and y differ in
/// length, if a kBars series has not one y per category, or if two series
/// would get the same colour (the same variant and shade twice); Error(kIo)
/// naming gnuplot or the file if gnuplot is missing or fails (the message
/// carries gnuplot's own error output).
void write_plot_png(const PlotSpec& spec, const std::filesystem::path& png);

/// Renders `spec` into the SVG file `svg`, drawn without gnuplot (for machines
/// that lack it): lines and points per series, a legend, linear or decade
/// ticks. Non-finite points, and on a log axis non-positive ones, are skipped.
/// Steps and boxes are drawn as lines. Throws std::invalid_argument if a
/// series' x and y differ in length, Error(kIo) naming the file if it cannot
/// be written.
void write_plot_svg(const PlotSpec& spec, const std::filesystem::path& svg);
/// Renders `panels` into one PNG of `columns` columns (gnuplot multiplot),
/// `width_px` x `height_px` in all (each panel's own size is ignored). Throws
/// as write_plot_png, and std::invalid_argument if there are no panels or columns.
void write_plot_grid_png(const std::vector<PlotSpec>& panels, int columns, int width_px, int height_px,
                         const std::filesystem::path& png);

/// One heat map: a value per cell of a regular grid (e.g. AAM error per light
/// azimuth × elevation), drawn as coloured cells with the value printed in
/// each. Cells with a non-finite value are left blank.
struct HeatMapSpec {
  std::string title;
  std::string x_label;            ///< with its unit
  std::string y_label;            ///< with its unit
  std::string value_label;        ///< the colour bar's, with its unit
  std::vector<double> x;          ///< cell centres along x, increasing, >= 1
  std::vector<double> y;          ///< cell centres along y, increasing, >= 1
  std::vector<double> values;     ///< x.size() × y.size(), row-major by y: values[iy * x.size() + ix]
  std::pair<double, double> value_range{0.0, 1.0};  ///< the colour scale's ends; values beyond saturate
  std::string value_format = "%.3f";  ///< printf format of the number in each cell (gnuplot sprintf)
};

/// Renders `panels` side by side in `columns` columns into one PNG of
/// `width_px` × `height_px`, with one shared colour scale per panel (a
/// colour-blind-safe sequential palette, dark = low). Throws
/// std::invalid_argument if there are no panels, no columns, a panel has an
/// empty axis or not x.size() × y.size() values, or a value range is empty;
/// Error(kIo) as write_plot_png.
void write_heatmap_grid_png(const std::vector<HeatMapSpec>& panels, int columns, int width_px, int height_px,
                            const std::filesystem::path& png);

}  // namespace facestream
