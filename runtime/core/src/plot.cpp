#include "facestream/core/plot.h"

#include <sys/wait.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <unistd.h>

#include <fmt/format.h>

#include "facestream/core/error.h"

namespace facestream {

namespace {

struct VariantColour {
  std::string_view variant;
  std::uint32_t rgb;
};

// The one palette. Okabe & Ito's colour-blind-safe set first, then Tol's
// "bright" and "muted" sets for the rest. Variants shown together in one plot
// (the five AAM methods, the three render methods and the paper, the
// simplification methods, the camera counts) get hues far apart.
constexpr std::array kPalette{
    // aam eval: the feature images and OpenCV's FacemarkAAM anchor.
    VariantColour{"intensity", 0x0072B2},            // blue
    VariantColour{"dog", 0xD55E00},                  // vermilion
    VariantColour{"canny", 0x009E73},                // bluish green
    VariantColour{"igo", 0xCC79A7},                  // reddish purple
    VariantColour{"dog_lcn", 0x56B4E9},              // sky blue: DoG + local contrast normalisation
    VariantColour{"opencv_facemark_aam", 0x6B6B6B},  // grey: the reference, not ours
    VariantColour{"dog_2d3d", 0x999933},             // olive: the monocular 2D+3D fit on DoG
    VariantColour{"igo_2d3d", 0x332288},             // indigo: the same on IGO
    // bench render: the splatting methods and Kim et al.'s Table 2.
    VariantColour{"splat", 0x332288},    // indigo
    VariantColour{"points", 0xE69F00},   // orange
    VariantColour{"compute", 0x117733},  // green
    VariantColour{"paper", 0x000000},    // black: the published figure
    // eval simplification (Fig. 4) and simplify's baselines.
    VariantColour{"original", 0x000000},
    VariantColour{"feature_adaptive", 0xAA3377},  // wine
    VariantColour{"uniform", 0x4477AA},           // steel blue
    VariantColour{"random", 0x999933},            // olive
    // bench pipeline / run: runs by camera count (realtime base, fast light).
    VariantColour{"1 cam", 0x0072B2},
    VariantColour{"2 cam", 0xD55E00},
    VariantColour{"4 cam", 0x009E73},
    VariantColour{"soak", 0x882255},  // purple
    // run / avatar --plot: tracking traces against the recording's truth.
    VariantColour{"truth", 0x000000},     // black: the reference
    VariantColour{"estimate", 0x0072B2},  // blue
    // eval sampling: the samplers compared (the name up to any " (...)").
    VariantColour{"spectral greedy", 0x0072B2},             // blue
    VariantColour{"spectral greedy + 1 sweep", 0x56B4E9},   // sky blue
    VariantColour{"spectral greedy + 2 sweeps", 0x009E73},  // bluish green
    VariantColour{"spectral + relaxation", 0xCC79A7},       // reddish purple
    VariantColour{"spectral, single pass", 0xD55E00},       // vermilion: the shipped scheme
    VariantColour{"Poisson disk", 0x882255},                // wine
    VariantColour{"voxel grid", 0xE69F00},                  // orange
    VariantColour{"uniform random", 0x6B6B6B},              // grey
};

// Colours for series whose variant is not in the table, taken in order,
// skipping any already used in the same plot.
constexpr std::array<std::uint32_t, 8> kSpareColours{0x999999, 0xF0E442, 0x44AA99, 0xEE6677,
                                                     0x228833, 0xAA4499, 0x88CCEE, 0xDDCC77};

// Dash patterns (gnuplot dt (dash, gap, ...), in units of the line width),
// one per series in plot order: solid, dashed, dash-dot, long dash, short
// dash, dash-dot-dot; the faint dotted ones last.
constexpr std::array<std::string_view, 10> kDashes{"1",        "(12,6)",         "(14,5,2,5)", "(24,6)",
                                                   "(6,6)",    "(14,5,2,5,2,5)", "(20,4,8,4)", "(2,4)",
                                                   "(6,4,2,4,2,4)", "(3,9)"};

// Point types (filled circle, square, triangle, diamond, ...) in plot order.
constexpr std::array<int, 8> kPointTypes{7, 5, 9, 13, 11, 6, 4, 8};

// gnuplot strings are single-quoted; a quote inside is doubled.
std::string quoted(const std::string& text) {
  std::string out = "'";
  for (char c : text) out += (c == '\'') ? std::string("''") : std::string(1, c);
  return out + "'";
}

std::string colour_text(std::uint32_t rgb) { return fmt::format("'#{:06X}'", rgb); }

// The "with ..." clause of the series at `position` in the plot (or at its style_slot),
// drawn in `rgb`; hatched bars draw their hatch in `hatch_rgb`.
std::string style_clause(const PlotSeries& series, std::size_t position, std::uint32_t rgb, std::uint32_t hatch_rgb) {
  const std::size_t index = series.style_slot >= 0 ? static_cast<std::size_t>(series.style_slot) : position;
  const std::string lc = "lc rgb " + colour_text(rgb);
  const std::string dt = series.dash_type > 0 ? fmt::format("dt {}", series.dash_type)
                                              : fmt::format("dt {}", kDashes[index % kDashes.size()]);
  const int pt = kPointTypes[index % kPointTypes.size()];
  const auto ps = [&](double fallback) { return series.point_size > 0 ? series.point_size : fallback; };
  switch (series.style) {
    case PlotStyle::kLines: return fmt::format("lines lw 2 {} {}", dt, lc);
    case PlotStyle::kLinesPoints: return fmt::format("linespoints lw 2 {} pt {} ps {} {}", dt, pt, ps(1.0), lc);
    case PlotStyle::kPoints: return fmt::format("points pt {} ps {} {}", pt, ps(0.7), lc);
    case PlotStyle::kSteps: return fmt::format("steps lw 2 {} {}", dt, lc);
    case PlotStyle::kBoxes: return fmt::format("boxes fs solid 0.5 {}", lc);
    case PlotStyle::kBars: break;
  }
  // Bars: the light and dark tints of a variant are hatched in the variant's
  // own colour (a hatch of a light tint is too faint), so the bar names the
  // variant by its colour and the condition by its fill.
  if (series.shade == PlotShade::kBase) return fmt::format("histograms fs solid 0.9 border lc rgb '#333333' {}", lc);
  return fmt::format("histograms fs pattern {} border lc rgb {} lc rgb {}", series.shade == PlotShade::kLight ? 4 : 5,
                     colour_text(hatch_rgb), colour_text(hatch_rgb));
}

// The colour of every series: the table's (tinted), else a spare one.
std::vector<std::uint32_t> series_colours(const PlotSpec& spec, const std::filesystem::path& png) {
  std::vector<std::uint32_t> colours;
  std::vector<std::size_t> unknown;
  for (std::size_t s = 0; s < spec.series.size(); ++s) {
    const PlotSeries& series = spec.series[s];
    const auto rgb = variant_rgb(series.variant.empty() ? series.title : series.variant);
    colours.push_back(rgb ? shaded_rgb(*rgb, series.shade) : 0);
    if (!rgb) unknown.push_back(s);
  }
  std::size_t spare = 0;
  for (std::size_t s : unknown) {
    while (spare < kSpareColours.size() &&
           std::find(colours.begin(), colours.end(), kSpareColours[spare]) != colours.end())
      ++spare;
    colours[s] = spare < kSpareColours.size() ? kSpareColours[spare++]
                                              : shaded_rgb(kSpareColours[s % kSpareColours.size()], PlotShade::kDark);
  }
  for (std::size_t a = 0; a < colours.size(); ++a)
    for (std::size_t b = a + 1; b < colours.size(); ++b)
      if (colours[a] == colours[b])
        precondition_failed("write_plot_png: series '{}' and '{}' of '{}' would share colour #{:06X}; give them "
                            "different variants or shades",
                            spec.series[a].title, spec.series[b].title, png.string(), colours[a]);
  return colours;
}

// Width of the legend in pixels at 11 pt Sans: text, line sample and box.
int legend_width_px(const PlotSpec& spec) {
  std::size_t longest = 0;
  for (const PlotSeries& s : spec.series) longest = std::max(longest, s.title.size());
  return static_cast<int>(std::lround(7.5 * static_cast<double>(longest))) + 90;
}

const char* key_position(LegendPlace place) {
  switch (place) {
    case LegendPlace::kTopLeft: return "inside left top";
    case LegendPlace::kTopRight: return "inside right top";
    case LegendPlace::kBottomLeft: return "inside left bottom";
    case LegendPlace::kBottomRight: return "inside right bottom";
    case LegendPlace::kBeside: return "outside right top";
    case LegendPlace::kAbove: return "tmargin center horizontal";
    case LegendPlace::kNone: break;
  }
  return "inside right top";
}

}  // namespace

std::optional<std::uint32_t> variant_rgb(std::string_view variant) {
  for (const VariantColour& v : kPalette)
    if (v.variant == variant) return v.rgb;
  return std::nullopt;
}

std::uint32_t shaded_rgb(std::uint32_t rgb, PlotShade shade) {
  if (shade == PlotShade::kBase) return rgb;
  const double mix = 0.35;
  const double target = shade == PlotShade::kLight ? 255.0 : 0.0;
  std::uint32_t out = 0;
  for (int shift : {16, 8, 0}) {
    const double c = static_cast<double>((rgb >> shift) & 0xFF);
    out |= static_cast<std::uint32_t>(std::lround(c + (target - c) * mix)) << shift;
  }
  return out;
}

namespace {

// A grid cell that holds only the key of spec's series: no border, ticks or
// data (each series is plotted as NaN, which draws nothing but its key entry).
void emit_legend_panel(std::ostringstream& script, const PlotSpec& spec, const std::vector<std::uint32_t>& colours) {
  script << "unset border\nunset xtics\nunset ytics\nunset grid\nunset xlabel\nunset ylabel\nunset logscale\n";
  script << "set title " << quoted(spec.title) << " noenhanced\n";
  script << "set xrange [0:1]\nset yrange [0:1]\nunset rmargin\nset size noratio\n";
  script << "set key inside center center noenhanced box samplen 4 spacing 1.4 width 2\n";
  script << "plot ";
  for (std::size_t s = 0; s < spec.series.size(); ++s) {
    PlotSeries series = spec.series[s];
    if (series.style == PlotStyle::kBars) series.style = PlotStyle::kBoxes;
    script << (s ? ", " : "") << "NaN with " << style_clause(series, s, colours[s], colours[s]) << " title "
           << quoted(series.title);
  }
  script << "\n";
}

// The gnuplot commands of one plot, its data blocks named $<prefix><series>.
// Everything an earlier panel of a multiplot may have set is set again.
// `canvas_width`: the width the plot is drawn in (for a legend beside it).
void emit_plot(std::ostringstream& script, const PlotSpec& spec, const std::string& prefix, int canvas_width,
               const std::filesystem::path& png) {
  if (spec.series.empty()) precondition_failed("write_plot_png: no series to plot for '{}'", png.string());
  bool bars = false;
  for (const PlotSeries& series : spec.series) {
    if (series.style == PlotStyle::kBars) {
      bars = true;
      if (series.y.size() != spec.categories.size())
        precondition_failed("write_plot_png: bar series '{}' has {} values for {} categories", series.title,
                            series.y.size(), spec.categories.size());
    } else if (series.x.size() != series.y.size() && !spec.legend_only) {
      precondition_failed("write_plot_png: series '{}' has {} x and {} y values", series.title, series.x.size(),
                          series.y.size());
    }
  }
  const std::vector<std::uint32_t> colours = series_colours(spec, png);
  const bool beside = spec.legend == LegendPlace::kBeside && !spec.key_inside;
  if (spec.legend_only) {
    emit_legend_panel(script, spec, colours);
    return;
  }
  script << "set border\nset xtics\nset ytics\n";  // a legend panel before this one unset them
  script << "set title " << quoted(spec.title) << " noenhanced\n";
  script << "set xlabel " << quoted(spec.x_label) << " noenhanced\n";
  script << "set ylabel " << quoted(spec.y_label) << " noenhanced\n";
  script << (bars ? "set grid ytics\n" : "set grid\n");
  const LegendPlace place = (beside || spec.legend != LegendPlace::kBeside) ? spec.legend : LegendPlace::kTopRight;
  // `width 2`: gnuplot's estimate of the text width at a grid's smaller
  // font falls short, and a long entry ran out of the box.
  if (place == LegendPlace::kNone)
    script << "unset key\n";
  else
    script << "set key " << key_position(place) << " noenhanced box opaque samplen 4 spacing 1.15"
           << (beside ? "" : " width 2") << "\n";
  // A legend beside the data gets its own strip of canvas: the data area
  // ends where it would end without a legend.
  if (beside) script << "set rmargin at screen " << (spec.width_px - 30.0) / canvas_width << "\n";
  else script << "unset rmargin\n";
  script << (spec.log_x ? "set logscale x\n" : "unset logscale x\n");
  script << (spec.log_y ? "set logscale y\n" : "unset logscale y\n");
  script << (spec.equal_axes ? "set size ratio -1\n" : "set size noratio\n");
  if (spec.x_range) script << "set xrange [" << spec.x_range->first << ":" << spec.x_range->second << "]\n";
  else script << "set autoscale x\n";
  if (spec.y_range) script << "set yrange [" << spec.y_range->first << ":" << spec.y_range->second << "]\n";
  else script << "set autoscale y\n";
  if (bars) {
    script << "set style data histograms\nset style histogram clustered gap 1\nset boxwidth 0.9 relative\n";
    if (!spec.y_range && !spec.log_y) script << "set yrange [0:*]\n";
  }
  script.precision(9);
  for (std::size_t s = 0; s < spec.series.size(); ++s) {
    const PlotSeries& series = spec.series[s];
    script << "$" << prefix << s << " << EOD\n";
    if (series.style == PlotStyle::kBars) {
      // Category names are data strings: double quotes, none inside.
      for (std::size_t i = 0; i < series.y.size(); ++i) {
        std::string name = spec.categories[i];
        std::replace(name.begin(), name.end(), '"', '\'');
        script << '"' << name << "\" " << (std::isfinite(series.y[i]) ? series.y[i] : 0.0) << "\n";
      }
    } else {
      for (std::size_t i = 0; i < series.x.size(); ++i)
        if (std::isfinite(series.x[i]) && std::isfinite(series.y[i]))
          script << series.x[i] << " " << series.y[i] << "\n";
    }
    script << "EOD\n";
  }
  script << "plot ";
  bool first_bars = true;
  for (std::size_t s = 0; s < spec.series.size(); ++s) {
    const PlotSeries& series = spec.series[s];
    std::string columns = "1:2";
    if (series.style == PlotStyle::kBars) {
      columns = first_bars ? "2:xtic(1)" : "2";
      first_bars = false;
    }
    const auto base = variant_rgb(series.variant.empty() ? series.title : series.variant);
    script << (s ? ", " : "") << "$" << prefix << s << " using " << columns << " with "
           << style_clause(series, s, colours[s], base.value_or(colours[s])) << " title " << quoted(series.title);
  }
  script << "\n";
}

// Runs gnuplot with `text` on stdin and its stderr captured in a file, so a
// failure message can be passed on to the user.
void run_gnuplot(const std::string& text, const std::filesystem::path& png) {
  char err_template[] = "/tmp/facestream-gnuplot-XXXXXX";
  const int err_fd = mkstemp(err_template);
  if (err_fd < 0) fail(ErrorCode::kIo, "cannot create a temporary file for gnuplot's output");
  close(err_fd);
  const std::string command = std::string("gnuplot 2>") + err_template;
  FILE* pipe = popen(command.c_str(), "w");
  if (pipe == nullptr) fail(ErrorCode::kIo, "cannot run gnuplot to draw {}", png.string());
  std::fwrite(text.data(), 1, text.size(), pipe);
  const int status = pclose(pipe);
  std::ifstream err_in(err_template);
  std::string err((std::istreambuf_iterator<char>(err_in)), std::istreambuf_iterator<char>());
  std::remove(err_template);
  if (status != 0 || !std::filesystem::exists(png)) {
    if (WIFEXITED(status) && WEXITSTATUS(status) == 127)
      fail(ErrorCode::kIo, "gnuplot not found (install Debian package gnuplot-nox) to draw {}", png.string());
    fail(ErrorCode::kIo, "gnuplot failed to draw {}: {}", png.string(), err.empty() ? "no output" : err);
  }
}

}  // namespace

void write_plot_png(const PlotSpec& spec, const std::filesystem::path& png) {
  const bool beside = spec.legend == LegendPlace::kBeside && !spec.key_inside;
  const int canvas_width = spec.width_px + (beside ? legend_width_px(spec) : 0);
  std::ostringstream script;
  script << "set terminal pngcairo size " << canvas_width << "," << spec.height_px << " enhanced font 'Sans,11'\n";
  script << "set output " << quoted(png.string()) << "\n";
  emit_plot(script, spec, "d", canvas_width, png);
  run_gnuplot(script.str(), png);
}

void write_plot_grid_png(const std::vector<PlotSpec>& panels, int columns, int width_px, int height_px,
                         const std::filesystem::path& png) {
  if (panels.empty() || columns < 1)
    precondition_failed("write_plot_grid_png: {} panels in {} columns for '{}'", panels.size(), columns, png.string());
  const int rows = (static_cast<int>(panels.size()) + columns - 1) / columns;
  std::ostringstream script;
  script << "set terminal pngcairo size " << width_px << "," << height_px << " enhanced font 'Sans,10'\n";
  script << "set output " << quoted(png.string()) << "\n";
  script << "set multiplot layout " << rows << "," << columns << "\n";
  for (std::size_t i = 0; i < panels.size(); ++i) {
    PlotSpec panel = panels[i];
    panel.key_inside = true;  // a panel has no canvas of its own to widen
    emit_plot(script, panel, fmt::format("p{}d", i), width_px / columns, png);
  }
  script << "unset multiplot\n";
  run_gnuplot(script.str(), png);
}

void write_heatmap_grid_png(const std::vector<HeatMapSpec>& panels, int columns, int width_px, int height_px,
                            const std::filesystem::path& png) {
  if (panels.empty() || columns < 1)
    precondition_failed("write_heatmap_grid_png: {} panels in {} columns for '{}'", panels.size(), columns, png.string());
  const int rows = (static_cast<int>(panels.size()) + columns - 1) / columns;
  std::ostringstream script;
  script.precision(9);
  script << "set terminal pngcairo size " << width_px << "," << height_px << " enhanced font 'Sans,10'\n";
  script << "set output " << quoted(png.string()) << "\n";
  // Viridis-like ramp (dark blue → green → yellow): ordered in lightness, so
  // it reads in greyscale and for colour-blind readers.
  script << "set palette defined (0 '#440154', 1 '#3B528B', 2 '#21908C', 3 '#5DC863', 4 '#FDE725')\n";
  script << "set datafile missing 'nan'\n";
  script << "set multiplot layout " << rows << "," << columns << "\n";
  for (std::size_t p = 0; p < panels.size(); ++p) {
    const HeatMapSpec& h = panels[p];
    if (h.x.empty() || h.y.empty() || h.values.size() != h.x.size() * h.y.size())
      precondition_failed("write_heatmap_grid_png: panel '{}' has {} values for a {} x {} grid", h.title, h.values.size(),
                          h.x.size(), h.y.size());
    if (!(h.value_range.second > h.value_range.first))
      precondition_failed("write_heatmap_grid_png: panel '{}' has an empty value range", h.title);
    script << "set title " << quoted(h.title) << " noenhanced\n";
    script << "set xlabel " << quoted(h.x_label) << " noenhanced\n";
    script << "set ylabel " << quoted(h.y_label) << " noenhanced\n";
    script << "set cblabel " << quoted(h.value_label) << " noenhanced\n";
    script << "set cbrange [" << h.value_range.first << ":" << h.value_range.second << "]\n";
    script << "unset key\nunset grid\nset size noratio\nunset logscale\n";
    // Ticks on the cell centres; the ranges end half a cell beyond them.
    const auto half = [](const std::vector<double>& c) { return c.size() > 1 ? 0.5 * (c[1] - c[0]) : 0.5; };
    script << "set xrange [" << h.x.front() - half(h.x) << ":" << h.x.back() + half(h.x) << "]\n";
    script << "set yrange [" << h.y.front() - half(h.y) << ":" << h.y.back() + half(h.y) << "]\n";
    script << "set xtics (";
    for (std::size_t i = 0; i < h.x.size(); ++i) script << (i ? ", " : "") << h.x[i];
    script << ")\nset ytics (";
    for (std::size_t i = 0; i < h.y.size(); ++i) script << (i ? ", " : "") << h.y[i];
    script << ")\n";
    script << "$h" << p << " << EOD\n";
    for (std::size_t iy = 0; iy < h.y.size(); ++iy) {
      for (std::size_t ix = 0; ix < h.x.size(); ++ix) {
        const double v = h.values[iy * h.x.size() + ix];
        script << h.x[ix] << " " << h.y[iy] << " " << (std::isfinite(v) ? fmt::format("{}", v) : std::string("nan")) << "\n";
      }
      script << "\n";  // gnuplot's image style reads a grid as blank-line separated scans
    }
    script << "EOD\n";
    // The printed value is black on the light end of the ramp, white on the dark.
    const double mid = 0.5 * (h.value_range.first + h.value_range.second);
    script << "plot $h" << p << " using 1:2:3 with image, $h" << p << " using 1:2:(sprintf(" << quoted(h.value_format)
           << ", $3)):($3 > " << mid << " ? 0 : 16777215) with labels font 'Sans,8' tc rgb variable\n";
  }
  script << "unset multiplot\n";
  run_gnuplot(script.str(), png);
}

}  // namespace facestream
