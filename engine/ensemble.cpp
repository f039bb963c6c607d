// Ensembles (SPEC §11): local runs are child processes of this binary (HDF5
// is not thread-safe, and a crash must not take its neighbours down); under
// mpirun, rank 0 hands runs out one at a time to whichever rank asks.
#include "engine/ensemble.hpp"

#include <fcntl.h>
#include <omp.h>
#include <poll.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <map>
#include <ostream>
#include <set>
#include <sstream>

#include "engine/ejecta.hpp"
#include "engine/errors.hpp"
#include "engine/io_hdf5.hpp"
#include "engine/report.hpp"
#include "engine/rheology.hpp"
#include "engine/runner.hpp"

#ifdef GRANJET_HAVE_MPI
#include <mpi.h>
#endif

namespace granjet {
namespace fs = std::filesystem;
namespace {

volatile std::sig_atomic_t g_ens_signal = 0;
extern "C" void on_ens_signal(int sig) { g_ens_signal = sig; }

using Clock = std::chrono::steady_clock;

std::vector<std::string> child_args(const EnsembleOptions& opt, const Sweep& sw, const SweepRun& run,
                                    const std::string& path, int threads) {
  std::vector<std::string> a = {opt.self_exe, "run", "--preset", sw.preset};
  if (!sw.config.empty()) a.push_back(sw.config);
  for (const auto& [k, v] : run.sets) {
    a.push_back("--set");
    a.push_back(k + "=" + v);
  }
  a.insert(a.end(), {"--output", path, "--threads", std::to_string(threads), "--no-table"});
  return a;
}

struct Child {
  pid_t pid = -1;
  int fd = -1;
  std::size_t run = 0;
  std::string buffer, last_line;
  Clock::time_point start;
};

Child spawn(const std::vector<std::string>& args, std::size_t run) {
  int fds[2];
  if (pipe(fds) != 0) throw std::runtime_error("pipe() failed");
  const pid_t pid = fork();
  if (pid < 0) throw std::runtime_error("fork() failed");
  if (pid == 0) {
    // A killed ensemble takes its runs down with it; their checkpoints stay.
    prctl(PR_SET_PDEATHSIG, SIGKILL);
    dup2(fds[1], 2);
    close(fds[0]);
    close(fds[1]);
    const int devnull = open("/dev/null", O_WRONLY);
    if (devnull >= 0) dup2(devnull, 1);
    setenv("GRANJET_PROGRESS_EVERY", "1", 1);
    std::vector<char*> argv;
    for (const auto& s : args) argv.push_back(const_cast<char*>(s.c_str()));
    argv.push_back(nullptr);
    execv(argv[0], argv.data());
    _exit(127);
  }
  close(fds[1]);
  fcntl(fds[0], F_SETFL, O_NONBLOCK);
  Child c;
  c.pid = pid;
  c.fd = fds[0];
  c.run = run;
  c.start = Clock::now();
  return c;
}

void drain(Child& c) {
  char buf[4096];
  for (;;) {
    const ssize_t n = read(c.fd, buf, sizeof buf);
    if (n <= 0) break;
    c.buffer.append(buf, std::size_t(n));
  }
  // Keep the last complete line; error lines are kept whole for the report.
  std::size_t pos;
  while ((pos = c.buffer.find_first_of("\r\n")) != std::string::npos) {
    std::string line = c.buffer.substr(0, pos);
    c.buffer.erase(0, pos + 1);
    if (!line.empty()) c.last_line = line;
  }
}

std::string short_duration(double s) {
  if (!std::isfinite(s) || s < 0) return "--";
  std::ostringstream o;
  const long v = long(s + 0.5);
  if (v >= 3600) o << v / 3600 << "h" << std::setw(2) << std::setfill('0') << (v / 60) % 60 << "m";
  else if (v >= 60) o << v / 60 << "m" << std::setw(2) << std::setfill('0') << v % 60 << "s";
  else o << v << "s";
  return o.str();
}

bool run_complete(const std::string& path, const Config& cfg) {
  const auto st = read_file_status(path);
  return st && st->status == "complete" && st->config_hash == config_hash(cfg);
}

std::string run_state(const std::string& path, const Config& cfg) {
  const auto st = read_file_status(path);
  if (st) {
    if (st->config_hash != config_hash(cfg)) return "stale (another configuration)";
    return st->status;
  }
  const auto ck = read_file_status(path + ".ckpt");
  if (ck) return ck->config_hash == config_hash(cfg) ? "checkpoint" : "stale checkpoint";
  return "missing";
}

struct Outcome {
  std::vector<std::string> failed;  // run names
  int signal = 0;
};

// Runs the given runs locally, `jobs` at a time, showing their progress.
Outcome run_local(const EnsembleOptions& opt, const Sweep& sw, const std::vector<std::size_t>& todo, int jobs,
                  int threads, std::ostream& err) {
  Outcome oc;
  const bool tty = isatty(2) != 0 && !opt.quiet;
  std::vector<Child> running;
  std::size_t next = 0, done = 0;
  std::vector<double> durations;
  const auto t0 = Clock::now();
  auto last_plain = t0;
  std::size_t drawn = 0;
  auto redraw = [&](bool force) {
    if (opt.quiet) return;
    const double elapsed = std::chrono::duration<double>(Clock::now() - t0).count();
    double mean = 0;
    for (double d : durations) mean += d / double(durations.size());
    const double eta = durations.empty() ? NAN
                                         : mean * double(todo.size() - done) / double(std::max(1, jobs)) -
                                               (running.empty() ? 0.0 : 0.0);
    std::ostringstream head;
    head << "ensemble: " << done << "/" << todo.size() << " done";
    if (!oc.failed.empty()) head << " (" << oc.failed.size() << " failed)";
    head << ", " << running.size() << " running, elapsed " << short_duration(elapsed) << ", ETA "
         << short_duration(eta);
    if (tty) {
      if (drawn) err << "\033[" << drawn << "F";
      err << head.str() << "\033[K\n";
      for (const auto& c : running)
        err << "  " << sw.runs[c.run].name << ": " << c.last_line << "\033[K\n";
      err << "\033[J" << std::flush;
      drawn = running.size() + 1;
    } else if (force || std::chrono::duration<double>(Clock::now() - last_plain).count() >= 30.0) {
      err << head.str() << "\n";
      for (const auto& c : running) err << "  " << sw.runs[c.run].name << ": " << c.last_line << "\n";
      err << std::flush;
      last_plain = Clock::now();
    }
  };
  auto note = [&](const std::string& line) {
    if (opt.quiet) return;
    if (tty && drawn) {
      err << "\033[" << drawn << "F\033[J";
      drawn = 0;
    }
    err << line << "\n";
  };

  while ((next < todo.size() && !g_ens_signal) || !running.empty()) {
    while (!g_ens_signal && next < todo.size() && int(running.size()) < jobs) {
      const std::size_t r = todo[next++];
      const auto path = run_file(opt.output_dir, sw.runs[r]);
      running.push_back(spawn(child_args(opt, sw, sw.runs[r], path, threads), r));
      if (!tty) note("started " + sw.runs[r].name);
    }
    std::vector<pollfd> pfds;
    for (const auto& c : running) pfds.push_back({c.fd, POLLIN, 0});
    poll(pfds.data(), pfds.size(), 500);
    if (g_ens_signal) {
      static bool forwarded = false;
      if (!forwarded) {
        for (const auto& c : running) kill(c.pid, g_ens_signal);
        forwarded = true;
      }
    }
    for (std::size_t k = 0; k < running.size();) {
      Child& c = running[k];
      drain(c);
      int status = 0;
      const pid_t w = waitpid(c.pid, &status, WNOHANG);
      if (w == c.pid) {
        drain(c);
        close(c.fd);
        const int code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
        const double secs = std::chrono::duration<double>(Clock::now() - c.start).count();
        const std::string& name = sw.runs[c.run].name;
        if (code == 0) {
          ++done;
          durations.push_back(secs);
          note("done " + name + " (" + short_duration(secs) + ")");
        } else if (code == 130 || code == 143) {
          note("interrupted " + name + " (checkpoint kept)");
        } else {
          ++done;
          oc.failed.push_back(name);
          note("FAILED " + name + " (exit " + std::to_string(code) + "): " + c.last_line);
        }
        running.erase(running.begin() + std::ptrdiff_t(k));
      } else {
        ++k;
      }
    }
    redraw(false);
  }
  if (tty && drawn) err << "\033[" << drawn << "F\033[J";
  oc.signal = g_ens_signal;
  return oc;
}

#ifdef GRANJET_HAVE_MPI
bool under_mpi() { return std::getenv("OMPI_COMM_WORLD_SIZE") || std::getenv("PMI_SIZE"); }

// Rank 0 hands out run indices on request and runs one itself as a child;
// the other ranks run theirs in-process. Tags: 1 request, 2 assignment, 3 result.
Outcome run_mpi(const EnsembleOptions& opt, const Sweep& sw, const std::vector<std::size_t>& todo, int threads,
                std::ostream& err, int rank, int size) {
  Outcome oc;
  if (rank == 0) {
    std::size_t next = 0;
    int active_workers = size - 1;
    std::optional<Child> mine;
    std::size_t done = 0;
    while (active_workers > 0 || mine || next < todo.size()) {
      if (!mine && next < todo.size() && !g_ens_signal) {
        const std::size_t r = todo[next++];
        mine = spawn(child_args(opt, sw, sw.runs[r], run_file(opt.output_dir, sw.runs[r]), threads), r);
      }
      int flag = 0;
      MPI_Status st;
      MPI_Iprobe(MPI_ANY_SOURCE, MPI_ANY_TAG, MPI_COMM_WORLD, &flag, &st);
      if (flag) {
        long long msg[2];
        MPI_Recv(msg, 2, MPI_LONG_LONG, st.MPI_SOURCE, st.MPI_TAG, MPI_COMM_WORLD, MPI_STATUS_IGNORE);
        if (st.MPI_TAG == 3) {
          ++done;
          if (msg[1] != 0 && msg[1] != 130 && msg[1] != 143) oc.failed.push_back(sw.runs[std::size_t(msg[0])].name);
          if (!opt.quiet)
            err << "rank " << st.MPI_SOURCE << ": " << (msg[1] == 0 ? "done " : "FAILED ")
                << sw.runs[std::size_t(msg[0])].name << "\n";
        } else {
          long long assign = (next < todo.size() && !g_ens_signal) ? (long long)todo[next++] : -1;
          if (assign < 0) --active_workers;
          MPI_Send(&assign, 1, MPI_LONG_LONG, st.MPI_SOURCE, 2, MPI_COMM_WORLD);
        }
      }
      if (mine) {
        drain(*mine);
        int status = 0;
        if (waitpid(mine->pid, &status, WNOHANG) == mine->pid) {
          close(mine->fd);
          const int code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
          ++done;
          if (code != 0 && code != 130 && code != 143) oc.failed.push_back(sw.runs[mine->run].name);
          if (!opt.quiet)
            err << "rank 0: " << (code == 0 ? "done " : "FAILED ") << sw.runs[mine->run].name << " (" << done
                << "/" << todo.size() << ")\n";
          mine.reset();
        }
      }
      if (!flag) usleep(20000);
    }
  } else {
    for (;;) {
      long long req[2] = {0, 0}, assign = -1;
      MPI_Send(req, 2, MPI_LONG_LONG, 0, 1, MPI_COMM_WORLD);
      MPI_Recv(&assign, 1, MPI_LONG_LONG, 0, 2, MPI_COMM_WORLD, MPI_STATUS_IGNORE);
      if (assign < 0) break;
      const SweepRun& run = sw.runs[std::size_t(assign)];
      RunRequest rq;
      rq.cfg = run.cfg;
      rq.cfg.run.threads = threads;
      rq.output = run_file(opt.output_dir, run);
      rq.cfg.output.file = rq.output;
      rq.quiet = true;
      long long res[2] = {assign, 0};
      try {
        std::ostringstream sink;
        res[1] = run_simulation(rq, sink, err).exit_code;
      } catch (const std::exception& e) {
        err << "rank " << rank << ": " << run.name << ": " << e.what() << "\n";
        res[1] = 1;
      }
      MPI_Send(res, 2, MPI_LONG_LONG, 0, 3, MPI_COMM_WORLD);
    }
  }
  oc.signal = g_ens_signal;
  return oc;
}
#endif

}  // namespace

std::string run_file(const std::string& dir, const SweepRun& run) {
  return (fs::path(dir) / "runs" / (run.name + ".h5")).string();
}

std::vector<std::string> write_combined(const Sweep& sw, const std::string& dir, std::ostream& err) {
  std::vector<std::string> left_out;
  std::vector<RunInput> inputs;
  std::vector<std::size_t> input_run;  // sweep run of each input
  for (std::size_t r = 0; r < sw.runs.size(); ++r) {
    const auto path = run_file(dir, sw.runs[r]);
    if (!run_complete(path, sw.runs[r].cfg)) {
      left_out.push_back(sw.runs[r].name);
      continue;
    }
    auto f = h5::File::open_read(path);
    RunInput in;
    in.file = path;
    in.cfg = sw.runs[r].cfg;
    in.analysis = read_analysis(f);
    inputs.push_back(std::move(in));
    input_run.push_back(r);
  }
  const PooledRuns pooled = pool_cases(inputs);

  const std::string combined = (fs::path(dir) / "combined.h5").string();
  const std::string tmp = combined + ".tmp-" + std::to_string(getpid());
  try {
    auto f = h5::File::create(tmp);
    f.attr("granjet_version", std::string(GRANJET_VERSION));
    f.attr("schema_version", std::int64_t(1));
    f.attr("units", std::string("reduced: grain diameter d = 1, grain mass m = 1, jet speed u0 = 1; time d/u0"));
    f.attr("status", std::string("complete"));
    f.attr("failed", left_out);
    f.attr("replicate", sw.replicate);
    {
      std::ifstream in(sw.path);
      std::stringstream ss;
      ss << in.rdbuf();
      f.attr("sweep", ss.str());
    }
    auto cases = f.group("cases");
    std::map<std::string, std::string> group_of_case;
    for (const auto& c : pooled.cases) {
      const std::size_t any = !c.runs.empty() ? c.runs.front() : c.empty_runs.front();
      const SweepRun& first = sw.runs[input_run[any]];
      auto g = cases.group(first.case_name);
      group_of_case[c.name] = first.group_name;
      std::vector<std::string> names;
      std::vector<std::array<double, 3>> vs;
      std::vector<double> psi_means;
      for (std::size_t i : c.runs) names.push_back(sw.runs[input_run[i]].name);
      for (std::size_t i : c.empty_runs) names.push_back(sw.runs[input_run[i]].name);
      std::sort(names.begin(), names.end());
      g.attr("runs", names);
      g.attr("config", canonical_text(first.cfg));
      // Ejecta pooled over every removed grain of every replicate.
      std::vector<std::size_t> all = c.runs;
      all.insert(all.end(), c.empty_runs.begin(), c.empty_runs.end());
      std::sort(all.begin(), all.end());
      for (std::size_t i : all) {
        auto rf = h5::File::open_read(inputs[i].file);
        const auto v = rf.read_double("ejecta/removed/v");
        std::vector<std::array<double, 3>> mine;
        for (std::size_t k = 0; k + 2 < v.size(); k += 3) mine.push_back({v[k], v[k + 1], v[k + 2]});
        psi_means.push_back(ejecta_stats(mine, int(first.cfg.analysis.psi_bins)).mean);
        vs.insert(vs.end(), mine.begin(), mine.end());
      }
      const auto ej = ejecta_stats(vs, int(first.cfg.analysis.psi_bins));
      auto eg = g.group("ejecta");
      eg.write("psi_edges", ej.edges, "degree", "edges of the ejecta-angle bins");
      eg.write("psi_counts", ej.counts, "1", "removed grains per ejecta-angle bin, all replicates");
      eg.attr("psi_mean", ej.mean);
      eg.attr("psi_std", ej.std);
      eg.attr("removed", ej.n);
      double m = 0, s2 = 0;
      for (double x : psi_means) m += x / double(psi_means.size());
      for (double x : psi_means) s2 += (x - m) * (x - m);
      eg.attr("psi_mean_err", psi_means.size() > 1 ? std::sqrt(s2 / double(psi_means.size() - 1)) /
                                                         std::sqrt(double(psi_means.size()))
                                                   : std::nan(""));
      if (!c.empty) {
        auto pg = g.group("profiles");
        write_profiles(pg, c.profiles, true);
        std::vector<FitPoint> pts;
        append_fit_points(c.profiles, pts);
        auto fg = g.group("fit");
        write_fit(fg, fit_mu_I(pts));
      }
    }
    auto fits = f.group("fits");
    for (const auto& gr : pooled.groups) {
      if (gr.cases.empty()) continue;
      auto g = fits.group(group_of_case[pooled.cases[gr.cases.front()].name]);
      write_fit(g, gr.fit);
      std::vector<std::string> names;
      for (std::size_t i : gr.cases) {
        const auto& c = pooled.cases[i];
        const std::size_t any = !c.runs.empty() ? c.runs.front() : c.empty_runs.front();
        names.push_back(sw.runs[input_run[any]].case_name);
      }
      g.attr("cases", names);
    }
    f.flush();
    f.close();
  } catch (...) {
    std::error_code ec;
    fs::remove(tmp, ec);
    throw;
  }
  std::error_code ec;
  fs::rename(tmp, combined, ec);
  if (ec) throw std::runtime_error("cannot rename " + tmp + " to " + combined + ": " + ec.message());
  (void)err;
  return left_out;
}

int run_ensemble(const EnsembleOptions& opt_in, std::ostream& out, std::ostream& err) {
  h5::quiet_errors();
  EnsembleOptions opt = opt_in;
  const Sweep sw = load_sweep(opt.sweep_file);
  if (opt.output_dir.empty()) opt.output_dir = fs::path(opt.sweep_file).stem().string();
  const int cores = omp_get_num_procs();
  const int threads = opt.threads_per_run.value_or(1);
  const int jobs = opt.jobs.value_or(std::max(1, cores / threads));
  if (threads < 1) throw BadInput("--threads-per-run must be at least 1");
  if (jobs < 1) throw BadInput("--jobs must be at least 1");

  // Array mode (SPEC §11): defaults from Slurm; run i belongs to task i mod N.
  std::optional<int> aidx = opt.array_index, acnt = opt.array_count;
  if (!aidx && std::getenv("SLURM_ARRAY_TASK_ID") && std::getenv("SLURM_ARRAY_TASK_MIN"))
    aidx = std::atoi(std::getenv("SLURM_ARRAY_TASK_ID")) - std::atoi(std::getenv("SLURM_ARRAY_TASK_MIN"));
  if (!acnt && std::getenv("SLURM_ARRAY_TASK_COUNT")) acnt = std::atoi(std::getenv("SLURM_ARRAY_TASK_COUNT"));
  const bool array_mode = aidx.has_value() || acnt.has_value();
  if (array_mode && !opt.merge) {
    if (!aidx || !acnt) throw BadInput("array mode needs both --array-index and --array-count (or the Slurm variables)");
    if (*acnt < 1 || *aidx < 0 || *aidx >= *acnt)
      throw BadInput("--array-index " + std::to_string(*aidx) + " must lie in [0, --array-count " +
                     std::to_string(*acnt) + ")");
  }

  if (opt.dry_run) {
    out << sw.runs.size() << " runs of " << sw.path << " into " << opt.output_dir << "/runs/:\n";
    for (std::size_t r = 0; r < sw.runs.size(); ++r) {
      const auto path = run_file(opt.output_dir, sw.runs[r]);
      out << "  " << sw.runs[r].name << "  [" << run_state(path, sw.runs[r].cfg) << "]";
      if (array_mode && aidx && acnt) out << "  task " << (r % std::size_t(*acnt));
      out << "\n";
    }
    return 0;
  }

  fs::create_directories(fs::path(opt.output_dir) / "runs");

  if (opt.merge) {
    std::vector<std::string> missing;
    for (const auto& run : sw.runs) {
      const auto path = run_file(opt.output_dir, run);
      const auto state = run_state(path, run.cfg);
      if (state != "complete") missing.push_back(run.name + " [" + state + "]");
    }
    if (!missing.empty()) {
      err << "granjet ensemble --merge: " << missing.size() << " of " << sw.runs.size()
          << " runs are not complete:\n";
      for (const auto& m : missing) err << "  " << m << "\n";
      return 1;
    }
    write_combined(sw, opt.output_dir, err);
    if (!opt.quiet) out << "wrote " << (fs::path(opt.output_dir) / "combined.h5").string() << "\n";
    return 0;
  }

  std::vector<std::size_t> todo;
  std::size_t skipped = 0;
  for (std::size_t r = 0; r < sw.runs.size(); ++r) {
    if (array_mode && int(r % std::size_t(*acnt)) != *aidx) continue;
    if (run_complete(run_file(opt.output_dir, sw.runs[r]), sw.runs[r].cfg)) {
      ++skipped;
      continue;
    }
    todo.push_back(r);
  }

  std::signal(SIGINT, on_ens_signal);
  std::signal(SIGTERM, on_ens_signal);
  g_ens_signal = 0;
  if (!opt.quiet)
    err << "ensemble " << sw.path << ": " << sw.runs.size() << " runs, " << skipped << " already complete, "
        << todo.size() << " to run" << (array_mode ? " in this array task" : "") << " (" << jobs << " at a time, "
        << threads << " thread(s) each) into " << opt.output_dir << "\n";

  Outcome oc;
  bool is_root = true;
#ifdef GRANJET_HAVE_MPI
  if (under_mpi()) {
    int provided = 0, rank = 0, size = 1;
    MPI_Init_thread(nullptr, nullptr, MPI_THREAD_FUNNELED, &provided);
    MPI_Comm_rank(MPI_COMM_WORLD, &rank);
    MPI_Comm_size(MPI_COMM_WORLD, &size);
    oc = run_mpi(opt, sw, todo, threads, err, rank, size);
    is_root = rank == 0;
    MPI_Barrier(MPI_COMM_WORLD);
    MPI_Finalize();
  } else
#endif
  {
    oc = run_local(opt, sw, todo, jobs, threads, err);
  }
  if (!is_root) return 0;
  if (oc.signal) {
    err << "ensemble interrupted by signal " << oc.signal << "; rerun the same command to carry on\n";
    return 128 + oc.signal;
  }
  if (array_mode) {
    if (!opt.quiet)
      err << "array task " << *aidx << "/" << *acnt << " finished; run `granjet ensemble " << sw.path
          << " --merge` when every task has\n";
    return oc.failed.empty() ? 0 : 1;
  }
  const auto left_out = write_combined(sw, opt.output_dir, err);
  if (!opt.quiet) {
    out << "wrote " << (fs::path(opt.output_dir) / "combined.h5").string() << " (" << (sw.runs.size() - left_out.size())
        << " runs)\n";
    if (!left_out.empty()) {
      out << "failed or missing runs (listed in combined.h5 attribute 'failed'):\n";
      for (const auto& n : left_out) out << "  " << n << "\n";
    }
  }
  return left_out.empty() ? 0 : 1;
}

}  // namespace granjet
