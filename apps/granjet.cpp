// The `granjet` command line (SPEC §11): parses arguments into a Config and
// hands it to the engine; nothing else lives here.
#include <malloc.h>
#include <omp.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <cstdlib>
#include <filesystem>
#include <iomanip>
#include <iostream>
#include <optional>
#include <string>
#include <vector>

#include "engine/config.hpp"
#include "engine/cpu_identity.hpp"
#include "engine/derived.hpp"
#include "engine/ensemble.hpp"
#include "engine/errors.hpp"
#include "engine/report.hpp"
#include "engine/runner.hpp"
#include "engine/simulation.hpp"
#include "engine/target.hpp"

namespace {

using namespace granjet;

struct ConfigArgs {
  std::string config_file;
  std::string preset = "rheology";
  std::vector<std::string> sets;
  std::optional<int> threads;
};

void add_config_options(CLI::App* app, ConfigArgs& a) {
  app->add_option("config", a.config_file, "TOML configuration file (SPEC §11 keys)");
  app->add_option("--preset", a.preset, "base preset: rheology (default), cone or sheet");
  app->add_option("--set", a.sets, "override one key, section.key=value (repeatable, applied in order)");
  app->add_option("--threads", a.threads, "OpenMP threads (overrides run.threads)");
}

Config resolve_config(const ConfigArgs& a) {
  ConfigBuilder b;
  b.preset(a.preset);
  if (!a.config_file.empty()) b.file(a.config_file);
  for (const auto& s : a.sets) b.set(s);
  if (a.threads) b.set("run.threads=" + std::to_string(*a.threads));
  return b.resolve();
}

std::string plot_script() {
  namespace fs = std::filesystem;
  std::error_code ec;
  const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  const fs::path candidates[] = {exe.parent_path() / "../share/granjet/granjet_plot.py",
                                 fs::path(GRANJET_SOURCE_DIR) / "apps/granjet_plot.py"};
  for (const fs::path& p : candidates)
    if (fs::exists(p, ec)) return p.string();
  return {};
}

std::string cpu_text() {
  const CpuIdentity c = read_cpu_identity();
  return (c.model_name.empty() ? std::string("unknown") : c.model_name) + " (family " + std::to_string(c.family) +
         ", model " + std::to_string(c.model) + ")";
}

int cmd_info(const ConfigArgs& a) {
  const Config cfg = resolve_config(a);
  const Derived d = derive(cfg);
  std::cout << "granjet " << GRANJET_VERSION << "\n"
            << "SIMD kernels  ";
  for (auto k : available_kernel_paths()) std::cout << kernel_path_name(k) << " ";
  std::cout << "(auto = " << kernel_path_name(available_kernel_paths().front()) << ", xsimd default "
            << xsimd::default_arch::name() << ")\n"
            << "threads       " << (cfg.run.threads > 0 ? int(cfg.run.threads) : omp_get_num_procs())
            << " (of " << omp_get_num_procs() << " cores)\n"
            << "OpenMP        " << GRANJET_OPENMP_RUNTIME_NAME << "\n"
            << "cpu           " << cpu_text() << "\n"
            << std::setprecision(6) << "preset        " << cfg.preset << "\n"
            << "config_hash   " << config_hash(cfg) << "\n"
            << "e             " << d.contact.e << "   (restitution, from k_n, eta_n)\n"
            << "t_c           " << d.contact.t_c << "   (contact time)\n"
            << "dt            " << d.contact.dt << "\n"
            << "e_eff         " << d.contact.e_eff << "   (restitution used by the analysis)\n"
            << "R_tar, R_jet  " << d.R_tar << ", " << d.R_jet << "\n"
            << "wall sites    " << build_target(cfg.target.diameter).r0.size() << "\n"
            << "R_out, z_min  " << d.R_out << ", " << d.z_min << "\n"
            << "jet           " << cfg.jet.grains << " grains in " << d.jet.layers << " fcc layers ("
            << d.jet.sites << " sites), z = " << d.jet.z_start << " .. " << d.jet.z_top << "\n"
            << "t_max, steps  " << d.t_max << ", " << d.steps << "\n"
            << "window        " << d.window_start << " .. " << d.window_end
            << (d.window_end > d.window_start ? "" : " (empty)") << "\n"
            << "mesh          dz = " << d.dz << ", dr = " << d.dr << ", bins = " << cfg.analysis.bins << "\n";
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  // Freed blocks stay in the heap for the next checkpoint. By default glibc
  // maps each block over 128 KB afresh and unmaps it when freed, and this
  // VM's page faults made half of a checkpoint's time: a 20,000-grain
  // checkpoint took 43-76 ms, 15-35 ms once its buffers were reused
  // (perf/STEP.md, ninth session). A run's memory then stays at its peak,
  // which its state needs anyway.
  mallopt(M_MMAP_THRESHOLD, 256 << 20);
  mallopt(M_TRIM_THRESHOLD, 1 << 30);
  CLI::App app{"granjet: discrete-element engine for granular jet impact (Sano & Hayakawa)"};
  app.require_subcommand(1);

  ConfigArgs run_args;
  std::string output, initial, initial_group = "/final";
  bool overwrite = false, quiet = false, no_table = false;
  auto* run = app.add_subcommand("run", "run one jet impact and write its HDF5 file");
  add_config_options(run, run_args);
  run->add_option("--initial", initial, "start from the grains of a snapshot (HDF5)");
  run->add_option("--initial-group", initial_group, "group of --initial to read (default /final)");
  run->add_option("--output", output, "run file (default: output.file)");
  run->add_flag("--overwrite", overwrite, "replace an existing output and start afresh");
  run->add_flag("--quiet", quiet, "no progress and no summary");
  run->add_flag("--no-table", no_table, "no near-wall table after the summary (ensembles)");

  EnsembleOptions ens;
  auto* ensemble = app.add_subcommand("ensemble", "run a sweep of runs (resumable), under mpirun or as a job array");
  ensemble->add_option("sweep", ens.sweep_file, "sweep file (TOML, SPEC §11)")->required();
  ensemble->add_option("--jobs", ens.jobs, "runs at a time (default: fill the cores)");
  ensemble->add_option("--threads-per-run", ens.threads_per_run, "OpenMP threads of each run (default 1)");
  ensemble->add_option("--output", ens.output_dir, "output directory (default: the sweep file's name)");
  ensemble->add_option("--array-index", ens.array_index, "this task's index (default from SLURM_ARRAY_TASK_ID)");
  ensemble->add_option("--array-count", ens.array_count, "number of tasks (default SLURM_ARRAY_TASK_COUNT)");
  ensemble->add_flag("--merge", ens.merge, "write combined.h5 from the runs; exit 1 listing missing ones");
  ensemble->add_flag("--dry-run", ens.dry_run, "list the runs and their state, run nothing");
  ensemble->add_flag("--quiet", ens.quiet, "no progress");

  ConfigArgs info_args;
  auto* info = app.add_subcommand("info", "version, SIMD target, threads and derived constants");
  add_config_options(info, info_args);

  std::vector<std::string> files;
  auto* analyse = app.add_subcommand("analyse", "print the near-wall tables and mu*(I) fits of run or combined files");
  analyse->add_option("files", files, "run files and combined.h5 files")->required();

  std::vector<std::string> plot_files;
  std::string plot_dir;
  auto* plot = app.add_subcommand("plot", "write PNG figures (Figs. 1-4) of run or combined files");
  plot->add_option("files", plot_files, "run files and combined.h5 files")->required();
  plot->add_option("--output", plot_dir, "directory for the PNGs")->required();

  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    app.exit(e);
    return 2;  // bad input (SPEC §11)
  }

  try {
    if (*run) {
      RunRequest req;
      req.cfg = resolve_config(run_args);
      req.output = output.empty() ? req.cfg.output.file : output;
      req.cfg.output.file = req.output;
      if (!initial.empty()) req.initial = initial;
      req.initial_group = initial_group;
      req.overwrite = overwrite;
      req.quiet = quiet;
      const RunResult r = run_simulation(req, std::cout, std::cerr);
      if (r.exit_code == 0 && !quiet && !no_table) {
        std::cout << "\n";
        analyse_files({req.output}, std::cout, std::cerr);
      }
      return r.exit_code;
    }
    if (*info) return cmd_info(info_args);
    if (*ensemble) {
      std::error_code ec;
      ens.self_exe = std::filesystem::read_symlink("/proc/self/exe", ec).string();
      return run_ensemble(ens, std::cout, std::cerr);
    }
    if (*analyse) return analyse_files(files, std::cout, std::cerr);
    if (*plot) {
      const std::string script = plot_script();
      if (script.empty()) {
        std::cerr << "granjet plot: cannot find granjet_plot.py beside the installation\n";
        return 1;
      }
      std::vector<std::string> args = {"/usr/bin/python3", script, "--output", plot_dir};
      args.insert(args.end(), plot_files.begin(), plot_files.end());
      std::vector<char*> cargs;
      for (auto& s : args) cargs.push_back(s.data());
      cargs.push_back(nullptr);
      ::execv(cargs[0], cargs.data());
      std::cerr << "granjet plot: cannot run /usr/bin/python3 (install python3-matplotlib python3-h5py)\n";
      return 1;
    }
  } catch (const BadInput& e) {
    for (const auto& m : e.messages()) std::cerr << "granjet: error: " << m << "\n";
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "granjet: error: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
