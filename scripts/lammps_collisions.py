#!/usr/bin/python3
"""Contact dynamics of granjet against LAMMPS (SPEC §3, §4): the same oblique
two-grain collisions run in both codes, outgoing v and w compared.

LAMMPS: pair_style gran/hooke/history Kn Kt gamma_n gamma_t xmu 1, with
gamma = eta / m_eff (m_eff = m/2), atom_style sphere (d = 1, density 6/pi so
m = 1, I = m d^2/10), fix nve/sphere (velocity Verlet), no gravity.
granjet: `granjet run --initial two.h5 --set target.diameter=0 ...` (AB2).
The two integrators agree as dt -> 0 (friction converges as O(dt): SPEC §3),
so every collision is run at several dt_fraction values and the difference
is reported at each.

  scripts/lammps_collisions.py [--output DIR] [--granjet PATH] [--lmp PATH]
                               [--dt-fractions 0.004,0.002,0.001] [--quick]

Writes DIR/lammps_collisions.json and DIR/lammps_collisions.md (DIR default
docs/). Exit 0 on success, 1 on any failure (a code that did not run).
"""
import argparse
import datetime
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)

# SPEC §3 paper defaults (frictional); derived values are computed below.
K_N, ETA_N, MU = 498.0, 2.88, 0.2
K_T, ETA_T = 0.2 * K_N, 0.5 * ETA_N
M, D = 1.0, 1.0
M_EFF = M * M / (M + M)


def contact_time():
    """t_c = pi / omega, omega^2 = 2 k_n / m - (eta_n / m)^2 (SPEC §3)."""
    omega0_sq = 2 * K_N / M
    gamma = ETA_N / M
    return math.pi / math.sqrt(omega0_sq - gamma * gamma)


def restitution():
    gamma = ETA_N / M
    return math.exp(-gamma * contact_time())


# Collisions: impact parameter b (d), approach speed u (u0), initial spin of
# grain 0 (u0/d), and the direction of the offset in the y-z plane (degrees),
# so that every component of v, w and the history is exercised.
COLLISIONS = [
    # name,            b,    u,   w0 (grain 0),      offset angle
    ("head-on u=1",     0.0, 1.0, (0.0, 0.0, 0.0),   0.0),
    ("b=0.3 u=1",       0.3, 1.0, (0.0, 0.0, 0.0),   0.0),
    ("b=0.6 u=1",       0.6, 1.0, (0.0, 0.0, 0.0),  30.0),
    ("b=0.9 u=1",       0.9, 1.0, (0.0, 0.0, 0.0),  60.0),
    ("b=0.3 u=0.3",     0.3, 0.3, (0.0, 0.0, 0.0),  45.0),
    ("b=0.6 u=2",       0.6, 2.0, (0.0, 0.0, 0.0), 120.0),
    ("b=0.3 u=1 spin",  0.3, 1.0, (0.0, 2.0, 5.0),   0.0),
    ("head-on u=1 spin", 0.0, 1.0, (3.0, 0.0, 4.0),  0.0),
]
QUICK = ["b=0.6 u=1"]


def initial_state(b, u, w0, angle_deg):
    """Two grains approaching along x with offset b in the y-z plane; first
    contact after a gap of 0.02 d (0.04 d/u of free flight)."""
    a = math.radians(angle_deg)
    off = np.array([0.0, b * math.cos(a), b * math.sin(a)])
    half_x = 0.5 * math.sqrt(max(D * D - b * b, 0.0)) + 0.01
    x = np.array([[-half_x, 0.0, 0.0] - off / 2, [half_x, 0.0, 0.0] + off / 2])
    v = np.array([[0.5 * u, 0.0, 0.0], [-0.5 * u, 0.0, 0.0]])
    w = np.array([list(w0), [0.0, 0.0, 0.0]], dtype=float)
    return x, v, w


def run_time(u):
    """Free flight to contact, the contact (< 2 t_c for these), and margin."""
    return 0.02 / u + 0.04 / u + 3 * contact_time() + 0.2


LAMMPS_IN = """\
units lj
atom_style sphere
dimension 3
boundary f f f
comm_modify vel yes
region box block -20 20 -20 20 -20 20
create_box 1 box
create_atoms 1 single {x0[0]:.17g} {x0[1]:.17g} {x0[2]:.17g}
create_atoms 1 single {x1[0]:.17g} {x1[1]:.17g} {x1[2]:.17g}
set atom * diameter 1.0 density {density:.17g}
set atom 1 vx {v0[0]:.17g} vy {v0[1]:.17g} vz {v0[2]:.17g} omega {w0[0]:.17g} {w0[1]:.17g} {w0[2]:.17g}
set atom 2 vx {v1[0]:.17g} vy {v1[1]:.17g} vz {v1[2]:.17g} omega {w1[0]:.17g} {w1[1]:.17g} {w1[2]:.17g}
pair_style gran/hooke/history {kn:.17g} {kt:.17g} {gn:.17g} {gt:.17g} {xmu:.17g} 1
pair_coeff * *
neighbor 0.5 bin
neigh_modify delay 0 every 1 check yes
fix 1 all nve/sphere
timestep {dt:.17g}
thermo 0
run {steps}
write_dump all custom final.dump id mass x y z vx vy vz omegax omegay omegaz modify format float %.17g sort id
"""


def run_lammps(lmp, work, x, v, w, dt, steps):
    inp = LAMMPS_IN.format(x0=x[0], x1=x[1], v0=v[0], v1=v[1], w0=w[0], w1=w[1],
                           density=6 / math.pi, kn=K_N, kt=K_T, gn=ETA_N / M_EFF,
                           gt=ETA_T / M_EFF, xmu=MU, dt=dt, steps=steps)
    with open(os.path.join(work, "in.collide"), "w") as fh:
        fh.write(inp)
    r = subprocess.run([lmp, "-in", "in.collide", "-log", "log.lammps", "-screen", "none"],
                       cwd=work, capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError("lmp failed (exit %d): %s" % (r.returncode, (r.stdout + r.stderr)[-2000:]))
    rows = []
    with open(os.path.join(work, "final.dump")) as fh:
        lines = fh.read().splitlines()
    start = next(i for i, s in enumerate(lines) if s.startswith("ITEM: ATOMS")) + 1
    for s in lines[start:]:
        if s.strip():
            rows.append([float(t) for t in s.split()])
    rows.sort(key=lambda r_: r_[0])
    arr = np.array(rows)
    if arr.shape[0] != 2 or abs(arr[0, 1] - 1.0) > 1e-12:
        raise RuntimeError("unexpected LAMMPS dump (atoms or mass): %s" % arr)
    return arr[:, 5:8], arr[:, 8:11]


def run_granjet(granjet, work, x, v, w, dt_fraction, t_max):
    import h5py
    init = os.path.join(work, "two.h5")
    with h5py.File(init, "w") as f:
        g = f.create_group("final")
        g.create_dataset("id", data=np.array([0, 1], dtype=np.int64))
        g.create_dataset("type", data=np.array([0, 0], dtype=np.int64))
        g.create_dataset("x", data=np.asarray(x, dtype=np.float64))
        g.create_dataset("v", data=np.asarray(v, dtype=np.float64))
        g.create_dataset("w", data=np.asarray(w, dtype=np.float64))
        g.attrs["t"] = 0.0
    out = os.path.join(work, "two_out.h5")
    cmd = [granjet, "run", "--initial", init, "--output", out, "--overwrite", "--quiet", "--threads", "1",
           "--set", "target.diameter=0", "--set", "domain.r_out=100",
           "--set", "integration.dt_fraction=%r" % dt_fraction, "--set", "run.t_max=%r" % t_max,
           "--set", "contact.mu=%r" % MU, "--set", "output.snapshot_every=0",
           "--set", "output.checkpoint_every=0"]
    r = subprocess.run(cmd, cwd=work, capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError("granjet failed (exit %d): %s" % (r.returncode, (r.stdout + r.stderr)[-2000:]))
    with h5py.File(out, "r") as f:
        ids = f["final/id"][:]
        order = np.argsort(ids)
        if list(ids[order]) != [0, 1]:
            raise RuntimeError("granjet /final has ids %s, expected both grains" % list(ids))
        return f["final/v"][:][order], f["final/w"][:][order], float(f["constants"].attrs["dt"])


def rel(a, b, floor):
    """|a - b| / max(|b|, floor) per grain, maximum over the two grains."""
    out = 0.0
    for i in range(2):
        out = max(out, float(np.linalg.norm(a[i] - b[i]) / max(np.linalg.norm(b[i]), floor)))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--output", default=os.path.join(REPO, "docs"))
    ap.add_argument("--granjet", default=os.environ.get("GRANJET"))
    ap.add_argument("--lmp", default=os.environ.get("LMP", "lmp"))
    ap.add_argument("--dt-fractions", default="0.004,0.002,0.001")
    ap.add_argument("--quick", action="store_true", help="one collision, one dt (CI)")
    args = ap.parse_args(argv)

    granjet = args.granjet
    if not granjet:
        cand = os.path.join(REPO, "build", "granjet")
        granjet = cand if os.access(cand, os.X_OK) else shutil.which("granjet")
    lmp = shutil.which(args.lmp) or (args.lmp if os.access(args.lmp, os.X_OK) else None)
    if not granjet or not lmp:
        print("lammps_collisions: missing %s (LAMMPS: apt-get install -y lammps)" %
              ("granjet" if not granjet else "lmp"), file=sys.stderr)
        return 1
    fracs = [float(s) for s in args.dt_fractions.split(",") if s.strip()]
    collisions = COLLISIONS
    if args.quick:
        fracs = [max(fracs)]
        collisions = [c for c in COLLISIONS if c[0] in QUICK]
    t_c = contact_time()
    lmp_version = ""
    try:
        r = subprocess.run([lmp, "-h"], capture_output=True, text=True)
        lmp_version = next((s.strip() for s in r.stdout.splitlines() if "LAMMPS" in s or "Simulator" in s), "")
    except OSError:
        pass

    results = []
    os.makedirs(args.output, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="gj-lammps-") as tmp:
        for name, b, u, w0, ang in collisions:
            x, v, w = initial_state(b, u, w0, ang)
            t_run = run_time(u)
            row = {"name": name, "b": b, "u": u, "w0": list(w0), "offset_angle_deg": ang, "runs": []}
            for frac in fracs:
                dt = frac * t_c
                steps = int(math.ceil(t_run / dt))
                work = os.path.join(tmp, "%s_%g" % (name.replace(" ", "_").replace("=", ""), frac))
                os.makedirs(work)
                vl, wl = run_lammps(lmp, work, x, v, w, dt, steps)
                vg, wg, dt_g = run_granjet(granjet, work, x, v, w, frac, steps * dt)
                if abs(dt_g - dt) > 1e-12 * dt:
                    raise RuntimeError("granjet dt %r differs from LAMMPS dt %r" % (dt_g, dt))
                # Translational: relative to |v|; angular: relative to |w|, with a
                # floor of 1e-3 u/d so that w = 0 in both is a zero difference.
                rv = rel(vg, vl, 1e-12)
                rw = rel(wg, wl, 1e-3 * u / D)
                row["runs"].append({
                    "dt_fraction": frac, "dt": dt, "steps": steps,
                    "v_lammps": vl.tolist(), "w_lammps": wl.tolist(),
                    "v_granjet": vg.tolist(), "w_granjet": wg.tolist(),
                    "max_rel_v": rv, "max_rel_w": rw,
                    "max_abs_v": float(np.abs(vg - vl).max()), "max_abs_w": float(np.abs(wg - wl).max()),
                })
                print("%-18s dt=%.4g t_c  max rel diff v %.3e  w %.3e" % (name, frac, rv, rw), flush=True)
            results.append(row)

    finest = min(fracs)
    # Richardson: the difference is first order in dt, so 2 D(dt) - D(2 dt)
    # estimates what is left as dt -> 0 (zero if both codes converge to the
    # same collision).
    extrap = None
    if any(abs(f - 2 * finest) < 1e-12 for f in fracs):
        ev, ew = 0.0, 0.0
        for row in results:
            by = {r_["dt_fraction"]: r_ for r_ in row["runs"]}
            f1 = by[finest]
            f2 = next(r_ for k, r_ in by.items() if abs(k - 2 * finest) < 1e-12)
            for key, floor, acc in (("v", 1e-12, "ev"), ("w", 1e-3 * row["u"] / D, "ew")):
                d1 = np.array(f1[key + "_granjet"]) - np.array(f1[key + "_lammps"])
                d2 = np.array(f2[key + "_granjet"]) - np.array(f2[key + "_lammps"])
                ref = np.array(f1[key + "_lammps"])
                val = max(float(np.linalg.norm(2 * d1[i] - d2[i]) / max(np.linalg.norm(ref[i]), floor))
                          for i in range(2))
                row.setdefault("extrapolated", {})["max_rel_" + key] = val
                if acc == "ev":
                    ev = max(ev, val)
                else:
                    ew = max(ew, val)
        extrap = {"max_rel_v": ev, "max_rel_w": ew, "from_dt_fractions": [finest, 2 * finest]}
    summary = {
        "max_rel_v": max(r_["max_rel_v"] for row in results for r_ in row["runs"] if r_["dt_fraction"] == finest),
        "max_rel_w": max(r_["max_rel_w"] for row in results for r_ in row["runs"] if r_["dt_fraction"] == finest),
        "finest_dt_fraction": finest,
        "extrapolated_dt_to_0": extrap,
        "per_dt": {str(f): {"max_rel_v": max(r_["max_rel_v"] for row in results for r_ in row["runs"]
                                             if r_["dt_fraction"] == f),
                            "max_rel_w": max(r_["max_rel_w"] for row in results for r_ in row["runs"]
                                             if r_["dt_fraction"] == f)} for f in fracs},
    }
    doc = {
        "what": "granjet vs LAMMPS pair_style gran/hooke/history, two-grain oblique collisions",
        "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "quick": bool(args.quick),
        "granjet": granjet, "lammps": lmp, "lammps_version": lmp_version,
        "parameters": {"k_n": K_N, "eta_n": ETA_N, "k_t": K_T, "eta_t": ETA_T, "mu": MU, "m": M, "d": D,
                       "gamma_n": ETA_N / M_EFF, "gamma_t": ETA_T / M_EFF, "t_c": t_c, "e": restitution()},
        "relative_difference": "|x_granjet - x_lammps| / max(|x_lammps|, floor) per grain, max over the two "
                               "grains; floor 1e-12 for v, 1e-3 u/d for w",
        "summary": summary,
        "collisions": results,
    }
    with open(os.path.join(args.output, "lammps_collisions.json"), "w") as fh:
        json.dump(doc, fh, indent=1)
    with open(os.path.join(args.output, "lammps_collisions.md"), "w") as fh:
        fh.write(markdown(doc))
    print("wrote %s and .md; at dt = %g t_c: max rel diff v %.3e, w %.3e" %
          (os.path.join(args.output, "lammps_collisions.json"), finest, summary["max_rel_v"], summary["max_rel_w"]))
    return 0


def markdown(doc):
    fr = sorted(float(k) for k in doc["summary"]["per_dt"])[::-1]
    p = doc["parameters"]
    out = ["Two grains, friction mu = %g, k_n = %g, eta_n = %g, k_t = %g, eta_t = %g (LAMMPS gamma_n = %g, "
           "gamma_t = %g); e = %.4f, t_c = %.5f. LAMMPS: %s, velocity Verlet (fix nve/sphere); granjet: AB2. "
           "Relative difference of the outgoing velocities, max over both grains "
           "(w: relative to max(|w|, 1e-3 u0/d))." %
           (p["mu"], p["k_n"], p["eta_n"], p["k_t"], p["eta_t"], p["gamma_n"], p["gamma_t"], p["e"], p["t_c"],
            doc["lammps_version"] or "lmp"), ""]
    ex = bool(doc["summary"].get("extrapolated_dt_to_0"))
    head = "| collision | b [d] | u [u0] |" + "".join(" v, dt=%g t_c | w, dt=%g t_c |" % (f, f) for f in fr)
    head += " v, dt -> 0 | w, dt -> 0 |" if ex else ""
    out.append(head)
    out.append("|" + "---|" * (3 + 2 * len(fr) + (2 if ex else 0)))
    for row in doc["collisions"]:
        by = {r["dt_fraction"]: r for r in row["runs"]}
        cells = "".join(" %.2e | %.2e |" % (by[f]["max_rel_v"], by[f]["max_rel_w"]) for f in fr)
        if ex:
            cells += " %.1e | %.1e |" % (row["extrapolated"]["max_rel_v"], row["extrapolated"]["max_rel_w"])
        out.append("| %s | %g | %g |%s" % (row["name"], row["b"], row["u"], cells))
    s = doc["summary"]
    out.append("")
    out.append("Maximum over all collisions at dt = %g t_c: translational %.2e, angular %.2e." %
               (s["finest_dt_fraction"], s["max_rel_v"], s["max_rel_w"]))
    if s.get("extrapolated_dt_to_0"):
        x = s["extrapolated_dt_to_0"]
        out.append("Extrapolated to dt -> 0 (2 D(dt) - D(2 dt), D the signed difference, dt = %g t_c): "
                   "translational %.1e, angular %.1e." % (x["from_dt_fractions"][0], x["max_rel_v"], x["max_rel_w"]))
    if len(fr) > 1:
        out.append("By dt: " + "; ".join("%g t_c: v %.2e, w %.2e" % (f, s["per_dt"][str(f)]["max_rel_v"],
                                                                   s["per_dt"][str(f)]["max_rel_w"])
                                         for f in fr) + ".")
    out.append("")
    return "\n".join(out)


if __name__ == "__main__":
    try:
        sys.exit(main())
    except Exception as exc:  # any failure of either code: exit 1 with the reason
        print("lammps_collisions: %s" % exc, file=sys.stderr)
        sys.exit(1)
