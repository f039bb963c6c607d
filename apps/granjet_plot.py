#!/usr/bin/python3
"""`granjet plot` (SPEC §11): PNG figures of run files and combined.h5 files,
after the paper's Figs. 1-4 (SPEC §9 quantities), plus the ejecta angles.

Run as `granjet plot FILE.h5... --output DIR` (which execs
`/usr/bin/python3 granjet_plot.py --output DIR FILE.h5...`). Exit codes as in
SPEC §11: 0 success, 2 bad input (each bad file named, nothing written),
1 any other failure.
"""
import argparse
import math
import os
import re
import sys

PHI_F, PHI_C = 0.49, 0.64  # SPEC §9: chi switches branch at phi_f, diverges at phi_c

# Paper default contact constants (SPEC §3), used for e_eff only when a
# combined case carries neither e_eff nor its configuration.
DEFAULT_K_N, DEFAULT_ETA_N = 498.0, 2.88


def warn(msg):
    print("granjet plot: warning: " + msg, file=sys.stderr)


# ---------------------------------------------------------------- theory (SPEC §9)

def chi(phi):
    """Radial distribution at contact, piecewise; NaN for phi >= phi_c."""
    import numpy as np
    phi = np.asarray(phi, dtype=float)
    out = np.full(phi.shape, np.nan)
    lo = phi < PHI_F
    mid = (phi >= PHI_F) & (phi < PHI_C)
    out[lo] = (1 - phi[lo] / 2) / (1 - phi[lo]) ** 3
    out[mid] = (1 - PHI_F / 2) * (PHI_C - PHI_F) / ((1 - PHI_F) ** 3 * (PHI_C - phi[mid]))
    return out


def eos_ratio(phi, e):
    """P_eos / (n T_g) = 1 + 2 phi (1 + e) chi(phi)."""
    return 1 + 2 * phi * (1 + e) * chi(phi)


def garzo_dufty(phi, alpha):
    """Garzo & Dufty (1999), first Sonine approximation: dict of the SPEC's
    c*, zeta*, nu*, eta*_k, gamma*, eta*_kin (arrays over phi)."""
    import numpy as np
    phi = np.asarray(phi, dtype=float)
    c = chi(phi)
    al = float(alpha)
    c_star = 32 * (1 - al) * (1 - 2 * al * al) / (81 - 17 * al + 30 * al * al * (1 - al))
    zeta_star = (5.0 / 12) * c * (1 - al * al) * (1 + 3 * c_star / 32)
    nu_star = c * (1 - (1 - al) ** 2 / 4) * (1 - c_star / 64)
    eta_k = (1 - 0.4 * (1 + al) * (1 - 3 * al) * phi * c) / (nu_star - zeta_star / 2)
    gamma_star = (128 / (5 * math.pi)) * phi * phi * c * (1 + al) * (1 - c_star / 32)
    eta_kin = eta_k * (1 + 0.8 * phi * c * (1 + al)) + 0.6 * gamma_star
    return {"chi": c, "c_star": c_star, "zeta_star": zeta_star, "nu_star": nu_star, "eta_k": eta_k,
            "gamma_star": gamma_star, "eta_kin": eta_kin}


def eta_star_fit_form(phi, e, a):
    """The paper's fitted form (16 a / 5) sqrt(6 phi (1 + 2 phi (1 + e) chi))."""
    import numpy as np
    return (16 * a / 5) * np.sqrt(6 * phi * eos_ratio(phi, e))


def e_eff_from_config(cfg):
    """SPEC §3/§9: e from k_n, eta_n (m = 1, reduced mass 1/2); e_bar when mu > 0;
    analysis.e_eff overrides. None if the constants give no bounce."""
    contact = cfg.get("contact", {})
    analysis = cfg.get("analysis", {})
    if "e_eff" in analysis:
        return float(analysis["e_eff"])
    k_n = float(contact.get("k_n", DEFAULT_K_N))
    eta_n = float(contact.get("eta_n", DEFAULT_ETA_N))
    mu = float(contact.get("mu", 0.2))
    w2 = 2 * k_n - eta_n ** 2
    if w2 <= 0:
        return None
    e = math.exp(-eta_n * math.pi / math.sqrt(w2))
    return e - 0.5 * math.pi * mu + 4.5 * mu * mu if mu > 0 else e


# ---------------------------------------------------------------- reading

def as_text(v):
    if isinstance(v, bytes):
        return v.decode("utf-8", "replace")
    if hasattr(v, "tolist") and not isinstance(v, str):
        v = v.tolist()
        if isinstance(v, bytes):
            return v.decode("utf-8", "replace")
    return v if isinstance(v, str) else str(v)


def as_text_list(v):
    import h5py
    if v is None or isinstance(v, h5py.Empty):
        return []
    if isinstance(v, (str, bytes)):
        return [as_text(v)]
    try:
        return [as_text(x) for x in list(v)]
    except TypeError:
        return [as_text(v)]


def parse_config(text):
    """The TOML text of a resolved configuration, or {} if absent/unreadable."""
    if not text:
        return {}
    try:
        import tomllib
    except ImportError:  # Python < 3.11: a minimal reader of the canonical text
        return parse_canonical_toml(text)
    try:
        return tomllib.loads(text)
    except Exception:
        return parse_canonical_toml(text)


def parse_canonical_toml(text):
    out = {}
    sec = out
    for line in text.splitlines():
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        if line.startswith("[") and line.endswith("]"):
            sec = out.setdefault(line[1:-1].strip(), {})
            continue
        if "=" not in line:
            continue
        k, v = (s.strip() for s in line.split("=", 1))
        if len(v) >= 2 and v[0] == '"' and v[-1] == '"':
            val = v[1:-1]
        elif v in ("true", "false"):
            val = v == "true"
        else:
            try:
                val = float(v) if any(c in v for c in ".eE") or v in ("inf", "nan") else int(v)
            except ValueError:
                val = v
        sec[k] = val
    return out


def key_from_name(name, key):
    """Value of `key` in a case name `a=1__b=2`, as float, else None."""
    for part in name.split("__"):
        if "=" in part:
            k, v = part.split("=", 1)
            if k == key:
                try:
                    return float(v)
                except ValueError:
                    return None
    return None


def group_of_case(name):
    """SPEC §11: GROUP = CASE without jet.phi_tilde, or `all`."""
    parts = [p for p in name.split("__") if not p.startswith("jet.phi_tilde=") and p and p != "all"]
    return "__".join(parts) if parts else "all"


def read_profiles(g):
    """Dict of numpy arrays; NAME_err missing gives NaN errors."""
    import numpy as np
    p = {}
    for name in g.keys():
        obj = g[name]
        if hasattr(obj, "shape"):
            p[name] = np.asarray(obj[()], dtype=float)
    if "r_center" not in p:
        raise ValueError("profiles have no r_center")
    K = len(p["r_center"])
    for name in list(p):
        if not name.endswith("_err") and not name.endswith("_err_block") and name + "_err" not in p:
            p[name + "_err"] = np.full(p[name].shape, np.nan)
    if "eos_valid" in p:
        p["eos_valid"] = p["eos_valid"] != 0
    else:
        p["eos_valid"] = np.asarray(p.get("phi", np.full(K, np.nan)) < PHI_C)
    return p


def read_fit(g):
    out = {}
    for k in ("a", "a_err", "chi2_dof", "mu_0", "mu_0_err", "a_free", "a_free_err", "n_points"):
        if k in g.attrs:
            try:
                out[k] = float(g.attrs[k])
            except (TypeError, ValueError):
                pass
    return out if "a" in out else None


def read_ejecta(g):
    import numpy as np
    if "psi_edges" not in g or "psi_counts" not in g:
        return None
    ej = {"edges": np.asarray(g["psi_edges"][()], dtype=float),
          "counts": np.asarray(g["psi_counts"][()], dtype=float)}
    for k in ("psi_mean", "psi_mean_err", "psi_std", "removed"):
        if k in g.attrs:
            ej[k] = float(g.attrs[k])
    if len(ej["edges"]) != len(ej["counts"]) + 1:
        return None
    return ej


def read_snapshot(f):
    """(group name, t, x (N x 3), type (N)) of /final or the latest snapshot; None if none."""
    import numpy as np
    name = None
    if "final" in f and "x" in f["final"]:
        name = "final"
    elif "snapshots" in f:
        keys = sorted((k for k in f["snapshots"].keys() if k.isdigit()), key=int)
        if keys:
            name = "snapshots/" + keys[-1]
    if name is None:
        return None
    g = f[name]
    x = np.asarray(g["x"][()], dtype=float).reshape(-1, 3)
    typ = np.asarray(g["type"][()]) if "type" in g else np.zeros(len(x), dtype=int)
    t = float(g.attrs["t"]) if "t" in g.attrs else float("nan")
    return {"group": "/" + name, "t": t, "x": x, "type": typ}


class Case:
    """One table to plot: a run file, or one case of a combined file."""

    def __init__(self, path, name, kind):
        self.path, self.name, self.kind = path, name, kind
        self.stem = os.path.splitext(os.path.basename(path))[0]
        self.title = os.path.basename(path) if kind == "run" else "%s: %s" % (os.path.basename(path), name)
        self.profiles = None
        self.ejecta = None
        self.fit = None         # {a, a_err, ...}: the run's /fit, or the case's fit group's
        self.fit_name = None    # label of the fit (file, or file: group)
        self.snapshot = None
        self.cfg = {}
        self.mu = None
        self.phi_tilde = None
        self.e_eff = None
        self.e_eff_note = ""
        self.R_tar = None
        self.empty = False


def load_file(path, errors):
    """Cases of one file; appends a message per problem to `errors`."""
    import h5py
    if not os.path.exists(path):
        errors.append("%s: no such file" % path)
        return []
    try:
        f = h5py.File(path, "r")
    except Exception as e:
        errors.append("%s: not a readable HDF5 file (%s)" % (path, e))
        return []
    try:
        with f:
            if "status" in f.attrs and as_text(f.attrs["status"]) != "complete":
                warn("%s has status '%s'" % (path, as_text(f.attrs["status"])))
            if "cases" in f:
                return load_combined(path, f, errors)
            return load_run(path, f, errors)
    except Exception as e:  # malformed datasets
        errors.append("%s: cannot read (%s: %s)" % (path, type(e).__name__, e))
        return []


def load_run(path, f, errors):
    if "profiles" not in f and "analysis" not in f:
        errors.append("%s: has no /profiles (not a granjet run file, nor a combined.h5 with /cases)" % path)
        return []
    c = Case(path, "", "run")
    window = as_text(f["analysis"].attrs.get("window", "")) if "analysis" in f else ""
    if "profiles" in f:
        c.profiles = read_profiles(f["profiles"])
    elif window == "empty":
        warn("%s: the averaging window was empty (no /profiles): skipping its Figs. 2-4" % path)
        c.empty = True
    else:
        errors.append("%s: has no /profiles (and /analysis does not say window = \"empty\")" % path)
        return []
    c.cfg = parse_config(as_text(f.attrs["config"])) if "config" in f.attrs else {}
    c.mu = c.cfg.get("contact", {}).get("mu")
    c.phi_tilde = c.cfg.get("jet", {}).get("phi_tilde")
    if "analysis" in f and "e_eff" in f["analysis"].attrs:
        c.e_eff = float(f["analysis"].attrs["e_eff"])
    elif "constants" in f and "e_eff" in f["constants"].attrs:
        c.e_eff = float(f["constants"].attrs["e_eff"])
    elif c.cfg:
        c.e_eff = e_eff_from_config(c.cfg)
    if "constants" in f and "R_tar" in f["constants"].attrs:
        c.R_tar = float(f["constants"].attrs["R_tar"])
    elif "target" in c.cfg and "diameter" in c.cfg["target"]:
        c.R_tar = 0.5 * float(c.cfg["target"]["diameter"])
    if "fit" in f:
        c.fit = read_fit(f["fit"])
        c.fit_name = os.path.basename(path)
    if "ejecta" in f:
        c.ejecta = read_ejecta(f["ejecta"])
    c.snapshot = read_snapshot(f)
    return [c]


def load_combined(path, f, errors):
    failed = as_text_list(f.attrs.get("failed"))
    failed = [x for x in failed if x]
    if failed:
        warn("%s lists %d failed run(s): %s" % (path, len(failed), ", ".join(failed)))
    fits = {}
    if "fits" in f:
        for g in f["fits"].keys():
            fit = read_fit(f["fits"][g])
            if fit is not None:
                fits[g] = fit
    root_cfg = parse_config(as_text(f.attrs["config"])) if "config" in f.attrs else {}
    out = []
    for name in f["cases"].keys():
        g = f["cases"][name]
        c = Case(path, name, "combined")
        if "profiles" in g:
            c.profiles = read_profiles(g["profiles"])
        else:
            warn("%s: case %s has no profiles (empty window): skipping its Figs. 2-4" % (path, name))
            c.empty = True
        c.cfg = parse_config(as_text(g.attrs["config"])) if "config" in g.attrs else {}
        cfg = c.cfg or root_cfg
        c.mu = cfg.get("contact", {}).get("mu") if cfg else None
        if key_from_name(name, "contact.mu") is not None:
            c.mu = key_from_name(name, "contact.mu")
        c.phi_tilde = key_from_name(name, "jet.phi_tilde")
        if c.phi_tilde is None and cfg:
            c.phi_tilde = cfg.get("jet", {}).get("phi_tilde")
        for node in (g, g.get("profiles"), g.get("analysis"), g.get("constants")):
            if node is not None and "e_eff" in node.attrs:
                c.e_eff = float(node.attrs["e_eff"])
                break
        if c.e_eff is None and cfg:
            c.e_eff = e_eff_from_config(cfg)
        if c.e_eff is None and c.mu is not None:
            c.e_eff = e_eff_from_config({"contact": {"mu": c.mu}})
            c.e_eff_note = " (paper defaults)"
        if cfg and "target" in cfg and "diameter" in cfg["target"]:
            c.R_tar = 0.5 * float(cfg["target"]["diameter"])
        grp = group_of_case(name)
        if grp in fits:
            c.fit, c.fit_name = fits[grp], "%s: %s" % (os.path.basename(path), grp)
        elif len(fits) == 1:
            (gname, fit), = fits.items()
            c.fit, c.fit_name = fit, "%s: %s" % (os.path.basename(path), gname)
        elif "fit" in g:
            c.fit, c.fit_name = read_fit(g["fit"]), "%s: %s" % (os.path.basename(path), name)
        if "ejecta" in g:
            c.ejecta = read_ejecta(g["ejecta"])
        out.append(c)
    if not out:
        errors.append("%s: /cases holds no case" % path)
    return out


# ---------------------------------------------------------------- figures

def fmt_err(v, e):
    """0.1234(56) style, as granjet analyse prints."""
    if v is None or not math.isfinite(v):
        return "-"
    if e is None or not math.isfinite(e) or e <= 0:
        return "%.4g" % v
    ex = math.floor(math.log10(e))
    digits = 2 if e / 10 ** ex < 2 else 1
    dec = digits - 1 - ex
    if 0 <= dec <= 7:
        return "%.*f(%d)" % (dec, v, round(e * 10 ** dec))
    return "%.3g(%.1g)" % (v, e)


def safe_name(s):
    s = s.replace("=", "-")
    s = re.sub(r"[^A-Za-z0-9._-]+", "_", s)
    return s.strip("_") or "x"


class Writer:
    def __init__(self, outdir):
        self.outdir, self.written, self.used = outdir, [], set()

    def save(self, fig, name):
        base = safe_name(name)
        path = os.path.join(self.outdir, base + ".png")
        n = 2
        while path in self.used:
            path = os.path.join(self.outdir, "%s_%d.png" % (base, n))
            n += 1
        self.used.add(path)
        fig.savefig(path, dpi=120, bbox_inches="tight", pad_inches=0.15)
        import matplotlib.pyplot as plt
        plt.close(fig)
        self.written.append(path)


def mu_label(mu):
    if mu is None:
        return "mu unknown"
    return "frictionless, $\\mu = 0$" if mu == 0 else "frictional, $\\mu = %g$" % mu


class Palette:
    """One colour per friction case (contact.mu), in order of appearance."""

    def __init__(self, cases):
        self.keys = []
        for c in cases:
            if c.mu not in self.keys:
                self.keys.append(c.mu)
        self.keys.sort(key=lambda m: (m is None, -(m or 0)))

    def colour(self, mu):
        if mu is None:
            return "0.45"
        i = self.keys.index(mu)
        return ["C0", "C3", "C2", "C1", "C4", "C5", "C6", "C8", "C9"][i % 9]


MARKERS = ["o", "s", "^", "D", "v", "p", "h", "<", ">", "*"]


def case_label(c):
    if c.kind == "run":
        extra = []
        if c.phi_tilde is not None:
            extra.append("$\\tilde\\phi_0$ = %g" % c.phi_tilde)
        return c.stem + (" (" + ", ".join(extra) + ")" if extra else "")
    if c.phi_tilde is not None:
        return "$\\tilde\\phi_0$ = %g [%s]" % (c.phi_tilde, c.stem)
    return "%s [%s]" % (c.name, c.stem)


def file_label(c):
    return c.stem if c.kind == "run" else "%s_%s" % (c.stem, c.name)


def fig_side_view(w, c):
    import numpy as np
    import matplotlib.pyplot as plt
    from matplotlib.collections import EllipseCollection
    s = c.snapshot
    x, typ = s["x"], s["type"]
    slab = np.abs(x[:, 1]) < 1.0
    how = "slab |y| < 1"
    if not slab.any():
        slab = np.ones(len(x), dtype=bool)
        how = "all particles projected"
    x, typ = x[slab], typ[slab]
    pad = 1.5
    if len(x):
        xlim = (x[:, 0].min() - pad, x[:, 0].max() + pad)
        zlim = (x[:, 2].min() - pad, x[:, 2].max() + pad)
    else:
        xlim = zlim = (-1, 1)
    # Equal aspect: size the axes to the data so the figure has no empty bands.
    aw = 7.0
    ah = min(9.0, max(1.6, aw * (zlim[1] - zlim[0]) / (xlim[1] - xlim[0])))
    if ah == 9.0:
        aw = max(2.5, ah * (xlim[1] - xlim[0]) / (zlim[1] - zlim[0]))
    fig, ax = plt.subplots(figsize=(aw + 2.6, ah + 1.3))
    handles = []
    for kind, face, edge, label in ((0, "white", "0.1", "grains"), (1, "black", "black", "wall particles")):
        sel = typ == kind if kind == 1 else typ != 1
        if not sel.any():
            continue
        pts = np.column_stack([x[sel, 0], x[sel, 2]])
        coll = EllipseCollection(np.ones(len(pts)), np.ones(len(pts)), np.zeros(len(pts)), units="xy",
                                 offsets=pts, offset_transform=ax.transData, facecolors=face,
                                 edgecolors=edge, linewidths=0.4)
        ax.add_collection(coll)
        handles.append(plt.Line2D([], [], ls="", marker="o", markerfacecolor=face, markeredgecolor=edge,
                                  label="%s (%d)" % (label, sel.sum())))
    ax.set_xlim(*xlim)
    ax.set_ylim(*zlim)
    ax.set_aspect("equal")
    ax.set_xlabel("$x$ [$d$]")
    ax.set_ylabel("$z$ [$d$]")
    ax.set_title("%s\nside view at t = %.1f $d/u_0$ (%s, %s; Fig. 1)" % (c.title, s["t"], s["group"], how),
                 fontsize=10)
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=9, borderaxespad=0)
    fig.tight_layout()
    w.save(fig, file_label(c) + "_fig1_side_view")


def fig_velocity_temperature(w, c):
    import numpy as np
    import matplotlib.pyplot as plt
    p = c.profiles
    r = p["r_center"]
    T, Te = p["T_g"], p["T_g_err"]
    th = np.sqrt(T)  # m = 1
    th_err = Te / (2 * th)
    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    ax.errorbar(r, p["v_r"], yerr=p["v_r_err"], fmt="o-", color="C0", capsize=3, label="$\\bar v_r$")
    ax.errorbar(r, th, yerr=th_err, fmt="s--", color="C3", capsize=3, label="$\\sqrt{T_g/m}$")
    if c.R_tar:
        ax.axvline(c.R_tar, color="0.6", ls=":", lw=1)
        ax.text(c.R_tar, 0.02, " target edge", transform=ax.get_xaxis_transform(), color="0.4", fontsize=8)
    ax.axhline(0, color="0.8", lw=0.8)
    ax.set_xlim(0, None)
    ax.set_xlabel("$r$ [$d$]")
    ax.set_ylabel("velocity [$u_0$]")
    ax.set_title("%s\nnear-wall $\\bar v_r$ and $\\sqrt{T_g/m}$ (Fig. 2)" % c.title, fontsize=10)
    ax.legend()
    fig.tight_layout()
    w.save(fig, file_label(c) + "_fig2_vr_temperature")


def fig_eos(w, c):
    import numpy as np
    import matplotlib.pyplot as plt
    p = c.profiles
    P, Pe = p["P"], p["P_eos"]
    Perr, Peerr = p["P_err"], p["P_eos_err"]
    ok = p["eos_valid"] & np.isfinite(P) & np.isfinite(Pe)
    fig, ax = plt.subplots(figsize=(5.6, 5.2))
    if ok.any():
        ax.errorbar(Pe[ok], P[ok], xerr=Peerr[ok], yerr=Perr[ok], fmt="o", color="C0", mfc="C0", capsize=3,
                    label="bins with $\\phi < \\phi_c$")
        for k in np.flatnonzero(ok):
            ax.annotate(" r=%.3g" % p["r_center"][k], (Pe[k], P[k]), fontsize=7, color="0.35")
    bad = ~p["eos_valid"]
    if bad.any():
        # P_eos is NaN there (SPEC §9): nothing to place, so name them in the legend.
        ax.plot([], [], "o", mfc="none", mec="C0",
                label="%d bin(s) with $\\phi \\geq \\phi_c$: no $P_{eos}$" % bad.sum())
    vals = np.concatenate([P[np.isfinite(P)], Pe[np.isfinite(Pe)]])
    vals = vals[vals > 0]
    if len(vals):
        lo, hi = vals.min(), vals.max()
        use_log = hi / lo > 30
        if use_log:
            lims = (lo / 2, hi * 2)
            ax.set_xscale("log")
            ax.set_yscale("log")
        else:
            lims = (0, hi * 1.1)
        ax.plot(lims, lims, "k-", lw=1, label="$P = P_{eos}$")
        ax.set_xlim(lims)
        ax.set_ylim(lims)
    ax.set_aspect("equal")
    e = "" if c.e_eff is None else ", $e_{eff}$ = %.4g" % c.e_eff
    ax.set_xlabel("$P_{eos} = n T_g\\,[1 + 2\\phi(1+e)\\chi(\\phi)]$ [$m\\,u_0^2/d^3$]")
    ax.set_ylabel("$P$ [$m\\,u_0^2/d^3$]")
    ax.set_title("%s\nequation of state%s" % (c.title, e), fontsize=10)
    ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    w.save(fig, file_label(c) + "_eos")


FIT_STYLES = ["-", "-.", (0, (6, 2)), (0, (1, 1.5)), (0, (8, 2, 1, 2, 1, 2))]  # Fig. 3 fit lines
ETA_FIT_STYLES = [":", (0, (4, 1.5, 1, 1.5)), (0, (1, 3)), (0, (4, 1.5, 1, 1.5, 1, 1.5))]  # Fig. 4 eta*_fit


def friction_keys(ax, pal):
    """Legend handles naming the colour of each friction case."""
    from matplotlib.patches import Patch
    return [Patch(color=pal.colour(mu), label=mu_label(mu)) for mu in pal.keys]


def outside_legend(ax, handles, fontsize=7):
    """Legend to the right of the axes; the figure grows to hold a long one."""
    lines = sum(1 + h.get_label().count("\n") for h in handles)
    fig = ax.figure
    need = 0.75 + lines * fontsize * 1.75 / 72.0  # inches
    if need > fig.get_figheight():
        fig.set_figheight(need)
    ax.legend(handles=handles, fontsize=fontsize, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0,
              frameon=False)


def wrapped(text, width=95):
    import textwrap
    return "\n".join(textwrap.wrap(text, width)) if len(text) > width else text


def n_fits(cases):
    return len({c.fit_name for c in cases if c.fit is not None})


def fig_mu_I(w, cases, pal, titles):
    import numpy as np
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(10.5, 5.6))
    marker_of = {}
    imax = 0.0
    any_open = False
    points, lines = [], []
    for c in cases:
        p = c.profiles
        I, mu, Ie, mue = p["I"], p["mu_star"], p["I_err"], p["mu_star_err"]
        fin = np.isfinite(I) & np.isfinite(mu)
        if not fin.any():
            continue
        marker_of.setdefault(c.mu, 0)
        m = MARKERS[marker_of[c.mu] % len(MARKERS)]
        marker_of[c.mu] += 1
        col = pal.colour(c.mu)
        valid = fin & p["eos_valid"]
        h = ax.errorbar(I[valid], mu[valid], xerr=Ie[valid], yerr=mue[valid], fmt=m, color=col, ms=5, capsize=2,
                        lw=0.8, label=case_label(c))
        points.append(h)
        inval = fin & ~p["eos_valid"]
        if inval.any():
            any_open = True
            ax.errorbar(I[inval], mu[inval], xerr=Ie[inval], yerr=mue[inval], fmt=m, color=col, mfc="none",
                        ms=5, capsize=2, lw=0.8)
        imax = max(imax, float(np.nanmax(np.where(fin, I + np.nan_to_num(Ie), np.nan))))
    seen = set()
    style_of = {}
    compact = n_fits(cases) > 3
    if compact:
        lines.append(plt.Line2D([], [], ls="", label="fits $\\mu^* = aI$ of each file:"))
    for c in cases:
        if c.fit is None or c.fit_name in seen or not math.isfinite(c.fit.get("a", float("nan"))):
            continue
        seen.add(c.fit_name)
        style_of.setdefault(c.mu, 0)
        ls = FIT_STYLES[style_of[c.mu] % len(FIT_STYLES)]
        style_of[c.mu] += 1
        xs = np.linspace(0, imax * 1.05 if imax > 0 else 1, 50)
        f = c.fit
        if compact:
            lab = "a = %s: %s" % (fmt_err(f["a"], f.get("a_err")), c.fit_name)
        else:
            lab = "$\\mu^* = aI$ (%s):\n  a = %s" % (c.fit_name, fmt_err(f["a"], f.get("a_err")))
            if "chi2_dof" in f and math.isfinite(f["chi2_dof"]):
                lab += ", $\\chi^2$/dof = %.3g" % f["chi2_dof"]
            if "mu_0" in f and math.isfinite(f["mu_0"]):
                lab += "\n  (free intercept: $\\mu_0$ = %s)" % fmt_err(f["mu_0"], f.get("mu_0_err"))
        lines.append(ax.plot(xs, f["a"] * xs, color=pal.colour(c.mu), ls=ls, lw=1.2, label=lab)[0])
    extra = []
    if any_open:
        extra.append(plt.Line2D([], [], ls="", marker="o", color="0.4", mfc="none",
                                label="open: $\\phi \\geq \\phi_c$ (not fitted)"))
    ax.set_xlim(left=min(0, ax.get_xlim()[0]))
    ax.set_ylim(bottom=min(0, ax.get_ylim()[0]))
    ax.axhline(0, color="0.85", lw=0.8)
    ax.set_xlabel("inertia number $I = D_{rz}\\sqrt{m/(P d)}$")
    ax.set_ylabel("effective friction $\\mu^* = -\\sigma_{rz}/P$")
    ax.set_title(wrapped("$\\mu^*$ against $I$ (Fig. 3): %s" % titles), fontsize=10)
    outside_legend(ax, friction_keys(ax, pal) + points + extra + lines)
    fig.tight_layout()
    w.save(fig, "fig3_mu_I")


def fig_eta_phi(w, cases, pal, titles):
    import numpy as np
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(10.5, 5.6))
    marker_of = {}
    ys, phis = [], []
    any_through_zero = False
    points, curves = [], []
    for c in cases:
        p = c.profiles
        phi, eta, pe, ee = p["phi"], p["eta_star"], p["phi_err"], p["eta_star_err"]
        fin = np.isfinite(phi) & np.isfinite(eta)
        if not fin.any():
            continue
        marker_of.setdefault(c.mu, 0)
        m = MARKERS[marker_of[c.mu] % len(MARKERS)]
        marker_of[c.mu] += 1
        col = pal.colour(c.mu)
        # On the log axis an error bar that reaches eta* <= 0 has no lower end:
        # its lower part is drawn dotted down to the axis instead.
        through_zero = fin & np.isfinite(ee) & (eta - ee <= 0)
        lower = np.where(through_zero, 0.0, ee)
        points.append(ax.errorbar(phi[fin], eta[fin], xerr=pe[fin], yerr=[lower[fin], ee[fin]], fmt=m, color=col,
                                  ms=5, capsize=2, lw=0.8, label=case_label(c)))
        for k in np.flatnonzero(through_zero):
            ax.plot([phi[k], phi[k]], [eta[k], 1e-30], color=col, ls=(0, (1, 2)), lw=0.7, alpha=0.7)
            any_through_zero = True
        ys.extend(eta[fin].tolist())
        phis.extend(phi[fin].tolist())
    # Garzo-Dufty eta*_kin for every distinct e_eff (solid: frictional, dashed:
    # frictionless, as in the paper), and the paper's fitted form (dotted).
    grid = np.linspace(0.005, PHI_C - 0.002, 500)
    phi_top = min(PHI_C, max(phis + [0.5]) + 0.03)
    drawn = set()
    for c in cases:
        if c.e_eff is None:
            warn("%s: e_eff unknown: no Garzo-Dufty curve for it" % c.title)
            continue
        key = (round(c.e_eff, 12), c.mu)
        if key in drawn:
            continue
        drawn.add(key)
        gd = garzo_dufty(grid, c.e_eff)["eta_kin"]
        curves.append(ax.plot(grid, gd, color=pal.colour(c.mu), ls="-" if c.mu != 0 else "--", lw=1.3,
                              label="$\\eta^*_{kin}$ Garz\u00f3-Dufty,\n  $\\alpha = e_{eff}$ = %.4g%s"
                              % (c.e_eff, c.e_eff_note))[0])
        ys.extend(gd[grid < phi_top].tolist())
    fits_drawn = set()
    style_of = {}
    compact = n_fits(cases) > 3
    for c in cases:
        if c.fit is None or c.e_eff is None or not math.isfinite(c.fit.get("a", float("nan"))):
            continue
        key = (c.fit_name, round(c.e_eff, 12))
        if key in fits_drawn:
            continue
        fits_drawn.add(key)
        style_of.setdefault(c.mu, 0)
        ls = ETA_FIT_STYLES[style_of[c.mu] % len(ETA_FIT_STYLES)]
        style_of[c.mu] += 1
        curves.append(ax.plot(grid, eta_star_fit_form(grid, c.e_eff, c.fit["a"]), color=pal.colour(c.mu),
                              ls=ls, lw=1.1,
                              label=("$\\eta^*_{fit}$, a = %.3g: %s" if compact else
                                     "$\\eta^*_{fit}$ (%s):\n  a = %.3g, $e_{eff}$ = %.4g")
                              % ((c.fit["a"], c.fit_name) if compact else (c.fit_name, c.fit["a"], c.e_eff)))[0])
    extra = []
    if any_through_zero:
        extra.append(plt.Line2D([], [], color="0.4", ls=(0, (1, 2)), lw=0.7,
                                label="faint bar: error reaching $\\eta^* \\leq 0$"))
    ys = np.asarray([y for y in ys if np.isfinite(y)])
    if len(ys) and (ys > 0).all():
        ax.set_yscale("log")
        ax.set_ylim(ys.min() / 2, ys.max() * 2)
    elif len(ys):
        ax.set_ylim(min(0, ys.min() * 1.1), ys.max() * 1.2)
    ax.set_xlim(0, max([PHI_C + 0.01] + [x + 0.03 for x in phis]))
    ax.axvline(PHI_C, color="0.7", ls=":", lw=1)
    ax.text(PHI_C, 0.98, "$\\phi_c$ ", transform=ax.get_xaxis_transform(), ha="right", va="top", fontsize=8,
            color="0.4")
    ax.set_xlabel("volume fraction $\\phi$")
    ax.set_ylabel("$\\eta^* = (-\\sigma_{rz}/D_{rz})/\\eta_0$,  $\\eta_0 = 5\\sqrt{m T_g/\\pi}/(16 d^2)$")
    ax.set_title(wrapped("$\\eta^*$ against $\\phi$ (Fig. 4): %s" % titles), fontsize=10)
    outside_legend(ax, friction_keys(ax, pal) + points + extra + curves)
    fig.tight_layout()
    w.save(fig, "fig4_eta_phi")


def fig_ejecta(w, c):
    import numpy as np
    import matplotlib.pyplot as plt
    ej = c.ejecta
    edges, counts = ej["edges"], ej["counts"]
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    ax.stairs(counts, edges, fill=True, color="C0", alpha=0.35)
    ax.stairs(counts, edges, color="C0", label="removed grains (%d)" % int(counts.sum()))
    if "psi_mean" in ej and math.isfinite(ej["psi_mean"]):
        if "psi_mean_err" in ej and math.isfinite(ej["psi_mean_err"]) and ej["psi_mean_err"] > 0:
            lab = "mean %s$^\\circ$" % fmt_err(ej["psi_mean"], ej["psi_mean_err"])
        else:
            lab = "mean %.2f$^\\circ$" % ej["psi_mean"]
        if "psi_std" in ej and math.isfinite(ej["psi_std"]):
            lab += ", sd %.2f$^\\circ$" % ej["psi_std"]
        ax.axvline(ej["psi_mean"], color="C3", ls="--", lw=1.2, label=lab)
    ax.set_xlim(edges[0], edges[-1])
    ax.set_xticks(np.arange(-90, 91, 30))
    ax.set_xlabel("ejecta angle $\\psi$ [degrees] (> 0: toward the jet source)")
    ax.set_ylabel("grains per bin")
    ax.set_title("%s\nejecta angles" % c.title, fontsize=10)
    ax.legend(fontsize=8)
    fig.tight_layout()
    w.save(fig, file_label(c) + "_ejecta")


def main(argv):
    ap = argparse.ArgumentParser(prog="granjet plot",
                                 description="PNG figures (paper Figs. 1-4, ejecta angles) of granjet run files "
                                             "and combined.h5 files")
    ap.add_argument("--output", required=True, help="directory for the PNGs (created)")
    ap.add_argument("files", nargs="+", help="run files and combined.h5 files")
    args = ap.parse_args(argv)

    try:
        import numpy  # noqa: F401
        import h5py  # noqa: F401
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot  # noqa: F401
    except ImportError as e:
        print("granjet plot: %s (install python3-matplotlib python3-h5py python3-numpy)" % e, file=sys.stderr)
        return 1

    errors, cases = [], []
    for path in args.files:
        cases.extend(load_file(path, errors))
    if errors:
        for e in errors:
            print("granjet plot: " + e, file=sys.stderr)
        return 2
    try:
        os.makedirs(args.output, exist_ok=True)
    except OSError as e:
        print("granjet plot: --output %s: cannot create the directory (%s)" % (args.output, e.strerror),
              file=sys.stderr)
        return 2
    if not os.access(args.output, os.W_OK):
        print("granjet plot: --output %s: not writable" % args.output, file=sys.stderr)
        return 2

    import numpy as np
    w = Writer(args.output)
    np.seterr(invalid="ignore", divide="ignore")
    with_profiles = [c for c in cases if c.profiles is not None]
    pal = Palette(with_profiles or cases)
    for c in cases:
        if c.snapshot is not None and len(c.snapshot["x"]):
            fig_side_view(w, c)
        elif c.kind == "run":
            warn("%s: no /final or /snapshots: no side view" % c.path)
        if c.profiles is not None:
            fig_velocity_temperature(w, c)
            fig_eos(w, c)
        if c.ejecta is not None:
            fig_ejecta(w, c)
    if with_profiles:
        names = []
        for c in with_profiles:
            b = os.path.basename(c.path)
            if b not in names:
                names.append(b)
        titles = ", ".join(names) if len(names) <= 3 else "%s and %d more files" % (", ".join(names[:2]),
                                                                                    len(names) - 2)
        fig_mu_I(w, with_profiles, pal, titles)
        fig_eta_phi(w, with_profiles, pal, titles)
    else:
        warn("no file has profiles: no Figs. 2-4")
    print("granjet plot: wrote %d PNG file(s):" % len(w.written))
    for p in w.written:
        print("  " + p)
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main(sys.argv[1:]))
    except KeyboardInterrupt:
        sys.exit(130)
