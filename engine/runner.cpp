// The run driver (SPEC §10, §11): results kept in memory are O(outputs), not
// O(steps); every file is written under a temporary name and renamed.
#include "engine/runner.hpp"

#include <fcntl.h>
#include <omp.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cerrno>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <numeric>
#include <ostream>
#include <sstream>

#include "engine/analyser.hpp"
#include "engine/blowup.hpp"
#include "engine/cpu_identity.hpp"
#include "engine/ejecta.hpp"
#include "engine/errors.hpp"
#include "engine/io_hdf5.hpp"
#include "engine/rheology.hpp"
#include "engine/sampling.hpp"
#include "engine/thread_governor.hpp"

namespace granjet {
namespace fs = std::filesystem;
namespace {

constexpr std::int64_t kSchemaVersion = 1;
const char* kUnits = "reduced: grain diameter d = 1, grain mass m = 1, jet speed u0 = 1; time d/u0";

volatile std::sig_atomic_t g_signal = 0;
extern "C" void on_signal(int sig) { g_signal = sig; }

struct TimeSeries {
  std::vector<double> t, kinetic_energy, target_force_z, target_impulse_z, grain_momentum_z;
  std::vector<std::int64_t> grains, contacts;
};

struct Snapshot {
  double t = 0;
  std::vector<std::int64_t> id, type;
  std::vector<double> x, v, w;  // N x 3
};

/// Everything a run accumulates besides the simulation state.
struct Accumulators {
  TimeSeries ts;
  std::vector<Snapshot> snapshots;
  double impulse_z = 0, last_fz = 0;   // AB2-weighted impulse on the target
  double removed_pz = 0;               // z momentum carried out by removed grains
  std::size_t removals_seen = 0;
  double sum_fz = 0;
  std::int64_t fz_steps = 0;
  double particle_steps = 0;
  // Throughput record (/performance): summed over the sessions of a resumed
  // run; threads and kernel of the last session.
  double wall_seconds = 0;
  std::int64_t rebuilds = 0;  // pair-list rebuilds during the steps
  std::int64_t steps_on_one_thread = 0;  // steps the governor kept on one thread (engine/thread_governor.hpp)
  std::int64_t sessions = 0, threads = 0;
  std::string kernel;
};

Snapshot take_snapshot(const Simulation& sim) {
  const auto& ps = sim.particles();
  std::vector<std::size_t> slots;
  for (std::size_t s = 0; s < ps.size(); ++s)
    if (ps.alive[s]) slots.push_back(s);
  std::sort(slots.begin(), slots.end(), [&](std::size_t a, std::size_t b) { return ps.id[a] < ps.id[b]; });
  Snapshot snap;
  snap.t = sim.time();
  for (std::size_t s : slots) {
    snap.id.push_back(ps.id[s]);
    snap.type.push_back(s < ps.n_wall ? 1 : 0);
    for (double c : {ps.x[s], ps.y[s], ps.z[s]}) snap.x.push_back(c);
    for (double c : {ps.vx[s], ps.vy[s], ps.vz[s]}) snap.v.push_back(c);
    for (double c : {ps.wx[s], ps.wy[s], ps.wz[s]}) snap.w.push_back(c);
  }
  return snap;
}

void write_snapshot(h5::Node g, const Snapshot& s) {
  const hsize_t n = s.id.size();
  g.attr("t", s.t);
  g.write("id", s.id, "1", "particle id (grains 0..N-1, wall particles after)");
  g.write("type", s.type, "1", "0 grain, 1 wall particle");
  g.write("x", s.x, "d", "position (N x 3)", {n, 3});
  g.write("v", s.v, "u0", "velocity (N x 3)", {n, 3});
  g.write("w", s.w, "u0/d", "angular velocity (N x 3)", {n, 3});
}

Snapshot read_snapshot(const h5::Node& g) {
  Snapshot s;
  s.t = g.has_attr("t") ? g.attr_double("t") : 0.0;
  s.id = g.read_int("id");
  s.type = g.read_int("type");
  s.x = g.read_double("x");
  s.v = g.read_double("v");
  s.w = g.read_double("w");
  return s;
}

AnalysisSetup analysis_setup(const Config& cfg, const Derived& d) {
  AnalysisSetup a;
  a.dz = d.dz;
  a.dr = d.dr;
  a.bins = int(cfg.analysis.bins);
  a.blocks = int(cfg.analysis.blocks);
  a.window_start = d.window_start;
  a.window_end = d.window_end;
  a.e_eff = d.contact.e_eff;
  a.binning = cfg.analysis.contact_binning;
  return a;
}

std::string temp_name(const std::string& path) { return path + ".tmp-" + std::to_string(::getpid()); }

void rename_into_place(const std::string& tmp, const std::string& path) {
  std::error_code ec;
  fs::rename(tmp, path, ec);
  if (ec) {
    fs::remove(tmp, ec);
    throw std::runtime_error("cannot rename '" + tmp + "' to '" + path + "': " + ec.message());
  }
}

// Writes `data` to `path` (created or truncated) with checked POSIX calls and
// fsync, so that a full disk or a file-size limit (EFBIG; SIGXFSZ is ignored)
// is an error naming the file; on error the partial file is removed.
void write_whole_file(const std::string& path, const char* data, std::size_t size) {
  auto fail = [&](int err, int fd) {
    if (fd >= 0) ::close(fd);
    std::error_code ec;
    fs::remove(path, ec);
    const bool full = err == ENOSPC || err == EFBIG || err == EDQUOT;
    const std::size_t tmp = path.rfind(".tmp-");
    const std::string shown = tmp == std::string::npos ? "'" + path + "'"
                                                       : "'" + path.substr(0, tmp) + "' (via '" + path + "')";
    throw std::runtime_error("cannot write " + shown + ": " + std::strerror(err) +
                             (full ? " (the disk is full or a file-size limit is reached; files already finished "
                                     "are intact, free space and rerun the same command)"
                                   : ""));
  };
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) fail(errno, -1);
  for (std::size_t done = 0; done < size;) {
    const ssize_t n = ::write(fd, data + done, size - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) fail(n < 0 ? errno : EIO, fd);
    done += std::size_t(n);
  }
  if (::fsync(fd) != 0 && errno != EINVAL) fail(errno, fd);
  if (::close(fd) != 0) fail(errno, -1);
}

// An HDF5 file built in memory (core driver, no backing store), then saved
// whole by write_whole_file. HDF5 1.10 writing straight to disk cannot
// recover from a failed write: its close fails too and the library crashes
// at exit; here a write error is only an exception.
class MemoryFile : public h5::Node {
 public:
  MemoryFile() : h5::Node(create()) {}
  void save(const std::string& path) {
    if (H5Fflush(id(), H5F_SCOPE_GLOBAL) < 0) throw std::runtime_error("HDF5: cannot flush the in-memory file");
    const ssize_t n = H5Fget_file_image(id(), nullptr, 0);
    if (n < 0) throw std::runtime_error("HDF5: cannot take the in-memory file's image");
    std::vector<char> image(static_cast<std::size_t>(n));
    if (H5Fget_file_image(id(), image.data(), image.size()) != n)
      throw std::runtime_error("HDF5: cannot copy the in-memory file's image");
    write_whole_file(path, image.data(), image.size());
  }

 private:
  static h5::Handle create() {
    static int serial = 0;  // core files are known to HDF5 by name: one name each
    const std::string name = "granjet-memory-" + std::to_string(::getpid()) + "-" + std::to_string(serial++) + ".h5";
    h5::Handle fapl(H5Pcreate(H5P_FILE_ACCESS), H5Pclose);
    h5::Handle fcpl(H5Pcreate(H5P_FILE_CREATE), H5Pclose);
    H5Pset_fapl_core(fapl.id(), std::size_t(1) << 20, 0);
    H5Pset_obj_track_times(fcpl.id(), 0);  // as h5::File::create: equal runs give equal objects
    const hid_t f = H5Fcreate(name.c_str(), H5F_ACC_TRUNC, fcpl.id(), fapl.id());
    if (f < 0) throw std::runtime_error("HDF5: cannot create a file in memory");
    return h5::Handle(f, H5Fclose);
  }
};

void write_root_attrs(h5::Node& root, const Config& cfg, const std::string& status) {
  root.attr("granjet_version", std::string(GRANJET_VERSION));
  root.attr("schema_version", kSchemaVersion);
  root.attr("units", std::string(kUnits));
  root.attr("status", status);
  root.attr("config_hash", config_hash(cfg));
  root.attr("config", canonical_text(cfg));
}

void write_constants(h5::Node g, const Simulation& sim) {
  const Derived& d = sim.derived();
  g.attr("e", d.contact.e);
  g.attr("t_c", d.contact.t_c);
  g.attr("omega", d.contact.omega);
  g.attr("dt", d.contact.dt);
  g.attr("e_eff", d.contact.e_eff);
  g.attr("R_tar", d.R_tar);
  g.attr("R_jet", d.R_jet);
  g.attr("R_out", d.R_out);
  g.attr("z_min", d.z_min);
  g.attr("t_start", d.t_start);
  g.attr("t_max", d.t_max);
  g.attr("steps", d.steps);
  g.attr("t_front", d.t_front);
  g.attr("z_top", d.jet.z_top);
  g.attr("jet_layers", d.jet.layers);
  g.attr("jet_sites", d.jet.sites);
  g.attr("grains", sim.grains_total());
  g.attr("wall_particles", std::int64_t(sim.target().r0.size()));
  g.attr("bonds", std::int64_t(sim.target().bonds.size()));
  g.attr("mass", 1.0);
  g.attr("diameter", 1.0);
  g.attr("moment_of_inertia", 0.1);
  g.attr("kernel", std::string(kernel_path_name(sim.kernel())));
}

void write_timeseries(h5::Node g, const TimeSeries& ts) {
  g.write("t", ts.t, "d/u0", "time of the sample (force time level of its step)");
  g.write("grains", ts.grains, "1", "grains in the run");
  g.write("kinetic_energy", ts.kinetic_energy, "m u0^2", "kinetic energy of the grains, translational plus rotational");
  g.write("contacts", ts.contacts, "1", "touching grain-grain and grain-wall pairs");
  g.write("target_force_z", ts.target_force_z, "m u0^2/d", "z force the grains exert on the wall particles");
  g.write("target_impulse_z", ts.target_impulse_z, "m u0",
          "z impulse delivered to the wall particles since the start (AB2-weighted sum of target_force_z dt)");
  g.write("grain_momentum_z", ts.grain_momentum_z, "m u0",
          "z momentum of the grains, those in the run plus those removed (at removal)");
}

void write_ejecta(h5::Node g, const std::vector<Removal>& removals, int psi_bins) {
  std::vector<std::array<double, 3>> vs;
  std::vector<double> t, x, v;
  std::vector<std::int64_t> id;
  for (const auto& r : removals) {
    vs.push_back(r.v);
    t.push_back(r.t);
    id.push_back(r.id);
    x.insert(x.end(), r.x.begin(), r.x.end());
    v.insert(v.end(), r.v.begin(), r.v.end());
  }
  const auto st = ejecta_stats(vs, psi_bins);
  g.write("psi_edges", st.edges, "degree", "edges of the ejecta-angle bins");
  g.write("psi_counts", st.counts, "1", "removed grains per ejecta-angle bin");
  g.attr("psi_mean", st.mean);
  g.attr("psi_std", st.std);
  g.attr("removed", st.n);
  auto r = g.group("removed");
  const hsize_t n = removals.size();
  r.write("t", t, "d/u0", "time of removal (rows by time, by grain id within a step)");
  r.write("id", id, "1", "grain id");
  r.write("x", x, "d", "position at removal (N x 3)", {n, 3});
  r.write("v", v, "u0", "velocity at removal (N x 3)", {n, 3});
}

std::string xdmf_grid(const std::string& h5name, const std::string& group, const Snapshot& s) {
  std::ostringstream o;
  const std::size_t n = s.id.size();
  o << "      <Grid Name=\"" << group << "\" GridType=\"Uniform\">\n"
    << "        <Time Value=\"" << std::setprecision(17) << s.t << "\"/>\n"
    << "        <Topology TopologyType=\"Polyvertex\" NumberOfElements=\"" << n << "\"/>\n"
    << "        <Geometry GeometryType=\"XYZ\">\n"
    << "          <DataItem Dimensions=\"" << n << " 3\" NumberType=\"Float\" Precision=\"8\" Format=\"HDF\">"
    << h5name << ":" << group << "/x</DataItem>\n        </Geometry>\n";
  auto attr = [&](const char* name, const char* type, const char* dims, const char* numtype) {
    o << "        <Attribute Name=\"" << name << "\" AttributeType=\"" << type << "\" Center=\"Node\">\n"
      << "          <DataItem Dimensions=\"" << n << dims << "\" NumberType=\"" << numtype
      << "\" Precision=\"8\" Format=\"HDF\">" << h5name << ":" << group << "/" << name
      << "</DataItem>\n        </Attribute>\n";
  };
  attr("id", "Scalar", "", "Int");
  attr("type", "Scalar", "", "Int");
  attr("v", "Vector", " 3", "Float");
  attr("w", "Vector", " 3", "Float");
  o << "      </Grid>\n";
  return o.str();
}

void write_xdmf(const std::string& path, const std::string& h5path, const std::vector<Snapshot>& snaps,
                const Snapshot& final_state) {
  const std::string h5name = fs::path(h5path).filename().string();
  std::ostringstream o;
  o << "<?xml version=\"1.0\" ?>\n<Xdmf Version=\"3.0\">\n  <Domain>\n"
    << "    <Grid Name=\"snapshots\" GridType=\"Collection\" CollectionType=\"Temporal\">\n";
  for (std::size_t k = 0; k < snaps.size(); ++k) {
    char name[32];
    std::snprintf(name, sizeof name, "/snapshots/%06zu", k);
    o << xdmf_grid(h5name, name, snaps[k]);
  }
  o << "    </Grid>\n    <Grid Name=\"final\" GridType=\"Collection\" CollectionType=\"Temporal\">\n"
    << xdmf_grid(h5name, "/final", final_state) << "    </Grid>\n  </Domain>\n</Xdmf>\n";
  const std::string tmp = temp_name(path);
  const std::string text = o.str();
  write_whole_file(tmp, text.data(), text.size());
  rename_into_place(tmp, path);
}

std::string xdmf_path(const std::string& h5path) {
  fs::path p(h5path);
  return (p.parent_path() / p.stem()).string() + ".xdmf";
}

/// Where the run's time went, for users who track throughput: attributes
/// only, so that equal runs still have equal datasets (SPEC §11, the HDF5 layout).
void write_performance(h5::Node g, const Accumulators& acc) {
  g.attr("wall_seconds", acc.wall_seconds);
  g.attr("particle_steps", acc.particle_steps);
  g.attr("particle_steps_per_s", acc.wall_seconds > 0 ? acc.particle_steps / acc.wall_seconds : 0.0);
  g.attr("rebuilds", acc.rebuilds);
  g.attr("steps_on_one_thread", acc.steps_on_one_thread);
  g.attr("sessions", acc.sessions);
  g.attr("threads", acc.threads);
  g.attr("kernel", acc.kernel);
  char host[256] = {};
  if (gethostname(host, sizeof host - 1) != 0) host[0] = 0;
  g.attr("host", std::string(host));
  const CpuIdentity cpu = read_cpu_identity();
  g.attr("cpu", cpu.model_name);
  g.attr("cpu_family", std::int64_t(cpu.family));
  g.attr("cpu_model", std::int64_t(cpu.model));
}

/// The run file: written whole under a temporary name, then renamed.
void write_run_file(const std::string& path, const Simulation& sim, const Accumulators& acc, const Analyser& an,
                    const std::string& status) {
  const std::string tmp = temp_name(path);
  const Snapshot final_state = take_snapshot(sim);
  try {
    MemoryFile f;
    write_root_attrs(f, sim.config(), status);
    write_constants(f.group("constants"), sim);
    write_timeseries(f.group("timeseries"), acc.ts);
    write_ejecta(f.group("ejecta"), sim.removals(), int(sim.config().analysis.psi_bins));
    write_analysis(f, an.setup(), an.raw());
    auto snaps = f.group("snapshots");
    for (std::size_t k = 0; k < acc.snapshots.size(); ++k) {
      char name[16];
      std::snprintf(name, sizeof name, "%06zu", k);
      write_snapshot(snaps.group(name), acc.snapshots[k]);
    }
    write_snapshot(f.group("final"), final_state);
    write_performance(f.group("performance"), acc);
    f.save(tmp);
  } catch (...) {
    std::error_code ec;
    fs::remove(tmp, ec);
    throw;
  }
  rename_into_place(tmp, path);
  write_xdmf(xdmf_path(path), path, acc.snapshots, final_state);
}

// Checkpoint: everything the next step reads, so a restarted run continues
// bitwise (DESIGN.md: restart).
void write_checkpoint(const std::string& path, Simulation& sim, const Accumulators& acc, const Analyser& an,
                      const std::string& status) {
  const std::string tmp = temp_name(path);
  try {
    MemoryFile f;
    write_root_attrs(f, sim.config(), status);
    auto st = f.group("state");
    st.attr("step", sim.step_index());
    st.attr("first_step", std::int64_t(sim.first_step_pending()));
    st.attr("grains_alive", sim.grains_in_run());
    // Read only: particles_mut() would drop the step's cached state (the
    // rebuild decision, packed positions, force histories) for nothing.
    const auto& ps = sim.particles();
    st.attr("n_wall", std::int64_t(ps.n_wall));
    st.attr("n_rigid", std::int64_t(ps.n_rigid));  // run.rigid_jet: the rigid tail of the slots
    st.attr("n_parked", std::int64_t(ps.n_parked));  // and the parked slots before it
    st.attr("park_deadline", sim.park_deadline());
    // The rebuild criterion's frame (Simulation::ReferenceDrift), so that a
    // resumed run rebuilds at the same steps as one that was not stopped.
    const auto& drift = sim.reference_drift();
    st.attr("drift_ux", drift.u[0]);
    st.attr("drift_uy", drift.u[1]);
    st.attr("drift_uz", drift.u[2]);
    st.attr("drift_step", drift.step);
    auto pg = st.group("particles");
    std::size_t k = 0;
    const auto& names = ParticleStore::double_field_names();
    ps.for_each_double_field([&](const StaggeredArray& a) {
      pg.write(names[k++], std::vector<double>(a.data(), a.data() + a.size()), "-", "checkpointed field");
    });
    pg.write("id", std::vector<std::int64_t>(ps.id.begin(), ps.id.end()), "1", "particle id");
    pg.write("alive", std::vector<std::uint8_t>(ps.alive.begin(), ps.alive.end()), "1", "in the run");
    const auto& pl = sim.pairs();
    auto pr = st.group("pairs");
    pr.write("i", std::vector<std::int64_t>(pl.i.begin(), pl.i.end()), "1", "slot of the smaller id");
    pr.write("j", std::vector<std::int64_t>(pl.j.begin(), pl.j.end()), "1", "slot of the larger id");
    pr.write("dtx", pl.dtx, "d", "tangential history");
    pr.write("dty", pl.dty, "d", "tangential history");
    pr.write("dtz", pl.dtz, "d", "tangential history");
    pr.write("live", pl.live, "1", "partners in the run");
    pr.write("touch", pl.touch, "1", "touching at the last step");
    auto ac = st.group("accumulators");
    ac.attr("impulse_z", acc.impulse_z);
    ac.attr("last_fz", acc.last_fz);
    ac.attr("removed_pz", acc.removed_pz);
    ac.attr("removals_seen", std::int64_t(acc.removals_seen));
    ac.attr("sum_fz", acc.sum_fz);
    ac.attr("fz_steps", acc.fz_steps);
    ac.attr("particle_steps", acc.particle_steps);
    ac.attr("wall_seconds", acc.wall_seconds);
    ac.attr("rebuilds", acc.rebuilds);
    ac.attr("steps_on_one_thread", acc.steps_on_one_thread);
    ac.attr("sessions", acc.sessions);
    write_timeseries(f.group("timeseries"), acc.ts);
    {
      const auto& rm = sim.removals();
      std::vector<double> t, x, v;
      std::vector<std::int64_t> id;
      for (const auto& r : rm) {
        t.push_back(r.t), id.push_back(r.id);
        x.insert(x.end(), r.x.begin(), r.x.end());
        v.insert(v.end(), r.v.begin(), r.v.end());
      }
      auto g = f.group("removed");
      g.write("t", t, "d/u0", "time of removal");
      g.write("id", id, "1", "grain id");
      g.write("x", x, "d", "position");
      g.write("v", v, "u0", "velocity");
    }
    write_analysis(f, an.setup(), an.raw());
    auto snaps = f.group("snapshots");
    for (std::size_t s = 0; s < acc.snapshots.size(); ++s) {
      char name[16];
      std::snprintf(name, sizeof name, "%06zu", s);
      write_snapshot(snaps.group(name), acc.snapshots[s]);
    }
    f.save(tmp);
  } catch (...) {
    std::error_code ec;
    fs::remove(tmp, ec);
    throw;
  }
  rename_into_place(tmp, path);
}

void read_checkpoint(const std::string& path, Simulation& sim, Accumulators& acc, Analyser& an) {
  auto f = h5::File::open_read(path);
  auto st = f.open_group("state");
  auto& ps = sim.particles_mut();
  auto pg = st.open_group("particles");
  const auto ids = pg.read_int("id");
  const std::size_t walls = ps.n_wall;  // the target's, from the configuration
  ps.n_wall = std::size_t(st.attr_int("n_wall"));
  ps.n_rigid = std::size_t(st.attr_int("n_rigid"));
  ps.n_parked = st.has_attr("n_parked") ? std::size_t(st.attr_int("n_parked")) : 0;  // none before they existed
  // What the step indexes by must be consistent, or a damaged checkpoint
  // would be read out of bounds rather than refused.
  auto damaged = [&](const std::string& what) {
    return BadInput("checkpoint " + path + " is damaged (" + what + "); use --overwrite to start afresh");
  };
  auto entries = [&](const std::string& name, std::size_t n) {
    return damaged(name + " has " + std::to_string(n) + " entries, not " + std::to_string(ids.size()));
  };
  if (ps.n_wall != walls)
    throw damaged("n_wall " + std::to_string(ps.n_wall) + ", the target has " + std::to_string(walls));
  if (ps.n_wall + ps.n_rigid + ps.n_parked > ids.size())
    throw damaged("n_wall + n_rigid + n_parked = " + std::to_string(ps.n_wall + ps.n_rigid + ps.n_parked) + " > " +
                  std::to_string(ids.size()) + " particles");
  ps.resize(ids.size());
  for (std::size_t s = 0; s < ids.size(); ++s) ps.id[s] = std::uint32_t(ids[s]);
  const auto alive = pg.read_int("alive");
  if (alive.size() != ids.size()) throw entries("particles/alive", alive.size());
  for (std::size_t s = 0; s < ids.size(); ++s) ps.alive[s] = std::uint8_t(alive[s]);
  std::size_t k = 0;
  const auto& names = ParticleStore::double_field_names();
  ps.for_each_double_field([&](StaggeredArray& a) {
    const std::string name = names[k++];
    const auto v = pg.read_double(name);
    if (v.size() != ids.size()) throw entries("particles/" + name, v.size());
    std::copy(v.begin(), v.end(), a.data());
  });
  auto& pl = sim.pairs_mut();
  auto pr = st.open_group("pairs");
  const auto pi = pr.read_int("i"), pj = pr.read_int("j");
  pl.i.assign(pi.begin(), pi.end());
  pl.j.assign(pj.begin(), pj.end());
  pl.dtx = pr.read_double("dtx");
  pl.dty = pr.read_double("dty");
  pl.dtz = pr.read_double("dtz");
  const auto live = pr.read_int("live"), touch = pr.read_int("touch");
  const std::size_t np = pl.i.size();
  for (const std::size_t n : {pl.j.size(), pl.dtx.size(), pl.dty.size(), pl.dtz.size(), live.size(), touch.size()})
    if (n != np)
      throw damaged("the pair arrays differ in length (" + std::to_string(n) + " against " + std::to_string(np) + ")");
  for (std::size_t p = 0; p < np; ++p)
    if (std::max(pl.i[p], pl.j[p]) >= ps.n_simulated() || pl.i[p] == pl.j[p])
      throw damaged("pair " + std::to_string(p) + " joins slots " + std::to_string(pl.i[p]) + " and " +
                    std::to_string(pl.j[p]) + " of " + std::to_string(ps.n_simulated()) + " simulated");
  pl.live.assign(live.begin(), live.end());
  pl.touch.assign(touch.begin(), touch.end());
  pl.force.assign(pl.i.size(), PairList::Force{});
  pl.touching.clear();
  pl.touching.reserve(pl.i.size());
  for (std::size_t p = 0; p < pl.i.size(); ++p)
    if (pl.touch[p]) pl.touching.push_back(std::uint32_t(p));
  sim.rebuild_incidences();
  // A checkpoint without it (written before the drift existed) resumes in
  // the lab frame: the criterion holds in any frame, only its steps differ.
  Simulation::ReferenceDrift drift;
  if (st.has_attr("drift_step")) {
    drift.u = {st.attr_double("drift_ux"), st.attr_double("drift_uy"), st.attr_double("drift_uz")};
    drift.step = st.attr_int("drift_step");
  } else {
    drift.step = st.attr_int("step");
  }
  sim.restore_reference_drift(drift);
  sim.restore_counters(st.attr_int("step"), st.attr_int("first_step") != 0, st.attr_int("grains_alive"));
  if (st.has_attr("park_deadline")) {
    const std::int64_t deadline = st.attr_int("park_deadline");
    if (deadline < st.attr_int("step")) throw damaged("park_deadline " + std::to_string(deadline) + " before its step");
    sim.restore_park_deadline(deadline);
  }

  auto ac = st.open_group("accumulators");
  acc.impulse_z = ac.attr_double("impulse_z");
  acc.last_fz = ac.attr_double("last_fz");
  acc.removed_pz = ac.attr_double("removed_pz");
  acc.removals_seen = std::size_t(ac.attr_int("removals_seen"));
  acc.sum_fz = ac.attr_double("sum_fz");
  acc.fz_steps = ac.attr_int("fz_steps");
  acc.particle_steps = ac.attr_double("particle_steps");
  acc.wall_seconds = ac.has_attr("wall_seconds") ? ac.attr_double("wall_seconds") : 0.0;  // older checkpoints: unknown
  acc.rebuilds = ac.has_attr("rebuilds") ? ac.attr_int("rebuilds") : 0;
  acc.steps_on_one_thread = ac.has_attr("steps_on_one_thread") ? ac.attr_int("steps_on_one_thread") : 0;
  acc.sessions = ac.has_attr("sessions") ? ac.attr_int("sessions") : 0;
  auto ts = f.open_group("timeseries");
  acc.ts.t = ts.read_double("t");
  acc.ts.grains = ts.read_int("grains");
  acc.ts.kinetic_energy = ts.read_double("kinetic_energy");
  acc.ts.contacts = ts.read_int("contacts");
  acc.ts.target_force_z = ts.read_double("target_force_z");
  acc.ts.target_impulse_z = ts.read_double("target_impulse_z");
  acc.ts.grain_momentum_z = ts.read_double("grain_momentum_z");
  auto rg = f.open_group("removed");
  const auto rt = rg.read_double("t"), rx = rg.read_double("x"), rv = rg.read_double("v");
  const auto rid = rg.read_int("id");
  auto& rm = sim.removals_mut();
  rm.clear();
  for (std::size_t r = 0; r < rt.size(); ++r)
    rm.push_back({rt[r], std::uint32_t(rid[r]), {rx[3 * r], rx[3 * r + 1], rx[3 * r + 2]},
                  {rv[3 * r], rv[3 * r + 1], rv[3 * r + 2]}});
  an.raw() = read_analysis(f).raw;
  acc.snapshots.clear();
  auto snaps = f.open_group("snapshots");
  for (const auto& name : snaps.children()) acc.snapshots.push_back(read_snapshot(snaps.open_group(name)));
}

// --initial: grains overlapping by more than this (in d) are bad input; a
// run's own contacts overlap by a few per cent of d.
constexpr double kMaxInitialOverlap = 0.3;

struct Overlap {
  std::size_t a = 0, b = 0, count = 0;  // the worst pair (indices) and how many pairs exceed the limit
  double xi = 0;
};

// Pairs closer than d - kMaxInitialOverlap, O(N log N): the grains sorted by
// their cell of side d, each compared with the grains of its own and the 26
// neighbouring cells (found by binary search), never all pairs.
Overlap excess_overlaps(const std::vector<std::array<double, 3>>& x) {
  struct Cell {
    std::array<std::int64_t, 3> c;
    std::uint32_t k;
  };
  constexpr double kFar = 0x1p50;  // beyond any domain: clamped, so c + 1 cannot overflow
  std::vector<Cell> cells(x.size());
  for (std::size_t k = 0; k < x.size(); ++k) {
    cells[k].k = std::uint32_t(k);
    for (int a = 0; a < 3; ++a) cells[k].c[std::size_t(a)] = std::int64_t(std::clamp(std::floor(x[k][std::size_t(a)]), -kFar, kFar));
  }
  auto by_cell = [](const Cell& p, const Cell& q) { return p.c < q.c; };
  std::sort(cells.begin(), cells.end(), [](const Cell& p, const Cell& q) { return p.c < q.c || (p.c == q.c && p.k < q.k); });
  const double r_min = 1.0 - kMaxInitialOverlap;
  Overlap o;
  for (const Cell& me : cells)
    for (std::int64_t dx = -1; dx <= 1; ++dx)
      for (std::int64_t dy = -1; dy <= 1; ++dy)
        for (std::int64_t dz = -1; dz <= 1; ++dz) {
          const Cell key{{me.c[0] + dx, me.c[1] + dy, me.c[2] + dz}, 0};
          const auto [b, e] = std::equal_range(cells.begin(), cells.end(), key, by_cell);
          for (auto it = b; it != e; ++it) {
            if (it->k <= me.k) continue;  // each pair once
            const auto &p = x[me.k], &q = x[it->k];
            const double r2 = (p[0] - q[0]) * (p[0] - q[0]) + (p[1] - q[1]) * (p[1] - q[1]) + (p[2] - q[2]) * (p[2] - q[2]);
            if (!(r2 < r_min * r_min)) continue;
            ++o.count;
            const double xi = 1.0 - std::sqrt(r2);
            if (xi > o.xi) o.xi = xi, o.a = me.k, o.b = it->k;
          }
        }
  return o;
}

bool same_run(const std::optional<FileStatus>& st, const std::string& hash) {
  return st && st->config_hash == hash;
}

std::string format_duration(double s) {
  if (!std::isfinite(s) || s < 0) return "--";
  char buf[32];
  const long v = long(s + 0.5);
  if (v >= 3600)
    std::snprintf(buf, sizeof buf, "%ldh%02ldm", v / 3600, (v / 60) % 60);
  else if (v >= 60)
    std::snprintf(buf, sizeof buf, "%ldm%02lds", v / 60, v % 60);
  else
    std::snprintf(buf, sizeof buf, "%lds", v);
  return buf;
}

}  // namespace

std::optional<FileStatus> read_file_status(const std::string& path) {
  std::error_code ec;
  if (!fs::exists(path, ec)) return std::nullopt;
  try {
    auto f = h5::File::open_read(path);
    FileStatus s;
    s.status = f.has_attr("status") ? f.attr_string("status") : "";
    s.config_hash = f.has_attr("config_hash") ? f.attr_string("config_hash") : "";
    return s;
  } catch (const std::exception&) {
    return FileStatus{"unreadable", ""};
  }
}

InitialGrains read_initial(const std::string& path, const std::string& group) {
  auto bad = [&](const std::string& what) {
    return BadInput("--initial " + path + ": " + what);
  };
  std::error_code ec;
  if (!fs::exists(path, ec)) throw bad("no such file");
  h5::File f;
  try {
    f = h5::File::open_read(path);
  } catch (const std::exception&) {
    throw bad("not a readable HDF5 file (expected a granjet run file or snapshot)");
  }
  if (!f.exists(group)) throw bad("has no group '" + group + "' (use --initial-group to name one)");
  InitialGrains g;
  try {
    auto grp = f.open_group(group);
    std::vector<hsize_t> dims;
    const auto id = grp.read_int("id", &dims);
    const std::size_t n = id.size();
    const auto type = grp.read_int("type");
    const auto x = grp.read_double("x", &dims);
    if (type.size() != n) throw bad(group + "/type has " + std::to_string(type.size()) + " entries, id has " + std::to_string(n));
    auto check3 = [&](const std::vector<double>& a, const char* name) {
      if (a.size() != 3 * n) throw bad(group + "/" + name + " must be N x 3 with N = " + std::to_string(n));
      for (double c : a)
        if (!std::isfinite(c)) throw bad(group + "/" + name + " holds a non-finite value");
    };
    const auto v = grp.read_double("v"), w = grp.read_double("w");
    check3(x, "x");
    check3(v, "v");
    check3(w, "w");
    g.t = grp.has_attr("t") ? grp.attr_double("t") : 0.0;
    if (!std::isfinite(g.t)) throw bad(group + " attribute t is not finite");
    std::vector<std::int64_t> seen;
    for (std::size_t k = 0; k < n; ++k) {
      if (type[k] != 0) continue;
      if (id[k] < 0 || id[k] > 0x7fffffff) throw bad(group + "/id holds " + std::to_string(id[k]) + "; ids must be non-negative and at most 2147483647");
      seen.push_back(id[k]);
      g.id.push_back(std::uint32_t(id[k]));
      g.x.push_back({x[3 * k], x[3 * k + 1], x[3 * k + 2]});
      g.v.push_back({v[3 * k], v[3 * k + 1], v[3 * k + 2]});
      g.w.push_back({w[3 * k], w[3 * k + 1], w[3 * k + 2]});
    }
    std::sort(seen.begin(), seen.end());
    auto dup = std::adjacent_find(seen.begin(), seen.end());
    if (dup != seen.end()) throw bad(group + "/id holds " + std::to_string(*dup) + " twice; ids must be unique");
    if (g.id.empty()) throw bad(group + " holds no grains (type 0)");
    if (const Overlap o = excess_overlaps(g.x); o.count > 0) {
      auto at = [&](std::size_t k) {
        std::ostringstream s;
        s << std::setprecision(6) << "(" << g.x[k][0] << ", " << g.x[k][1] << ", " << g.x[k][2] << ")";
        return s.str();
      };
      std::ostringstream m;
      m << std::setprecision(4) << group << ": grains " << g.id[o.a] << " at " << at(o.a) << " and " << g.id[o.b]
        << " at " << at(o.b) << " overlap by " << o.xi << " d; at most " << kMaxInitialOverlap
        << " d is allowed (" << o.count << (o.count == 1 ? " pair exceeds" : " pairs exceed") << " it)";
      throw bad(m.str());
    }
  } catch (const BadInput&) {
    throw;
  } catch (const std::exception& e) {
    throw bad(std::string("missing or malformed dataset in '") + group + "' (needs id, type, x, v, w): " + e.what());
  }
  return g;
}

RunResult run_simulation(const RunRequest& req, std::ostream& out, std::ostream& err) {
  h5::quiet_errors();
  const Config& cfg = req.cfg;
  const std::string& path = req.output;
  const std::string ckpt = path + ".ckpt";
  const std::string hash = config_hash(cfg);
  RunResult result;

  // Output and resume rules (SPEC §11), decided before anything is written.
  const auto out_status = read_file_status(path);
  const auto ck_status = read_file_status(ckpt);
  bool resume = false;
  if (out_status && !req.overwrite) {
    if (out_status->status == "complete" && out_status->config_hash == hash) {
      if (!req.quiet) err << req.label << path << ": already complete (config_hash " << hash << "), nothing to do\n";
      result.already_complete = true;
      return result;
    }
    const bool resumable = out_status->status == "interrupted" && out_status->config_hash == hash &&
                           same_run(ck_status, hash) && ck_status->status != "failed";
    if (!resumable)
      throw BadInput("output file " + path + " exists (status " +
                     (out_status->status.empty() ? std::string("unknown") : out_status->status) +
                     (out_status->config_hash == hash ? ", same configuration"
                                                      : ", config_hash " + out_status->config_hash + " != " + hash) +
                     "); use --overwrite to replace it or choose another --output");
    resume = true;
  } else if (!out_status && ck_status && !req.overwrite) {
    if (ck_status->config_hash != hash)
      throw BadInput("checkpoint " + ckpt + " belongs to another configuration (config_hash " +
                     ck_status->config_hash + " != " + hash + "); use --overwrite to start afresh");
    if (ck_status->status == "failed")
      throw BadInput("checkpoint " + ckpt + " is of a failed run and is never resumed; use --overwrite to start afresh");
    resume = true;
  }

  std::optional<InitialGrains> initial;
  if (req.initial) initial = read_initial(*req.initial, req.initial_group);
  const Derived der = derive(cfg, initial ? std::optional<double>(initial->t) : std::nullopt);
  resolve_kernel(cfg.run.kernel);

  // An unwritable output path is bad input, found before the run starts.
  {
    const std::string probe = temp_name(path);
    std::ofstream f(probe);
    if (!f) throw BadInput("output " + path + ": cannot write there (check the directory exists and is writable)");
    f.close();
    fs::remove(probe);
  }

  const int threads = cfg.run.threads > 0 ? int(cfg.run.threads) : omp_get_num_procs();
  omp_set_num_threads(threads);

  Simulation sim(cfg, der, initial ? &*initial : nullptr);
  Analyser an(analysis_setup(cfg, der));
  an.set_kernel(sim.kernel());  // run.kernel for the analyser's lanes too
  Accumulators acc;
  if (resume) {
    read_checkpoint(ckpt, sim, acc, an);
    result.resumed = true;
    if (!req.quiet)
      err << req.label << "resuming " << path << " from " << ckpt << " at t = " << sim.time() << "\n";
  }
  if (!req.quiet && !resume && der.window_end <= der.window_start)
    err << req.label << "warning: the averaging window is empty (the jet is too short for the default window); "
        << "no /profiles will be written\n";

  const double dt = der.contact.dt;
  SampleBuffers cb;
  const double xi_limit = blowup_overlap_limit(cfg);
  // The observer runs only at the steps that record something (and at any
  // step the engine's blow-up pre-check flags); the per-step sums are taken
  // after each step in the loop below, from the step's pair forces.
  auto records = [&](std::int64_t gs) {
    return (der.timeseries_stride > 0 && gs % der.timeseries_stride == 0) ||
           (der.snapshot_stride > 0 && gs % der.snapshot_stride == 0) ||
           (gs % der.sample_stride == 0 && an.block_of(sim.time()) >= 0);
  };
  sim.set_observer(
      [&](const Simulation& s) {
        check_blowup(s, xi_limit);  // throws RunFailure: the run is written with status failed
        const std::int64_t gs = s.global_step();
        if (der.timeseries_stride > 0 && gs % der.timeseries_stride == 0) {
          const auto& rm = s.removals();
          for (; acc.removals_seen < rm.size(); ++acc.removals_seen) acc.removed_pz += rm[acc.removals_seen].v[2];
          acc.ts.t.push_back(s.time());
          acc.ts.grains.push_back(s.grains_in_run());
          acc.ts.kinetic_energy.push_back(s.kinetic_energy());
          acc.ts.contacts.push_back(s.contacts());
          acc.ts.target_force_z.push_back(s.target_force_z());
          acc.ts.target_impulse_z.push_back(acc.impulse_z);  // over the steps before this one
          acc.ts.grain_momentum_z.push_back(s.grain_momentum_z() + acc.removed_pz);
          if (!std::isfinite(acc.ts.kinetic_energy.back()))
            throw RunFailure("non-finite kinetic energy at t = " + std::to_string(s.time()));
        }
        if (der.snapshot_stride > 0 && gs % der.snapshot_stride == 0) acc.snapshots.push_back(take_snapshot(s));
        if (gs % der.sample_stride == 0 && an.block_of(s.time()) >= 0)
          an.sample(s.time(), sample_view(s, cb, an.setup().dz));
      },
      records);
  // Per step, after it: the pair buffers still hold the step's forces, and
  // the grain count and first-step flag are taken before it.
  auto after_step = [&](bool first, std::int64_t grains_before) {
    const double fz = sim.target_force_z();
    // The same AB2 weights as the grains' velocity update, so the impulse
    // matches their momentum change to round-off.
    acc.impulse_z += first ? dt * fz : dt * (1.5 * fz - 0.5 * acc.last_fz);
    acc.last_fz = fz;
    acc.sum_fz += fz;
    ++acc.fz_steps;
    acc.particle_steps += double(grains_before) + double(sim.wall_particles());
  };

  std::signal(SIGINT, on_signal);
  std::signal(SIGTERM, on_signal);
  // Over a file-size limit write() must fail with EFBIG (reported, exit 1)
  // rather than SIGXFSZ killing the run mid-write.
  std::signal(SIGXFSZ, SIG_IGN);
  g_signal = 0;
  const bool tty = ::isatty(2) != 0;
  // A plain line every 30 s in a log; an ensemble asks its runs for more.
  const char* every_env = std::getenv("GRANJET_PROGRESS_EVERY");
  const double plain_every = every_env ? std::max(0.1, std::atof(every_env)) : 30.0;
  // Testing hook: behave as if SIGINT arrived after this (local) step, so that
  // tests can interrupt a run at exact, repeatable points.
  const char* stop_env = std::getenv("GRANJET_INTERRUPT_AT_STEP");
  const std::int64_t stop_at = stop_env ? std::atoll(stop_env) : -1;
  using clock = std::chrono::steady_clock;
  const auto t0 = clock::now();
  auto last_report = t0;
  const std::int64_t step_begin = sim.step_index();
  const double particle_steps_begin = acc.particle_steps;
  const double wall_before = acc.wall_seconds;
  const std::int64_t rebuilds_before = acc.rebuilds, rebuilds_begin = sim.neighbours().rebuilds();
  acc.sessions += 1;
  acc.threads = threads;
  acc.kernel = kernel_path_name(sim.kernel());
  auto stamp = [&]() {
    acc.wall_seconds = wall_before + std::chrono::duration<double>(clock::now() - t0).count();
    acc.rebuilds = rebuilds_before + (sim.neighbours().rebuilds() - rebuilds_begin);
  };
  auto progress = [&](bool final_line) {
    const double wall = std::chrono::duration<double>(clock::now() - t0).count();
    const double rate = wall > 0 ? double(sim.step_index() - step_begin) / wall : 0.0;
    const double eta = rate > 0 ? double(der.steps - sim.step_index()) / rate : NAN;
    char line[256];
    std::snprintf(line, sizeof line, "%sgrains left %lld/%lld  t = %.1f/%.1f  %.0f steps/s  ETA %s",
                  req.label.c_str(), (long long)sim.grains_in_run(), (long long)sim.grains_total(), sim.time(),
                  der.t_max, rate, final_line ? "0s" : format_duration(eta).c_str());
    if (tty)
      err << "\r" << line << "\033[K" << (final_line ? "\n" : "") << std::flush;
    else
      err << line << "\n" << std::flush;
  };

  // One thread or all of them, window by window (engine/thread_governor.hpp);
  // GRANJET_FIXED_THREADS=1 keeps every step on all of them.
  const bool govern = threads > 1 && !std::getenv("GRANJET_FIXED_THREADS");
  ThreadGovernor governor(threads);
  auto window_start = clock::now();
  bool window_comparable = false;  // the first window may start mid-way (a resumed run)
  try {
    while (!sim.done()) {
      const bool first = sim.first_step_pending();
      const std::int64_t grains_before = sim.grains_in_run();
      const bool limited = govern && sim.threads_for_work() > 1;
      sim.step();
      after_step(first, grains_before);
      if (limited && sim.last_step_threads() == 1) ++acc.steps_on_one_thread;
      window_comparable = window_comparable && limited;
      if (der.checkpoint_stride > 0 && sim.global_step() % der.checkpoint_stride == 0 && !sim.done()) {
        stamp();
        write_checkpoint(ckpt, sim, acc, an, "running");
        window_comparable = false;
      }
      if (govern && sim.step_index() % ThreadGovernor::kWindow == 0) {
        const auto now = clock::now();
        const double per_step = std::chrono::duration<double>(now - window_start).count() / double(ThreadGovernor::kWindow);
        sim.set_thread_limit(governor.next(per_step, window_comparable));
        window_start = now;
        window_comparable = true;
      }
      if (stop_at >= 0 && sim.step_index() == stop_at) g_signal = SIGINT;
      if (g_signal) {
        const int sig = g_signal;
        stamp();
        write_checkpoint(ckpt, sim, acc, an, "interrupted");
        write_run_file(path, sim, acc, an, "interrupted");
        if (!req.quiet && tty) err << "\n";
        err << req.label << "interrupted by signal " << sig << " at t = " << sim.time() << "; checkpoint " << ckpt
            << " kept, rerun the same command to resume\n";
        result.exit_code = 128 + sig;
        return result;
      }
      if (!req.quiet && (sim.step_index() & 63) == 0) {
        const auto now = clock::now();
        const double since = std::chrono::duration<double>(now - last_report).count();
        if ((tty && since >= 0.5) || (!tty && since >= plain_every)) {
          progress(false);
          last_report = now;
        }
      }
    }
  } catch (const RunFailure& e) {
    if (!req.quiet && tty) err << "\n";
    err << req.label << "run failed at t = " << sim.time() << ": " << e.what() << "\n";
    try {
      stamp();
      write_checkpoint(ckpt, sim, acc, an, "failed");
      write_run_file(path, sim, acc, an, "failed");
    } catch (const std::exception& w) {
      err << req.label << "could not write the failed run's file: " << w.what() << "\n";
    }
    result.exit_code = 1;
    return result;
  }
  if (!req.quiet) progress(true);
  const double wall = std::chrono::duration<double>(clock::now() - t0).count();
  stamp();
  write_run_file(path, sim, acc, an, "complete");
  std::error_code ec;
  fs::remove(ckpt, ec);

  if (!req.quiet) {
    std::vector<std::array<double, 3>> vs;
    for (const auto& r : sim.removals()) vs.push_back(r.v);
    const auto ej = ejecta_stats(vs, int(cfg.analysis.psi_bins));
    out << std::fixed << std::setprecision(3);
    out << "granjet run: " << path << " (" << cfg.preset << ", config_hash " << hash << ")\n"
        << "  grains in          " << sim.grains_total() << "\n"
        << "  grains out         " << (sim.grains_total() - sim.grains_in_run()) << " removed, "
        << sim.grains_in_run() << " still in the run\n"
        << "  simulated          t = " << der.t_start << " .. " << sim.time() << " (" << sim.step_index()
        << " steps of dt = " << std::setprecision(6) << dt << std::setprecision(3) << ")\n"
        << "  mean target force  " << (acc.fz_steps ? acc.sum_fz / double(acc.fz_steps) : 0.0) << " m u0^2/d\n"
        << "  mean ejecta angle  " << ej.mean << " deg (sd " << ej.std << ")\n"
        << "  wall time          " << std::setprecision(1) << wall << " s on " << threads << " thread(s), "
        << kernel_path_name(sim.kernel()) << " kernels\n";
    if (acc.steps_on_one_thread > 0)
      out << "                     1 thread for " << acc.steps_on_one_thread << " of the " << sim.step_index()
          << " steps (the thread governor's trials, and while 1 was faster)\n";
    out << "  throughput         " << std::scientific << std::setprecision(3)
        << (wall > 0 ? (acc.particle_steps - particle_steps_begin) / wall : 0.0) << " particle-steps/s\n"
        << std::defaultfloat;
  }
  // GRANJET_PHASE_TIMES=1: where the steps' time went, per thread.
  const auto& phases = sim.phase_times();
  for (std::size_t t = 0; t < phases.size(); ++t) {
    const auto& ph = phases[t];
    auto per = [](double s, double n) { return n > 0 ? 1e9 * s / n : 0.0; };
    char line[320];
    std::snprintf(line, sizeof line,
                  "%sphases, thread %zu: %lld steps; contacts %.2f s (%.2f ns/pair, %.0f pairs/step); barrier %.2f s; "
                  "gather+AB2 %.2f s (%.2f ns/slot); rebuilds %.2f s (%lld)\n",
                  req.label.c_str(), t, (long long)ph.steps, ph.contacts, per(ph.contacts, ph.pairs),
                  ph.steps ? ph.pairs / double(ph.steps) : 0.0, ph.barrier, ph.integrate, per(ph.integrate, ph.slots),
                  ph.rebuild, (long long)(t == 0 ? acc.rebuilds : 0));
    err << line;
  }
  return result;
}

}  // namespace granjet
