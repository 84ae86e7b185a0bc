// The rmorph CLI's commands. Each command file adds its subcommand to the app and registers what runs
// it; main() parses and runs the one chosen. Exit codes (DESIGN.md §6): 0 success, 1 bad input (one line
// on stderr naming the problem, see fail()), 2 bad arguments (the usage on stderr).
#pragma once

#include <CLI/CLI.hpp>
#include <functional>
#include <string>
#include <vector>

#include "rmorph/common/status.hpp"

namespace rmorph::cli {

struct Command {
  CLI::App* app;             ///< the subcommand
  std::function<int()> run;  ///< called when it was parsed; returns the exit code
};
using Commands = std::vector<Command>;

/// `--targets float32|int16|compact` (default compact): how a model GLB stores its morph targets
/// (io::TargetStorage). Adds the option to `command`, writing into `*out`.
void add_targets_option(CLI::App* command, std::string* out);
/// The io::TargetStorage of a `--targets` value (validated by the option).
int target_storage(const std::string& value);

/// Prints "rmorph: <message>" on stderr and returns 1 (bad input).
int fail(const Status& status);
/// Bad arguments found after parsing: prints "rmorph: <message>" and the subcommand's usage on stderr and
/// returns 2, as a parse error does.
int usage_error(const CLI::App& command, const std::string& message);

void add_info(CLI::App& app, Commands& commands);           ///< rmorph info MODEL.glb [--json]
void add_default_model(CLI::App& app, Commands& commands);  ///< rmorph default-model --out MODEL.glb ...
void add_synth(CLI::App& app, Commands& commands);          ///< rmorph synth --out DIR ... (ground-truth scans)
void add_build(CLI::App& app, Commands& commands);          ///< rmorph build EXAMPLE.ply... --out MODEL.glb
void add_fit(CLI::App& app, Commands& commands);            ///< rmorph fit --model MODEL.glb SCAN --out FIT.glb
void add_correspond(CLI::App& app, Commands& commands);     ///< rmorph correspond --model MODEL.glb SCAN --out WARPED.ply
void add_convert(CLI::App& app, Commands& commands);        ///< rmorph convert IN OUT [--draco]
void add_import(CLI::App& app, Commands& commands);          ///< rmorph import MODEL.h5 --out MODEL.glb (statismo)
void add_export(CLI::App& app, Commands& commands);          ///< rmorph export --model MODEL.glb --out OUT.h5|.glb
void add_train(CLI::App& app, Commands& commands);          ///< rmorph train SCAN... --out MODEL.glb (paper sec. 4)
void add_eval(CLI::App& app, Commands& commands);           ///< rmorph eval --model MODEL.glb [--test SCAN...] [--json]

}  // namespace rmorph::cli
