// The facestream command-line interface: one function per subcommand, each in
// its own cmd_<name>.cpp, registered from main.cpp. A command parses its own
// options (CLI11) and calls library code; it holds no algorithm of its own.
#pragma once

#include <filesystem>
#include <optional>
#include <string>

#include <CLI/CLI.hpp>

#include "facestream/core/data_root.h"

namespace facestream::cli {

/// Options shared by every subcommand (set on the top-level app).
struct GlobalOptions {
  std::optional<std::filesystem::path> data_dir;  ///< --data
  std::string log_level = "info";                 ///< --log-level
  DataRoot data_root() const { return resolve_data_root(data_dir); }
};

void add_info_command(CLI::App& app, const GlobalOptions& global);
void add_sample_command(CLI::App& app, const GlobalOptions& global);
/// aam train | fit | eval (stages/aam, configs/aam.yaml).
void add_aam_command(CLI::App& app, const GlobalOptions& global);
/// render, view (top level) and `bench render` (under the `bench` parent).
void add_render_commands(CLI::App& app, CLI::App& bench, const GlobalOptions& global);
void add_replay_command(CLI::App& app, const GlobalOptions& global);
/// rig CONFIG --out DIR: the virtual capture rig (replay/RIG.md).
void add_rig_command(CLI::App& app, const GlobalOptions& global);
/// calibrate CONFIG --out FILE.yaml: rig intrinsics and extrinsics from board views (capture/rig_calibration.h).
void add_calibrate_command(CLI::App& app, const GlobalOptions& global);
void add_cameras_command(CLI::App& app, const GlobalOptions& global);
/// record CONFIG --out DIR: live cameras into a sequence (facestream/capture/live_recorder.h).
void add_record_command(CLI::App& app, const GlobalOptions& global);
/// send CONFIG: this host's cameras as RTP streams (facestream/network/rtp_camera.h).
void add_send_command(CLI::App& app, const GlobalOptions& global);
void add_simplify_command(CLI::App& app, const GlobalOptions& global);
void add_eval_command(CLI::App& app, const GlobalOptions& global);
/// `eval sampling` (issue 26), registered under the `eval` command.
void add_eval_sampling_command(CLI::App& eval, const GlobalOptions& global);
/// `eval illumination` (issue 25): the hard-light benchmark, under `eval`.
void add_eval_illumination_command(CLI::App& eval, const GlobalOptions& global);
/// run CONFIG: the streaming pipeline (facestream/runtime/streaming_pipeline.h).
void add_run_command(CLI::App& app, const GlobalOptions& global);
/// avatar CONFIG: the pipeline in avatar mode (pipeline.avatar.enabled).
void add_avatar_command(CLI::App& app, const GlobalOptions& global);
/// bench pipeline: throughput and latency of the streaming pipeline (under `bench`).
void add_bench_pipeline_command(CLI::App& bench, const GlobalOptions& global);
/// bench network: remote cameras over veth against local replay (under `bench`).
void add_bench_network_command(CLI::App& bench, const GlobalOptions& global);

}  // namespace facestream::cli
