// `fewha config`: print (--dump), list (--list) or check (--check) configurations, or print the
// keys' registration as the Markdown tables of docs/configuration.md (--keys-markdown).
#include <cstdio>
#include <memory>
#include <string>

#include "apps/fewha/commands.hpp"
#include "core/config.hpp"
#include "core/config_keys.hpp"
#include "core/memory_estimate.hpp"
#include "core/system.hpp"

namespace fewha::cli {

namespace {

struct ConfigOptions {
  std::string config = "maory";
  bool dump = false;
  bool list = false;
  bool check = false;
  bool keys_markdown = false;
};

// One line per shipped configuration, summarised from its loaded values (not a fixed text).
int list_shipped() {
  for (const std::string& name : shipped_config_names()) {
    const Config cfg = load_config(name);
    std::printf("%-10s D = %g m, %d x %d subapertures, %d LGS + %d NGS (NGS %d x %d), "
                "%zu layers\n",
                name.c_str(), cfg.telescope.diameter, cfg.telescope.n_sub, cfg.telescope.n_sub,
                cfg.lgs.count, cfg.ngs.count, cfg.ngs.n_sub, cfg.ngs.n_sub, cfg.layers.size());
  }
  return 0;
}

}  // namespace

Runner register_config_command(CLI::App& app) {
  auto options = std::make_shared<ConfigOptions>();
  app.add_option("-c,--config", options->config,
                 "Shipped configuration name or TOML file (default: maory)");
  CLI::Option* dump = app.add_flag("--dump", options->dump,
                                   "Print the effective configuration as TOML");
  CLI::Option* list = app.add_flag("--list", options->list, "List the shipped configurations");
  CLI::Option* check =
      app.add_flag("--check", options->check,
                   "Validate the configuration and run the cheap set-up checks (geometry, active "
                   "subapertures, footprints, memory estimate); print 'ok: NAME'");
  CLI::Option* keys = app.add_flag(
      "--keys-markdown", options->keys_markdown,
      "Print every key (type, unit, default, allowed range, meaning) as the Markdown tables of "
      "docs/configuration.md, one per TOML table");
  dump->excludes(list)->excludes(check)->excludes(keys);
  list->excludes(check)->excludes(keys);
  check->excludes(keys);

  return [options]() -> int {
    if (options->list) return list_shipped();
    if (options->keys_markdown) {
      for (const ConfigTable& t : config_tables()) {
        const std::string name = t.name;
        std::printf("%s\n\n%s\n", name.empty()      ? "Top level"
                                   : t.array ? ("[[" + name + "]]").c_str()
                                             : ("[" + name + "]").c_str(),
                    config_keys_markdown(name).c_str());
      }
      return 0;
    }
    if (options->check) {
      const Config cfg = load_config(options->config);  // throws ConfigError when invalid
      // The set-up checks that need no heavy computation: the memory estimate, then the
      // geometry (active subapertures, guide-star footprints inside the layer grids, the
      // interpolation and noise plans) -- the preconditioner and the solve are not run.
      require_memory_fits(cfg);
      (void)build_system(cfg);
      std::printf("ok: %s\n", cfg.name.c_str());
      return 0;
    }
    if (options->dump) {
      std::fputs(dump_toml(load_config(options->config)).c_str(), stdout);
      return 0;
    }
    std::fprintf(stderr, "fewha config: choose one of --dump, --list, --check, --keys-markdown "
                         "(see fewha config --help)\n");
    return 2;
  };
}

}  // namespace fewha::cli
