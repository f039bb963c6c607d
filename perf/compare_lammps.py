#!/usr/bin/python3
"""granjet against LAMMPS (and LIGGGHTS) on the same rheology jet and the same cores.

One command:

    /usr/bin/python3 perf/compare_lammps.py [--repeats 3] [--ranks 1,2] [--quick]
                                            [--json FILE] [--liggghts]

It runs granjet once for a few steps to get the exact particles of t = 0
(/snapshots/000000) and the resolved configuration (root attribute `config`),
writes a LAMMPS data file and input from them (in a temporary directory, not
in the repository), and then times, interleaved (L, G, L, G, ...), for each
core count n in --ranks (LAMMPS with n MPI ranks, granjet with --threads n):

  (a) the impact window t = 20..70, in particle-steps/s, counting every grain
      and wall particle in the run at every step (as granjet's own summary
      counts them);
  (b) the whole run t = 0..t_max (time to solution, process wall clock).

See perf/README.md ("granjet against LAMMPS") for what is timed and how, and
for what differs between the codes.
"""

from __future__ import annotations

import argparse
import hashlib
import datetime as _dt
import json
import math
import os
import re
import resource
import signal
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import tomllib
from pathlib import Path

import h5py
import numpy as np

REPO = Path(__file__).resolve().parent.parent
DEFAULT_GRANJET = REPO / "build" / "granjet"

# LAMMPS writes one thermo line (step, time, atoms, deleted) every THERMO
# steps and fix evaporate removes every grain outside the domain every EVAP
# steps; equal, so that the atom count of every step is known exactly.
THERMO = 100
EVAP = 100

MPI_ENV = {"OMPI_ALLOW_RUN_AS_ROOT": "1", "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM": "1"}


# ----------------------------------------------------------------------------
# small helpers


def log(msg: str = "") -> None:
    print(msg, flush=True)


def sh(cmd: list[str], **kw) -> str:
    return subprocess.run(cmd, check=True, capture_output=True, text=True, **kw).stdout


def cpu_model() -> str:
    try:
        for line in sh(["lscpu"]).splitlines():
            if line.startswith("Model name:"):
                return line.split(":", 1)[1].strip()
    except Exception:
        pass
    return "unknown"


def cpu_facts() -> dict:
    """What tells two machines with the same model name apart (this VM has
    been a Zen 3 of family 25, AVX2 only, and a Zen 5 with AVX-512, both
    named "AMD EPYC"; granjet is ~2-2.5x slower per step on the first)."""
    facts: dict = {}
    try:
        with open("/proc/cpuinfo") as f:
            first = f.read().split("\n\n", 1)[0]
        kv = {k.strip(): v.strip() for k, _, v in (ln.partition(":") for ln in first.splitlines())}
        facts["family"] = int(kv.get("cpu family", "-1"))
        facts["model"] = int(kv.get("model", "-1"))
        facts["mhz"] = float(kv["cpu MHz"]) if "cpu MHz" in kv else None  # JSON has no NaN
        flags = set(kv.get("flags", "").split())
        facts["simd"] = ("avx512f" if "avx512f" in flags else "avx2" if "avx2" in flags else
                         "sse2" if "sse2" in flags else "unknown")  # off x86 the flags line is "Features"
    except (OSError, ValueError):
        pass
    try:
        for line in sh(["lscpu"]).splitlines():
            if line.startswith("L2 cache:"):
                facts["l2"] = line.split(":", 1)[1].strip()
    except Exception:
        pass
    return facts


def describe_cpu(f: dict) -> str:
    if not f:
        return "(cpu facts unavailable)"
    return (f"family {f.get('family', '?')} model {f.get('model', '?')}, widest SIMD {f.get('simd', '?')}, "
            f"{'%.0f' % f['mhz'] if f.get('mhz') else '?'} MHz, L2 {f.get('l2', '?')}")


def fmt_cmd(cmd: list[str], env: dict | None = None) -> str:
    pre = " ".join(f"{k}={v}" for k, v in (env or {}).items())
    return (pre + " " if pre else "") + " ".join(cmd)


def median(xs):
    xs = [x for x in xs if x is not None and not (isinstance(x, float) and math.isnan(x))]
    return statistics.median(xs) if xs else float("nan")


def cpu_busy_s() -> float:
    """Busy CPU seconds of the whole machine so far (every core, every process), from /proc/stat."""
    try:
        f = Path("/proc/stat").read_text().splitlines()[0].split()[1:]
        j = [int(x) for x in f]
        idle = j[3] + (j[4] if len(j) > 4 else 0)
        return (sum(j[:8]) - idle) / os.sysconf("SC_CLK_TCK")
    except Exception:
        return float("nan")


def others_busy(seconds: float = 2.0) -> float:
    """Cores kept busy by other processes (nothing of ours runs while this samples)."""
    b0, t0 = cpu_busy_s(), time.perf_counter()
    time.sleep(seconds)
    return (cpu_busy_s() - b0) / (time.perf_counter() - t0)


def wait_quiet(limit: float, max_wait: float) -> float:
    """Wait (at most max_wait s) until other processes use less than `limit` cores; return the last sample."""
    t_end = time.time() + max_wait
    busy = others_busy()
    while busy > limit and time.time() < t_end:
        busy = others_busy(5.0)
    return busy


class Timed:
    """Process wall clock, CPU seconds of the (waited-for) children and the load average."""

    quiet_limit = 0.3
    quiet_wait = 0.0
    # build/bench/micro_core_to_core: a cache line's round trip between the two cores (ns), measured
    # just before each run. The VM's two vCPUs are ~90 ns apart in some host phases and ~400 ns in
    # others, and a 2-thread granjet run took ~7.5 s in the first and ~11 s in the second (perf/STEP.md,
    # fifteenth session); LAMMPS's ranks, which share no memory, hardly notice.
    core_probe = None

    def __init__(self, cmd, env=None, cwd=None, stdout=None, timeout=None):
        self.cmd, self.env, self.cwd, self.stdout, self.timeout = cmd, env, cwd, stdout, timeout

    @staticmethod
    def core_round_trip_ns() -> float:
        if Timed.core_probe is None:
            return float("nan")
        try:
            return float(sh([str(Timed.core_probe), "200000"]).strip())
        except (OSError, ValueError, subprocess.CalledProcessError):
            return float("nan")

    def run(self) -> dict:
        busy_before = wait_quiet(Timed.quiet_limit, Timed.quiet_wait) if Timed.quiet_wait > 0 else others_busy()
        round_trip = Timed.core_round_trip_ns()
        load0 = os.getloadavg()
        ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        mb0 = cpu_busy_s()
        full_env = dict(os.environ)
        full_env.update(self.env or {})
        t0 = time.perf_counter()
        # own session, so that a run over its time limit is ended with all its children (mpirun's ranks)
        proc = subprocess.Popen(self.cmd, env=full_env, cwd=self.cwd, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True, start_new_session=True)
        timed_out = False
        try:
            out, err = proc.communicate(timeout=self.timeout)
        except subprocess.TimeoutExpired:
            timed_out = True
            os.killpg(proc.pid, signal.SIGTERM)
            try:
                out, err = proc.communicate(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                out, err = proc.communicate()
        p = subprocess.CompletedProcess(self.cmd, proc.returncode, out, err)
        wall = time.perf_counter() - t0
        mb1 = cpu_busy_s()
        ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        load1 = os.getloadavg()
        if p.returncode != 0 and not timed_out:
            sys.stderr.write(p.stdout[-4000:] + p.stderr[-4000:])
            raise RuntimeError(f"command failed ({p.returncode}): {fmt_cmd(self.cmd, self.env)}")
        if self.stdout:
            Path(self.stdout).write_text(p.stdout + p.stderr)
        cpu = (ru1.ru_utime - ru0.ru_utime) + (ru1.ru_stime - ru0.ru_stime)
        # cores used by everything else on the machine while this ran (the noise)
        others = max(0.0, ((mb1 - mb0) - cpu) / wall) if wall > 0 else float("nan")
        return {"wall_s": wall, "cpu_s": cpu, "load_before": list(load0), "load_after": list(load1),
                "others_cores_before": busy_before, "others_cores_during": others, "timed_out": timed_out,
                "core_round_trip_ns": round_trip, "stdout": p.stdout, "stderr": p.stderr}


# ----------------------------------------------------------------------------
# granjet side


def granjet_info(gj: Path, sets: list[str]) -> str:
    args = [str(gj), "info"]
    for s in sets:
        args += ["--set", s]
    return sh(args)


def granjet_steps(gj: Path, sets: list[str], t_max: float) -> int:
    out = granjet_info(gj, sets + [f"run.t_max={t_max!r}"])
    m = re.search(r"^t_max, steps\s+\S+,\s*(\d+)", out, re.M)
    if not m:
        raise RuntimeError("cannot read the step count from `granjet info`:\n" + out)
    return int(m.group(1))


def compiler_info() -> dict:
    """granjet info does not name its compiler: take it from the build's CMake cache."""
    info = {}
    cache = REPO / "build" / "CMakeCache.txt"
    if cache.exists():
        for line in cache.read_text().splitlines():
            for key in ("CMAKE_CXX_COMPILER:", "CMAKE_BUILD_TYPE:", "CMAKE_CXX_FLAGS_RELEASE:",
                        "CMAKE_CXX_FLAGS:", "GRANJET_NATIVE:"):
                if line.startswith(key):
                    info[key.split(":")[0]] = line.split("=", 1)[1]
    cxx = info.get("CMAKE_CXX_COMPILER", "c++")
    try:
        info["version"] = sh([cxx, "--version"]).splitlines()[0]
    except Exception:
        info["version"] = "unknown"
    flags = info.get("CMAKE_CXX_FLAGS_RELEASE", "") if info.get("CMAKE_BUILD_TYPE") == "Release" else ""
    native = " -march=native" if info.get("GRANJET_NATIVE", "ON").upper() in ("ON", "TRUE", "1") else ""
    info["flags"] = (info.get("CMAKE_CXX_FLAGS", "") + " " + flags + native
                     + " -std=c++20 -ffp-contract=off -fno-fast-math -fopenmp").strip()
    return info


def granjet_ps(h5file: Path, t_from: float, t_to: float) -> tuple[float, dict]:
    """Particle-steps (grains in the run + wall particles, every step) in [t_from, t_to),
    from the run file's time series (one sample every timeseries stride of steps)."""
    with h5py.File(h5file, "r") as f:
        t = f["timeseries/t"][:]
        g = f["timeseries/grains"][:].astype(float)
        c = f["constants"].attrs
        dt = float(c["dt"])
        nw = int(c["wall_particles"])
        t0 = float(c["t_start"])
    steps = np.rint((t - t0) / dt).astype(np.int64)
    s_from, s_to = round((t_from - t0) / dt), round((t_to - t0) / dt)
    ps = 0.0
    for i in range(len(steps)):
        a = steps[i]
        b = steps[i + 1] if i + 1 < len(steps) else a + (steps[1] - steps[0] if len(steps) > 1 else 1)
        lo, hi = max(a, s_from), min(b, s_to)
        if hi > lo:
            ps += (g[i] + nw) * (hi - lo)
    at = {float(x): int(np.interp(x, t, g)) + nw for x in (20.0, 40.0, 70.0, 100.0, 200.0, 300.0, t[-1])
          if x <= t[-1] + 1e-9}
    return ps, at


def parse_summary(text: str) -> dict:
    out = {}
    m = re.search(r"wall time\s+([\d.]+) s on (\d+) thread\(s\), (\S+) kernels", text)
    if m:
        out["loop_wall_s"] = float(m.group(1))
        out["kernel"] = m.group(3)
    m = re.search(r"throughput\s+([\d.eE+-]+) particle-steps/s", text)
    if m:
        out["summary_particle_steps_per_s"] = float(m.group(1))
    return out


# ----------------------------------------------------------------------------
# LAMMPS side


def read_setup(h5file: Path) -> dict:
    with h5py.File(h5file, "r") as f:
        cfg = tomllib.loads(f.attrs["config"] if isinstance(f.attrs["config"], str)
                            else f.attrs["config"].decode())
        c = {k: (v.item() if hasattr(v, "item") else v) for k, v in f["constants"].attrs.items()}
        s = f["snapshots/000000"]
        snap = {k: s[k][:] for k in ("id", "type", "x", "v", "w")}
        snap_t = float(s.attrs.get("t", 0.0))
    if abs(snap_t) > 1e-12:
        raise RuntimeError("snapshot 000000 is not at t = 0")
    return {"config": cfg, "constants": c, "snap": snap}


def wall_bonds(x: np.ndarray) -> list[tuple[int, int]]:
    """Every pair of wall particles at distance 1 +- 1e-6 (the lattice neighbours)."""
    n = len(x)
    d = np.sqrt(((x[:, None, :] - x[None, :, :]) ** 2).sum(-1))
    i, j = np.nonzero(np.triu(np.abs(d - 1.0) < 1e-6, 1))
    return list(zip(i.tolist(), j.tolist()))


def write_lammps_data(setup: dict, path: Path) -> dict:
    s, c = setup["snap"], setup["constants"]
    ids, typ, x, v, w = s["id"], s["type"], s["x"], s["v"], s["w"]
    wall_idx = np.nonzero(typ == 1)[0]
    bonds = [(wall_idx[a], wall_idx[b]) for a, b in wall_bonds(x[wall_idx])]
    if "bonds" in c and len(bonds) != int(c["bonds"]):
        raise RuntimeError(f"{len(bonds)} wall bonds at distance 1 +- 1e-6, granjet has {c['bonds']}")
    R_out, z_min = float(c["R_out"]), float(c["z_min"])
    m = 3.0
    lo = np.array([-(R_out + m), -(R_out + m), z_min - m])
    hi = np.array([R_out + m, R_out + m, max(float(x[:, 2].max()), 1.0) + m])
    dens = repr(6.0 / math.pi)  # diameter 1, mass 1
    lines = [f"granjet t = 0 snapshot: {int((typ == 0).sum())} grains (type 1), "
             f"{len(wall_idx)} wall particles (type 2), lattice-neighbour bonds", "",
             f"{len(ids)} atoms", f"{len(bonds)} bonds", "2 atom types", "1 bond types", "",
             f"{lo[0]!r} {hi[0]!r} xlo xhi", f"{lo[1]!r} {hi[1]!r} ylo yhi", f"{lo[2]!r} {hi[2]!r} zlo zhi",
             "", "Atoms # hybrid sphere bond", ""]
    # atom-ID atom-type x y z diameter density molecule-ID
    for k in range(len(ids)):
        lines.append(f"{int(ids[k]) + 1} {int(typ[k]) + 1} {x[k, 0]!r} {x[k, 1]!r} {x[k, 2]!r} 1.0 {dens} 0")
    lines += ["", "Velocities", ""]
    for k in range(len(ids)):
        lines.append(f"{int(ids[k]) + 1} {v[k, 0]!r} {v[k, 1]!r} {v[k, 2]!r} {w[k, 0]!r} {w[k, 1]!r} {w[k, 2]!r}")
    lines += ["", "Bonds", ""]
    for b, (i, j) in enumerate(bonds):
        lines.append(f"{b + 1} 1 {int(ids[i]) + 1} {int(ids[j]) + 1}")
    path.write_text("\n".join(lines) + "\n")
    return {"atoms": int(len(ids)), "grains": int((typ == 0).sum()), "walls": int(len(wall_idx)),
            "bonds": len(bonds)}


def lammps_params(setup: dict) -> dict:
    cfg, c = setup["config"], setup["constants"]
    ct, tg = cfg["contact"], cfg["target"]
    m_eff = 0.5  # m/2 for two unit masses
    if tg.get("rotation", "free") != "free":
        raise RuntimeError("only target.rotation = \"free\" is mapped to LAMMPS (nve/sphere on the walls)")
    return {"kn": float(ct["k_n"]), "kt": float(ct["k_t"]), "gamma_n": float(ct["eta_n"]) / m_eff,
            "gamma_t": float(ct["eta_t"]) / m_eff, "xmu": float(ct["mu"]), "kp": float(tg["k_p"]),
            "eta_p": float(tg["eta_p"]), "dt": float(c["dt"]), "skin": float(cfg["neighbour"]["skin"]),
            "R_out": float(c["R_out"]), "z_min": float(c["z_min"])}


def write_lammps_input(p: dict, data: Path, path: Path, ranks: int, segments: list[int]) -> None:
    proc = "processors 1 1 2\n" if ranks == 2 else (f"processors 1 1 {ranks}\n" if ranks > 2 else "")
    bal = ""
    if ranks > 1:
        bal = ("balance 1.0 shift z 20 1.0\n"
               "fix bal all balance 1000 1.05 shift z 20 1.05\n")
    runs = "".join(f"run {n}\n" for n in segments)
    text = f"""# generated by perf/compare_lammps.py from granjet's resolved configuration and t = 0 snapshot
units           lj
atom_style      hybrid sphere bond
atom_modify     map array
boundary        f f f
comm_modify     vel yes
{proc}read_data       {data}

# Hooke normal + Cundall-Strack tangential history, gamma = eta / m_eff, m_eff = m/2
pair_style      gran/hooke/history {p['kn']!r} {p['kt']!r} {p['gamma_n']!r} {p['gamma_t']!r} {p['xmu']!r} 1
pair_coeff      * *
# lattice-neighbour bonds: E = K (r - r0)^2, K = k_p/2 (no damped bond style in this LAMMPS)
bond_style      harmonic
bond_coeff      1 {p['kp'] / 2!r} 1.0

neighbor        {p['skin']!r} bin
neigh_modify    delay 0 every 1 check yes exclude type 2 2

group           grains type 1
group           walls type 2
# tethers: F = -k_p (r - r0) - eta_p v
fix             tether walls spring/self {p['kp']!r}
fix             visc walls viscous {p['eta_p']!r}
# velocity Verlet (granjet: AB2)
fix             int all nve/sphere

# removal: every grain outside R_out or below z_min, every {EVAP} steps
# (M larger than any count, so fix evaporate deletes all of them, not a random few)
region          rcyl cylinder z 0 0 {p['R_out']!r} INF INF side out
region          rlow block INF INF INF INF INF {p['z_min']!r}
region          rout union 2 rcyl rlow
fix             evap grains evaporate {EVAP} 1000000000 rout 4242
{bal}
timestep        {p['dt']!r}
thermo_style    custom step time atoms f_evap
thermo          {THERMO}
thermo_modify   lost ignore flush no
{runs}"""
    path.write_text(text)


def parse_lammps_log(text: str) -> dict:
    """Thermo rows (step, time, atoms, evaporated) and each run's loop time."""
    rows = {}
    loops = []
    in_thermo = False
    for line in text.splitlines():
        if line.startswith("Step "):
            in_thermo = True
            continue
        if line.startswith("Loop time of"):
            in_thermo = False
            m = re.match(r"Loop time of ([\d.eE+-]+) on (\d+) procs for (\d+) steps with (\d+) atoms", line)
            if m:
                loops.append({"loop_s": float(m.group(1)), "procs": int(m.group(2)),
                              "steps": int(m.group(3)), "atoms": int(m.group(4))})
            continue
        m = re.match(r"([\d.]+)% CPU use with (\d+) MPI tasks", line)
        if m and loops:
            loops[-1]["cpu_pct"] = float(m.group(1))
            loops[-1]["tasks"] = int(m.group(2))
            continue
        if in_thermo:
            f = line.split()
            if len(f) == 4:
                try:
                    rows[int(f[0])] = (float(f[1]), int(f[2]), int(float(f[3])))
                except ValueError:
                    in_thermo = False
    steps = sorted(rows)
    return {"steps": steps, "rows": rows, "loops": loops}


def lammps_ps(parsed: dict, s_from: int, s_to: int) -> float:
    """Sum over steps in (s_from, s_to] of the atoms in the run (the count of the last
    thermo row before a step: atoms change only at the evaporation steps, which are
    thermo steps)."""
    st = parsed["steps"]
    ps = 0.0
    for a, b in zip(st[:-1], st[1:]):
        lo, hi = max(a, s_from), min(b, s_to)
        if hi > lo:
            ps += parsed["rows"][a][1] * (hi - lo)
    return ps


# ----------------------------------------------------------------------------
# LIGGGHTS side (tethered wall particles, no bonds: this LIGGGHTS has no bond styles)


def write_liggghts_input(p: dict, setup: dict, d: Path, ranks: int, segments: list[int]) -> Path:
    """LIGGGHTS 3.8 (Debian): the same contact law (hooke/stiffness, damping x m_eff, tangential history),
    tethers, velocity Verlet; no bonds (no bond styles in this build), no fix evaporate and no fix balance:
    grains are removed when they leave the box |x|, |y| <= R_out, z >= z_min (a square, not the cylinder),
    and 2 ranks split the box at x = 0, balanced by the jet's symmetry."""
    s = setup["snap"]
    typ, x, v, w, ids = s["type"], s["x"], s["v"], s["w"], s["id"]
    R_out, z_min = p["R_out"], p["z_min"]
    lo = [-R_out, -R_out, z_min]
    hi = [R_out, R_out, float(x[:, 2].max()) + 3.0]
    dens = repr(6.0 / math.pi)
    lines = ["granjet t = 0 snapshot for LIGGGHTS", "", f"{len(ids)} atoms", "2 atom types", "",
             f"{lo[0]!r} {hi[0]!r} xlo xhi", f"{lo[1]!r} {hi[1]!r} ylo yhi", f"{lo[2]!r} {hi[2]!r} zlo zhi",
             "", "Atoms", ""]
    # atom_style granular: atom-ID atom-type diameter density x y z
    for k in range(len(ids)):
        lines.append(f"{int(ids[k]) + 1} {int(typ[k]) + 1} 1.0 {dens} {x[k, 0]!r} {x[k, 1]!r} {x[k, 2]!r}")
    lines += ["", "Velocities", ""]
    for k in range(len(ids)):
        lines.append(f"{int(ids[k]) + 1} {v[k, 0]!r} {v[k, 1]!r} {v[k, 2]!r} {w[k, 0]!r} {w[k, 1]!r} {w[k, 2]!r}")
    data = d / "liggghts.data"
    data.write_text("\n".join(lines) + "\n")
    pm = lambda val: " ".join([repr(val)] * 4)  # noqa: E731  (2 x 2 type-pair matrix)
    runs = "".join(f"run {n}\n" for n in segments)
    proc = f"processors {ranks} 1 1\n" if ranks > 1 else ""
    inp = d / "in.liggghts"
    inp.write_text(f"""# generated by perf/compare_lammps.py: LIGGGHTS, tethers but no bonds
atom_style      granular
atom_modify     map array
boundary        f f f
newton          off
communicate     single vel yes
units           lj
{proc}read_data       {data}
neighbor        {p['skin']!r} bin
neigh_modify    delay 0 every 1 check yes exclude type 2 2
fix m1 all property/global kn peratomtypepair 2 {pm(p['kn'])}
fix m2 all property/global kt peratomtypepair 2 {pm(p['kt'])}
fix m3 all property/global gamman peratomtypepair 2 {pm(p['gamma_n'])}
fix m4 all property/global gammat peratomtypepair 2 {pm(p['gamma_t'])}
fix m5 all property/global coefficientFriction peratomtypepair 2 {pm(p['xmu'])}
pair_style      gran model hooke/stiffness tangential history absolute_damping off tangential_damping on
pair_coeff      * *
group           grains type 1
group           walls type 2
fix             tether walls spring/self {p['kp']!r}
fix             visc walls viscous {p['eta_p']!r}
fix             int all nve/sphere
timestep        {p['dt']!r}
thermo_style    custom step time atoms
thermo          {THERMO}
thermo_modify   lost ignore norm no
{runs}""")
    return inp


def parse_thermo3(text: str) -> dict:
    """LIGGGHTS log: thermo rows (step time atoms) and loop times."""
    rows, loops, in_th = {}, [], False
    for line in text.splitlines():
        t = line.strip()
        if t.startswith("Step "):
            in_th = True
            continue
        if t.startswith("Loop time of"):
            in_th = False
            m = re.match(r"Loop time of ([\d.eE+-]+) on (\d+) procs for (\d+) steps", t)
            if m:
                loops.append({"loop_s": float(m.group(1)), "steps": int(m.group(3))})
            continue
        f = t.split()
        if in_th and len(f) == 3:
            try:
                rows[int(f[0])] = (float(f[1]), int(f[2]), 0)
            except ValueError:
                in_th = False
    return {"rows": rows, "steps": sorted(rows), "loops": loops}


# ----------------------------------------------------------------------------


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=3, help="timed runs of each code and core count (default 3)")
    ap.add_argument("--ranks", default="1,2", help="LAMMPS MPI ranks = granjet threads, comma separated")
    ap.add_argument("--quick", action="store_true", help="smoke run: a 4,000-grain jet to t = 120")
    ap.add_argument("--json", help="write the results to this file")
    ap.add_argument("--granjet", default=str(DEFAULT_GRANJET), help="granjet binary (default build/granjet)")
    ap.add_argument("--lmp", default="lmp", help="LAMMPS binary (default lmp)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="extra granjet setting, applied to both codes (repeatable)")
    ap.add_argument("--t-max", type=float, help="end of the whole run (default 400; 120 with --quick)")
    ap.add_argument("--window", default="20,70", help="impact window t0,t1 (default 20,70)")
    ap.add_argument("--lammps-full", choices=["auto", "always", "never"], default="auto",
                    help="run LAMMPS to t_max (always), or only to the window's end and extrapolate the "
                         "rest at its window rate (never); auto: full unless the first LAMMPS run's estimate "
                         "of the full run exceeds --lammps-max-s")
    ap.add_argument("--lammps-max-s", type=float, default=900.0,
                    help="auto: longest full LAMMPS run accepted, seconds (default 900)")
    ap.add_argument("--quiet-wait", type=float, default=120.0,
                    help="before each timed run wait up to this many seconds for other processes to use less "
                         "than --quiet-limit cores (default 120; 0: do not wait)")
    ap.add_argument("--quiet-limit", type=float, default=0.3, help="cores (default 0.3)")
    ap.add_argument("--full-ranks", help="core counts whose whole run is timed to t_max (default: all of "
                    "--ranks); the others run to the window's end and their time to solution is extrapolated")
    ap.add_argument("--max-run-s", type=float, default=1800.0,
                    help="a run longer than this is ended; its time to solution is then extrapolated from "
                         "its window (default 1800)")
    ap.add_argument("--liggghts", action="store_true", help="also time LIGGGHTS (tethers only, no bonds)")
    ap.add_argument("--liggghts-ranks", default="1", help="core counts for LIGGGHTS (default 1)")
    ap.add_argument("--summarize", metavar="PARTIAL_JSON",
                    help="do not time: print (and with --json write) the medians of the runs in a partial results "
                         "file (the --json FILE.partial written after every repeat), e.g. of an interrupted "
                         "comparison; give --granjet the binary that was timed (its work dir's copy)")
    ap.add_argument("--workdir", help="directory for the generated inputs and run files (default: a temp dir)")
    ap.add_argument("--keep", action="store_true", help="keep the work directory")
    a = ap.parse_args()

    Timed.quiet_limit, Timed.quiet_wait = a.quiet_limit, a.quiet_wait
    gj = Path(a.granjet)
    for _ in range(60):
        if gj.exists():
            break
        log(f"waiting for {gj} (being built?)")
        time.sleep(30)
    if not gj.exists():
        log(f"{gj} not found")
        return 1
    if not shutil.which(a.lmp):
        log(f"{a.lmp} not found: apt-get install -y lammps openmpi-bin")
        return 1
    ranks = [int(r) for r in a.ranks.split(",") if r.strip()]
    if any(r > 1 for r in ranks) and not shutil.which("mpirun"):
        log("mpirun not found: apt-get install -y openmpi-bin")
        return 1
    full_ranks = [int(r) for r in a.full_ranks.split(",") if r.strip()] if a.full_ranks else list(ranks)
    lig_ranks = [int(r) for r in a.liggghts_ranks.split(",") if r.strip()]
    t_w0, t_w1 = (float(s) for s in a.window.split(","))
    t_max = a.t_max if a.t_max is not None else (120.0 if a.quick else 400.0)
    sets = (["jet.grains=4000"] if a.quick else []) + list(a.set)

    work = Path(a.workdir) if a.workdir else Path(tempfile.mkdtemp(prefix="granjet_vs_lammps_"))
    work.mkdir(parents=True, exist_ok=True)
    # Time a private copy: others rebuild build/granjet in this tree while the comparison runs.
    gj_src = gj
    for attempt in range(20):
        try:
            if gj_src.stat().st_mtime > time.time() - 5:
                raise OSError("just written")
            shutil.copy2(gj_src, work / "granjet")
            sh([str(work / "granjet"), "info"])
            break
        except (OSError, subprocess.CalledProcessError):
            log(f"{gj_src} is being rebuilt; retrying in 15 s")
            time.sleep(15)
    else:
        log(f"cannot copy a working {gj_src}")
        return 1
    gj = work / "granjet"
    probe = gj_src.parent / "bench" / "micro_core_to_core"
    if probe.exists():
        shutil.copy2(probe, work / "micro_core_to_core")
        Timed.core_probe = work / "micro_core_to_core"
    gj_sha = hashlib.sha256(gj.read_bytes()).hexdigest()[:16]
    try:
        git_rev = sh(["git", "-C", str(REPO), "describe", "--always", "--dirty"]).strip()
    except Exception:
        git_rev = "?"

    # ---- what runs where
    info_txt = granjet_info(gj, sets)
    comp = compiler_info()
    lmp_h = sh([a.lmp, "-h"])
    lmp_version = next((ln.strip() for ln in lmp_h.splitlines() if "Large-scale" in ln), "?")
    lmp_compiler = next((ln.split(":", 1)[1].strip() for ln in lmp_h.splitlines() if ln.startswith("Compiler:")), "?")
    if "GRANULAR" not in lmp_h:
        log("this LAMMPS has no GRANULAR package")
        return 1
    machine = {"cpu": cpu_model(), "cpu_facts": cpu_facts(), "cores": os.cpu_count(),
               "loadavg_start": list(os.getloadavg()), "date": _dt.datetime.now().isoformat(timespec="seconds")}
    log("== granjet against LAMMPS: the same jet, the same cores")
    log(f"machine    {machine['cpu']}, {machine['cores']} cores, load average {machine['loadavg_start']}")
    log(f"cpu        {describe_cpu(machine['cpu_facts'])}")
    log(f"granjet    {gj_src} (copied, sha256 {gj_sha}, tree {git_rev})\n" + "".join("           " + ln + "\n" for ln in info_txt.splitlines()[:3]).rstrip())
    log(f"compiler   {comp['version']} ({comp.get('CMAKE_BUILD_TYPE', '?')}: {comp['flags']})")
    log(f"LAMMPS     {shutil.which(a.lmp)}: {lmp_version.strip()}, {lmp_compiler}")
    log(f"work dir   {work}")

    # ---- the exact particles of t = 0 and the resolved configuration
    steps_w0 = granjet_steps(gj, sets, t_w0)
    steps_w1 = granjet_steps(gj, sets, t_w1)
    steps_full = granjet_steps(gj, sets, t_max)
    init = work / "init.h5"
    prep = [str(gj), "run", "--set", "run.steps=1", "--set", "output.checkpoint_every=0",
            "--output", str(init), "--overwrite", "--quiet", "--threads", "1"]
    for s in sets:
        prep[2:2] = ["--set", s]
    sh(prep)
    setup = read_setup(init)
    p = lammps_params(setup)
    data = work / "jet.data"
    counts = write_lammps_data(setup, data)
    log(f"jet        {counts['grains']} grains + {counts['walls']} wall particles, {counts['bonds']} bonds; "
        f"dt = {p['dt']!r}; rigid_jet = {setup['config']['run'].get('rigid_jet')}")
    log(f"steps      t = 0..{t_w0:g}: {steps_w0}, {t_w0:g}..{t_w1:g}: {steps_w1 - steps_w0}, "
        f"0..{t_max:g}: {steps_full}")

    def gj_cmd(t_end: float, out: Path, n: int) -> list[str]:
        c = [str(gj), "run"]
        for s in sets:
            c += ["--set", s]
        return c + ["--set", f"run.t_max={t_end!r}", "--set", "output.checkpoint_every=0",
                    "--output", str(out), "--overwrite", "--threads", str(n)]

    def lmp_cmd(n: int, inp: Path, logf: Path, exe: str = a.lmp) -> tuple[list[str], dict]:
        base = [exe, "-in", str(inp), "-log", str(logf), "-screen", "none", "-echo", "none"]
        if exe == a.lmp:
            base.append("-nocite")
        if n == 1:
            return base, {}
        return ["mpirun", "-np", str(n), "--bind-to", "none"] + base, MPI_ENV

    full_mode = {"always": True, "never": False, "auto": None}[a.lammps_full]
    seg_full = [steps_w0, steps_w1 - steps_w0, steps_full - steps_w1]
    seg_window = [steps_w0, steps_w1 - steps_w0]

    def lammps_input(n: int, full: bool) -> Path:
        inp = work / f"in.jet.{n}ranks.{'full' if full else 'window'}"
        if not inp.exists():
            write_lammps_input(p, data, inp, n, seg_full if full else seg_window)
        return inp

    commands = {}
    results = {n: {"lammps": [], "granjet": [], "liggghts": []} for n in ranks}
    lig_inputs = {}

    def run_lammps(n: int, r: int) -> dict:
        full = bool(full_mode) and n in full_ranks
        inp = lammps_input(n, full)
        logf = work / f"lammps.{n}.{r}.log"
        cmd, env = lmp_cmd(n, inp, logf)
        commands.setdefault(f"lammps_{n}_{'full' if full else 'window'}", fmt_cmd(cmd, env))
        res = Timed(cmd, env=env, timeout=a.max_run_s).run()
        parsed = parse_lammps_log(logf.read_text())
        loops = parsed["loops"]
        rows = parsed["rows"]
        if res["timed_out"] and len(loops) >= 2:
            log(f"  LAMMPS {n} rank(s): ended after {res['wall_s']:.0f} s (--max-run-s); "
                "its time to solution is extrapolated from its window")
            full = False
            # the process time to the window's end: its two loops (the set-up, about a second, left out)
            res["wall_s"] = loops[0]["loop_s"] + loops[1]["loop_s"]
        elif len(loops) != (3 if full else 2):
            raise RuntimeError(f"LAMMPS log {logf}: {len(loops)} runs")
        ps_w = lammps_ps(parsed, steps_w0, steps_w1)
        win_s = loops[1]["loop_s"]
        win_cpu = win_s * loops[1].get("cpu_pct", float("nan")) / 100.0 * loops[1].get("tasks", n)
        last = parsed["steps"][-1]
        n0 = rows[parsed["steps"][0]][1]
        lost = n0 - rows[last][1] - rows[last][2]
        at = {}
        for tt in (20.0, 40.0, 70.0, 100.0, 200.0, 300.0):
            st = min(parsed["steps"], key=lambda s_: abs(s_ - tt / p["dt"]))
            if abs(st * p["dt"] - tt) < 0.5:
                at[tt] = rows[st][1]
        at[rows[last][0]] = rows[last][1]
        out = {"repeat": r, "full": full, "process_wall_s": res["wall_s"], "cpu_s": res["cpu_s"],
               "load_before": res["load_before"], "load_after": res["load_after"],
               "others_cores_before": res["others_cores_before"], "others_cores_during": res["others_cores_during"],
               "core_round_trip_ns": res["core_round_trip_ns"], "loop_s": [lp["loop_s"] for lp in loops], "window_s": win_s, "window_ps": ps_w,
               "window_rate": ps_w / win_s, "window_cpu_s": win_cpu, "window_rate_per_cpu_s": ps_w / win_cpu, "atoms_at": at, "lost_atoms": lost,
               "ps_total_measured": lammps_ps(parsed, 0, last), "ps_to_window_end": lammps_ps(parsed, 0, steps_w1)}
        if full:
            out["time_to_solution_s"] = res["wall_s"]
        log(f"  LAMMPS  {n} rank(s), repeat {r}: window {win_s:.2f} s = {ps_w / win_s:.3e} particle-steps/s; "
            f"process {res['wall_s']:.1f} s{' (to t = %g)' % t_max if full else ' (to t = %g)' % t_w1}; "
            f"atoms {at}; lost {lost}; load {res['load_before'][0]:.2f}, "
            f"others {res['others_cores_before']:.2f}/{res['others_cores_during']:.2f} cores before/during; "
            f"core round trip {res['core_round_trip_ns']:.0f} ns")
        return out

    def run_granjet(n: int, r: int) -> dict:
        out = {"repeat": r}
        files = {}
        legs = [("w0", t_w0), ("w1", t_w1)] + ([("full", t_max)] if n in full_ranks else [])
        for label, t_end in legs:
            h5 = work / f"granjet.{n}.{label}.h5"
            cmd = gj_cmd(t_end, h5, n)
            commands.setdefault(f"granjet_{n}_{label}", fmt_cmd(cmd))
            res = Timed(cmd, timeout=a.max_run_s if label == "full" else None).run()
            if res["timed_out"]:
                log(f"  granjet {n} thread(s): the whole run ended after {res['wall_s']:.0f} s (--max-run-s); "
                    "its time to solution is extrapolated from its window")
                break
            out[label] = {"process_wall_s": res["wall_s"], "cpu_s": res["cpu_s"],
                          "load_before": res["load_before"], "load_after": res["load_after"],
                          "others_cores_before": res["others_cores_before"],
                          "others_cores_during": res["others_cores_during"],
                          "core_round_trip_ns": res["core_round_trip_ns"],
                          **parse_summary(res["stdout"])}
            files[label] = h5
        ps_w, at = granjet_ps(files["w1"], t_w0, t_w1)
        win = out["w1"]["process_wall_s"] - out["w0"]["process_wall_s"]
        win_loop = out["w1"].get("loop_wall_s", float("nan")) - out["w0"].get("loop_wall_s", float("nan"))
        win_cpu = out["w1"]["cpu_s"] - out["w0"]["cpu_s"]
        out.update({"window_s": win, "window_loop_s": win_loop, "window_ps": ps_w, "window_rate": ps_w / win,
                    "window_cpu_s": win_cpu, "window_rate_per_cpu_s": ps_w / win_cpu if win_cpu > 0 else float("nan"),
                    "full_run": "full" in files, "atoms_at": at})
        tts = "extrapolated later"
        if "full" in files:
            ps_tot, at = granjet_ps(files["full"], 0.0, t_max + 1.0)
            ps_after, _ = granjet_ps(files["full"], t_w1, t_max + 1.0)
            out.update({"time_to_solution_s": out["full"]["process_wall_s"], "ps_total": ps_tot,
                        "ps_after_window": ps_after, "atoms_at": at,
                        # the extrapolation LAMMPS may get, applied to granjet: a check of the method
                        "extrapolated_time_to_solution_s": out["w1"]["process_wall_s"] + ps_after / (ps_w / win)})
            tts = f"{out['time_to_solution_s']:.1f} s (summary " \
                  f"{out['full'].get('summary_particle_steps_per_s', float('nan')):.3e} particle-steps/s)"
        log(f"  granjet {n} thread(s), repeat {r}: window {win:.2f} s = {ps_w / win:.3e} particle-steps/s; "
            f"time to solution {tts}; particles {at}; load {out['w0']['load_before'][0]:.2f}, others during "
            f"{'/'.join('%.2f' % out[k]['others_cores_during'] for k in ('w0', 'w1', 'full') if k in out)} cores; "
            f"core round trip {'/'.join('%.0f' % out[k]['core_round_trip_ns'] for k in ('w0', 'w1', 'full') if k in out)} ns")
        return out

    def run_liggghts(n: int, r: int) -> dict:
        if n not in lig_inputs:
            d = work / f"liggghts{n}"
            d.mkdir(exist_ok=True)
            lig_inputs[n] = write_liggghts_input(p, setup, d, n, seg_window)
        logf = work / f"liggghts.{n}.{r}.log"
        cmd, env = lmp_cmd(n, lig_inputs[n], logf, exe="liggghts")
        commands.setdefault(f"liggghts_{n}_window", fmt_cmd(cmd, env))
        res = Timed(cmd, env=env).run()
        parsed = parse_thermo3(logf.read_text())
        if len(parsed["loops"]) != 2:
            raise RuntimeError(f"LIGGGHTS log {logf}: {len(parsed['loops'])} runs")
        win_s = parsed["loops"][1]["loop_s"]
        ps_w = lammps_ps(parsed, steps_w0, steps_w1)
        rows = parsed["rows"]
        at = {}
        for tt in (t_w0, 0.5 * (t_w0 + t_w1), t_w1):
            st = min(parsed["steps"], key=lambda s_: abs(s_ - tt / p["dt"]))
            at[tt] = rows[st][1]
        out = {"repeat": r, "process_wall_s": res["wall_s"], "cpu_s": res["cpu_s"],
               "load_before": res["load_before"], "others_cores_before": res["others_cores_before"],
               "others_cores_during": res["others_cores_during"], "window_s": win_s, "window_ps": ps_w,
               "window_rate": ps_w / win_s, "atoms_at": at}
        log(f"  LIGGGHTS {n} rank(s), repeat {r}: window {win_s:.2f} s = {out['window_rate']:.3e} "
            f"particle-steps/s; process {res['wall_s']:.1f} s (to t = {t_w1:g}); atoms {at}; "
            f"others {res['others_cores_before']:.2f}/{res['others_cores_during']:.2f} cores")
        return out

    # ---- auto: a pilot LAMMPS run of t = 0..t_w0 on the fewest cores (also a warm-up) decides whether
    # LAMMPS runs to t_max; the impact costs about 1.5x per particle-step what the free jet does
    # (measured on the 4,000-grain jet), and every atom is counted to the end (an upper bound)
    pilot = None
    partial = json.loads(Path(a.summarize).read_text()) if a.summarize else None
    if partial:
        pilot = partial.get("pilot")
        full_mode = True
    if full_mode is None:
        inp = work / "in.jet.pilot"
        write_lammps_input(p, data, inp, 1, [steps_w0])
        cmd, env = lmp_cmd(1, inp, work / "lammps.pilot.log")
        res = Timed(cmd, env=env).run()
        lp = parse_lammps_log((work / "lammps.pilot.log").read_text())["loops"][0]
        rate0 = counts["atoms"] * lp["steps"] / lp["loop_s"]
        est = 1.5 * counts["atoms"] * steps_full / rate0 / min(ranks)
        full_mode = est <= a.lammps_max_s
        pilot = {"loop_s": lp["loop_s"], "rate": rate0, "estimated_full_s": est, "full": full_mode}
        log(f"pilot      LAMMPS t = 0..{t_w0:g} on 1 rank: {rate0:.3e} particle-steps/s; a full run on "
            f"{min(ranks)} rank(s) would take at most about {est:.0f} s: "
            + ("LAMMPS runs to t_max" if full_mode else
               f"more than {a.lammps_max_s:g} s, so LAMMPS runs to t = {t_w1:g} and the rest is extrapolated"))

    def dump_partial() -> None:
        if a.json:
            Path(a.json).parent.mkdir(parents=True, exist_ok=True)
            Path(a.json + ".partial").write_text(json.dumps(
                {"partial": True, "machine": machine, "commands": commands, "pilot": pilot,
                 "granjet_binary": {"source": str(gj_src), "sha256_16": gj_sha, "tree": git_rev},
                 "runs": {str(k): v for k, v in results.items()}}, indent=1, default=float) + "\n")

    # ---- interleaved: for every repeat and core count, LAMMPS then granjet
    if partial:
        commands.update(partial.get("commands", {}))
        machine = partial.get("machine", machine)
        results = {int(k): v for k, v in partial["runs"].items() if v["lammps"] and v["granjet"]}
        ranks = sorted(results)
        a.repeats = 0
        done = {n: min(len(results[n]["lammps"]), len(results[n]["granjet"])) for n in ranks}
        for n in ranks:
            results[n]["lammps"] = results[n]["lammps"][:done[n]]
            results[n]["granjet"] = results[n]["granjet"][:done[n]]
        log(f"\n== summarizing {a.summarize}: repeats done per core count {done}")
        a.repeats = max(done.values())
    else:
        log(f"\n== timing: {a.repeats} repeats, interleaved (LAMMPS, granjet) per core count {ranks}")
    for r in range(1, (0 if partial else a.repeats) + 1):
        for n in ranks:
            results[n]["lammps"].append(run_lammps(n, r))
            results[n]["granjet"].append(run_granjet(n, r))
            if a.liggghts and n in lig_ranks:
                try:
                    results[n]["liggghts"].append(run_liggghts(n, r))
                except Exception as e:  # LIGGGHTS is optional
                    log(f"  LIGGGHTS failed: {e}")
                    a.liggghts = False
            dump_partial()

    # ---- summary
    summary = {}
    log("\n== results (medians of %d; load = 1-min load average before the run, others = cores used by "
        "other processes during it)" % a.repeats)
    hdr = f"{'cores':>5} | {'code':<8} | {'window s':>9} | {'window particle-steps/s':>23} | " \
          f"{'time to solution s':>24} | {'load':>5} | {'others':>6}"
    log(hdr)
    log("-" * len(hdr))
    for n in ranks:
        L, G, LG = results[n]["lammps"], results[n]["granjet"], results[n]["liggghts"]
        # particle-steps after the window: granjet's whole runs (deterministic: the same at every thread
        # count), else LAMMPS's whole runs
        all_g = [g for m in ranks for g in results[m]["granjet"] if "ps_after_window" in g]
        all_l = [lr for m in ranks for lr in results[m]["lammps"] if lr["full"]]
        g_ps_after = median([g["ps_after_window"] for g in all_g]) if all_g else \
            median([lr["ps_total_measured"] - lr["ps_to_window_end"] for lr in all_l])
        g_tts, g_extrap = [], False
        for g in G:
            if "time_to_solution_s" in g:
                g_tts.append(g["time_to_solution_s"])
            else:
                g_extrap = True
                g["time_to_solution_extrapolated_s"] = g["w1"]["process_wall_s"] + g_ps_after / g["window_rate"]
                g_tts.append(g["time_to_solution_extrapolated_s"])
        l_tts = []
        extrap = False
        for lr in L:
            if lr["full"]:
                l_tts.append(lr["time_to_solution_s"])
            else:
                extrap = True
                lr["time_to_solution_extrapolated_s"] = lr["process_wall_s"] + g_ps_after / lr["window_rate"]
                l_tts.append(lr["time_to_solution_extrapolated_s"])
        s = {"lammps_window_s": median([x["window_s"] for x in L]),
             "lammps_window_rate": median([x["window_rate"] for x in L]),
             "lammps_time_to_solution_s": median(l_tts), "lammps_time_to_solution_extrapolated": extrap,
             "lammps_window_rate_per_cpu_s": median([x["window_rate_per_cpu_s"] for x in L]),
             "granjet_window_rate_per_cpu_s": median([x["window_rate_per_cpu_s"] for x in G]),
             "granjet_window_s": median([x["window_s"] for x in G]),
             "granjet_window_rate": median([x["window_rate"] for x in G]),
             "granjet_time_to_solution_s": median(g_tts), "granjet_time_to_solution_extrapolated": g_extrap,
             "granjet_extrapolated_time_to_solution_s": median([x.get("extrapolated_time_to_solution_s")
                                                                for x in G]),
             "others_cores_during_median": median([x["others_cores_during"] for x in L]
                                                  + [x[k]["others_cores_during"] for x in G for k in ("w0", "w1", "full") if k in x]),
             "load_median": median([x["load_before"][0] for x in L] + [x["w0"]["load_before"][0] for x in G]),
             "core_round_trip_ns_median": median([x[k]["core_round_trip_ns"] for x in G for k in ("w0", "w1", "full")
                                                  if k in x])}
        s["window_rate_ratio_granjet_over_lammps"] = s["granjet_window_rate"] / s["lammps_window_rate"]
        s["time_to_solution_ratio_lammps_over_granjet"] = s["lammps_time_to_solution_s"] / s["granjet_time_to_solution_s"]
        # The performance issue's (a) is against LAMMPS's best repeat. And the ratios of each interleaved
        # pair (LAMMPS repeat k, then granjet repeat k): the two runs of a pair are minutes apart, so
        # they share more of the host's phase than the two codes' medians do.
        s["lammps_best_window_rate"] = max(x["window_rate"] for x in L)
        s["window_rate_ratio_granjet_over_lammps_best"] = s["granjet_window_rate"] / s["lammps_best_window_rate"]
        pairs = range(min(len(L), len(G)))
        s["paired_window_rate_ratios"] = [G[k]["window_rate"] / L[k]["window_rate"] for k in pairs]
        s["paired_time_to_solution_ratios"] = [l_tts[k] / g_tts[k] for k in pairs]
        if LG:
            s["liggghts_window_rate"] = median([x["window_rate"] for x in LG])
            s["window_rate_ratio_granjet_over_liggghts"] = s["granjet_window_rate"] / s["liggghts_window_rate"]
        summary[n] = s
        lt = f"{s['lammps_time_to_solution_s']:.1f}" + (" (extrapolated)" if extrap else "")
        log(f"{n:>5} | {'LAMMPS':<8} | {s['lammps_window_s']:>9.2f} | {s['lammps_window_rate']:>23.3e} | "
            f"{lt:>24} | {median([x['load_before'][0] for x in L]):>5.2f} | "
            f"{median([x['others_cores_during'] for x in L]):>6.2f}")
        gt = f"{s['granjet_time_to_solution_s']:.1f}" + (" (extrapolated)" if g_extrap else "")
        log(f"{n:>5} | {'granjet':<8} | {s['granjet_window_s']:>9.2f} | {s['granjet_window_rate']:>23.3e} | "
            f"{gt:>24} | {median([x['w0']['load_before'][0] for x in G]):>5.2f} | "
            f"{median([x[k]['others_cores_during'] for x in G for k in ('w0', 'w1', 'full') if k in x]):>6.2f}")
        if LG:
            log(f"{n:>5} | {'LIGGGHTS':<8} | {median([x['window_s'] for x in LG]):>9.2f} | "
                f"{s['liggghts_window_rate']:>23.3e} | {'-':>24} | {median([x['load_before'][0] for x in LG]):>5.2f} | "
                f"{median([x['others_cores_during'] for x in LG]):>6.2f}")
        log(f"{n:>5} | ratio    | window rate granjet/LAMMPS = {s['window_rate_ratio_granjet_over_lammps']:.2f}; "
            f"time to solution LAMMPS/granjet = {s['time_to_solution_ratio_lammps_over_granjet']:.2f}"
            + (f"; window rate granjet/LIGGGHTS = {s['window_rate_ratio_granjet_over_liggghts']:.2f}" if LG else ""))
        log(f"{'':>5} | best     | window rate granjet/LAMMPS's best repeat ({s['lammps_best_window_rate']:.3e}) = "
            f"{s['window_rate_ratio_granjet_over_lammps_best']:.2f}")
        log(f"{'':>5} | paired   | per interleaved pair (LAMMPS repeat k, then granjet repeat k): window "
            + ", ".join(f"{r:.2f}" for r in s["paired_window_rate_ratios"])
            + f" (median {median(s['paired_window_rate_ratios']):.2f}); time to solution "
            + ", ".join(f"{r:.2f}" for r in s["paired_time_to_solution_ratios"])
            + f" (median {median(s['paired_time_to_solution_ratios']):.2f})")
        log(f"{'':>5} | CPU-time | window particle-steps per CPU-second (less sensitive to other load): "
            f"LAMMPS {s['lammps_window_rate_per_cpu_s']:.3e}, granjet {s['granjet_window_rate_per_cpu_s']:.3e}, "
            f"ratio {s['granjet_window_rate_per_cpu_s'] / s['lammps_window_rate_per_cpu_s']:.2f}")
        if not math.isnan(s["core_round_trip_ns_median"]):
            log(f"{'':>5} | cores    | a cache line's round trip between the cores before granjet's runs: median "
                f"{s['core_round_trip_ns_median']:.0f} ns (build/bench/micro_core_to_core; ~90 ns and ~400 ns "
                "were this host's two phases, perf/STEP.md)")
        if extrap and not g_extrap:
            log(f"{'':>5} | check    | granjet's own time to solution extrapolated the same way: "
                f"{s['granjet_extrapolated_time_to_solution_s']:.1f} s (measured {s['granjet_time_to_solution_s']:.1f} s)")
    if len(ranks) > 1:
        log("\nscaling (window rate, %d vs %d cores): LAMMPS %.2fx, granjet %.2fx" % (
            ranks[-1], ranks[0], summary[ranks[-1]]["lammps_window_rate"] / summary[ranks[0]]["lammps_window_rate"],
            summary[ranks[-1]]["granjet_window_rate"] / summary[ranks[0]]["granjet_window_rate"]))
    log("\n== commands")
    for k, v in commands.items():
        log(f"{k}: {v}")
    log(f"LAMMPS inputs: {', '.join(str(x) for x in sorted(work.glob('in.jet.*')))}")
    machine["loadavg_end"] = list(os.getloadavg())

    if a.json:
        doc = {"what": "granjet against LAMMPS on the same jet and cores (perf/compare_lammps.py)",
               "machine": machine, "granjet_info": info_txt,
               "granjet_binary": {"source": str(gj_src), "sha256_16": gj_sha, "tree": git_rev}, "compiler": comp,
               "lammps": {"binary": shutil.which(a.lmp), "version": lmp_version.strip(), "compiler": lmp_compiler},
               "settings": {"quick": a.quick, "sets": sets, "t_max": t_max, "window": [t_w0, t_w1],
                            "repeats": a.repeats, "ranks": ranks, "steps": {"window_start": steps_w0,
                            "window_end": steps_w1, "full": steps_full},
                            "lammps_params": p, "lammps_thermo_every": THERMO, "lammps_evaporate_every": EVAP,
                            "particles": counts, "rigid_jet": setup["config"]["run"].get("rigid_jet")},
               "pilot": pilot, "commands": commands, "summary": {str(k): v for k, v in summary.items()},
               "runs": {str(k): v for k, v in results.items()}}
        Path(a.json).parent.mkdir(parents=True, exist_ok=True)
        Path(a.json).write_text(json.dumps(doc, indent=1, default=float) + "\n")
        log(f"results written to {a.json}")
        Path(a.json + ".partial").unlink(missing_ok=True)
    if not a.keep and not a.workdir:
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
