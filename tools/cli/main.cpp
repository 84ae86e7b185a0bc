// The rmorph command line (DESIGN.md §6): parses the arguments and runs the chosen command.
#include <cstdio>
#include <iostream>

#include "commands.hpp"
#include "rmorph/io/model_file.hpp"

namespace rmorph::cli {

int fail(const Status& status) {
  std::fprintf(stderr, "rmorph: %s\n", status.message().c_str());
  return 1;
}

int usage_error(const CLI::App& command, const std::string& message) {
  std::cerr << "rmorph: " << message << "\n\n" << command.help();
  return 2;
}

void add_targets_option(CLI::App* command, std::string* out) {
  command->add_option("--targets", *out,
                      "model morph targets: compact (default: 16-bit quantized, meshopt-compressed), int16, float32")
      ->check(CLI::IsMember({"compact", "int16", "float32"}));
}

int target_storage(const std::string& value) {
  if (value == "float32") return static_cast<int>(io::TargetStorage::kFloat32);
  if (value == "int16") return static_cast<int>(io::TargetStorage::kInt16);
  return static_cast<int>(io::TargetStorage::kCompact);
}

}  // namespace rmorph::cli

int main(int argc, char** argv) {
  CLI::App app{"rmorph: regularized 3D morphable models (Basso, Vetter, Blanz)"};
  app.require_subcommand(1);
  rmorph::cli::Commands commands;
  rmorph::cli::add_info(app, commands);
  rmorph::cli::add_default_model(app, commands);
  rmorph::cli::add_synth(app, commands);
  rmorph::cli::add_build(app, commands);
  rmorph::cli::add_fit(app, commands);
  rmorph::cli::add_correspond(app, commands);
  rmorph::cli::add_convert(app, commands);
  rmorph::cli::add_train(app, commands);
  rmorph::cli::add_eval(app, commands);
  rmorph::cli::add_import(app, commands);
  rmorph::cli::add_export(app, commands);
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    // Bad arguments: the error and the usage of the (sub)command, exit 2.
    const CLI::App* failing = app.get_subcommands().empty() ? &app : app.get_subcommands().front();
    return rmorph::cli::usage_error(*failing, e.what());
  }
  for (const auto& command : commands) {
    if (command.app->parsed()) return command.run();
  }
  return 2;
}
