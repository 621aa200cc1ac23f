// facestream: real-time capture-to-display of 3D faces.
//
// Exit codes: 0 success, 1 a facestream::Error (bad input, missing data,
// device failure; the message says which), 2 command-line usage error,
// 3 an unexpected internal error.
#include <cstdio>
#include <exception>

#include <spdlog/spdlog.h>

#include "commands.h"
#include "facestream/core/error.h"
#include "facestream/core/exit_report.h"
#include "facestream/core/heap.h"

namespace {
// malloc arenas for the whole process. glibc's default (8 per core) lets a
// long stream open new arenas as its ~16 threads contend, each a few MiB that
// stay resident: the 30-minute soak stepped up by 2.5 MiB at minute 15 with
// 14 arenas open. Four keep malloc contention low on these thread counts.
// MALLOC_ARENA_MAX overrides.
constexpr int kHeapArenas = 4;
}  // namespace

int main(int argc, char** argv) {
  using namespace facestream;
  limit_heap_arenas(kHeapArenas);  // before any thread allocates
  CLI::App app{"facestream: real-time capture-to-display of 3D faces (Kim et al., ETRI J. 2012, as a streaming system)"};
  app.set_version_flag("--version", "facestream 0.1.0");
  app.require_subcommand(1);
  cli::GlobalOptions global;
  app.add_option("--data", global.data_dir,
                 "Data root (default: $FACESTREAM_DATA, else ../shared/data beside the project)");
  app.add_option("--log-level", global.log_level, "trace, debug, info, warn, error or off")
      ->check(CLI::IsMember({"trace", "debug", "info", "warn", "error", "off"}));
  app.parse_complete_callback([&] { spdlog::set_level(spdlog::level::from_str(global.log_level)); });

  // Registration order is the order in `facestream --help`.
  cli::add_info_command(app, global);
  cli::add_sample_command(app, global);
  cli::add_aam_command(app, global);
  // `bench` groups the benchmarks (bench render, bench pipeline, ...).
  CLI::App* bench = app.add_subcommand("bench", "Benchmarks that write JSON reports and PNG plots");
  bench->require_subcommand(1);
  cli::add_render_commands(app, *bench, global);
  cli::add_replay_command(app, global);
  cli::add_rig_command(app, global);
  cli::add_calibrate_command(app, global);
  cli::add_cameras_command(app, global);
  cli::add_record_command(app, global);
  cli::add_send_command(app, global);
  cli::add_simplify_command(app, global);
  cli::add_eval_command(app, global);
  cli::add_run_command(app, global);
  cli::add_avatar_command(app, global);
  cli::add_bench_pipeline_command(*bench, global);
  cli::add_bench_network_command(*bench, global);

  spdlog::set_pattern("[%H:%M:%S.%e] [%^%l%$] %v");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (...) {
    const ExitReport report = report_current_exception();
    if (report.internal) spdlog::critical("internal error: {}", report.message);
    else spdlog::error("{}", report.message);
    return report.exit_status;
  }
  return 0;
}
