#!/usr/bin/python3
"""The validation report (docs/validation.md): granjet's reproduction of
Sano & Hayakawa, item by item beside the paper's numbers (SPEC.md §9).

  /usr/bin/python3 scripts/validation_report.py DIR DOCS [--granjet PATH] [--quick]

DIR is the output of scripts/validate.sh: patterns/, rheology/ and
choices/NAME/ (each an ensemble: combined.h5, runs/*.h5), choices/choices.tsv,
logs/*.analyse.txt, status.tsv. DOCS receives validation.md and figures/*.png;
DOCS/lammps_collisions.json (scripts/lammps_collisions.py) is included if
present. Every item whose inputs are missing is written as "not run", so a
quick run gives a partial report. Values come from combined.h5; the error
of a value is the seed error (SD/sqrt(n)) as in SPEC §9. Quantities that
combined.h5 does not hold (alternatives, half-layer diagnostics) are derived
here from the runs' raw sums with SPEC §9's formulas, and that derivation is
checked against combined.h5 first. SPEC's definitions are never changed:
alternatives are labelled as such.

Exit status: 0 report written (possibly partial), 1 an item failed with an
error (the report is still written and names it), 2 bad usage.
"""
import argparse
import datetime
import json
import math
import os
import subprocess
import sys
import traceback

import numpy as np

try:
    import tomllib
except ImportError:  # Python < 3.11
    tomllib = None

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)

PHI_F, PHI_C = 0.49, 0.64
PAPER = {
    "a_frictional": 0.240, "a_frictionless": 0.223,
    "e": 0.75, "e_bar": 0.616,
    "eta_ratio_below": 0.80,
    "cone_ratio": 0.8, "sheet_ratio": 2.5,
}
ERRORS = []   # items that failed with an exception


# ------------------------------------------------------------------ small helpers

def s_(x):
    """An HDF5 string attribute as str."""
    if isinstance(x, bytes):
        return x.decode("utf-8", "replace")
    if isinstance(x, np.ndarray) and x.shape == ():
        return s_(x[()])
    return str(x)


def str_list(x):
    """An HDF5 list-of-strings attribute (possibly h5py.Empty) as a list."""
    import h5py
    if x is None or isinstance(x, h5py.Empty):
        return []
    if isinstance(x, (bytes, str)):
        return [s_(x)]
    try:
        return [s_(v) for v in np.asarray(x).ravel()]
    except TypeError:
        return []


def parse_toml(text):
    if tomllib is None:
        raise RuntimeError("tomllib missing (Python >= 3.11 needed)")
    return tomllib.loads(text)


def cfg_get(cfg, dotted, default=None):
    node = cfg
    for part in dotted.split("."):
        if not isinstance(node, dict) or part not in node:
            return default
        node = node[part]
    return node


def flatten(cfg, prefix=""):
    out = {}
    for k, v in cfg.items():
        key = prefix + k
        if isinstance(v, dict):
            out.update(flatten(v, key + "."))
        else:
            out[key] = v
    return out


def fmt(x, err=None, digits=3):
    """x(err) in a readable form; 'nan' for missing values."""
    if x is None or not np.isfinite(x):
        return "n/a"
    if err is None or not np.isfinite(err) or err <= 0:
        return "%.*g" % (digits, x)
    # two significant digits of the error
    e_dec = -int(math.floor(math.log10(err))) + 1
    e_dec = max(e_dec, 0)
    if e_dec > 8:
        return "%.*g" % (digits, x)
    return "%.*f ± %.*f" % (e_dec, x, e_dec, err)


def close(a, b, tol=1e-6):
    return a is not None and b is not None and abs(float(a) - float(b)) <= tol * max(1.0, abs(float(b)))


def rel_dev(a, b):
    """Largest relative difference between two arrays where both are finite."""
    a = np.asarray(a, dtype=float).ravel()
    b = np.asarray(b, dtype=float).ravel()
    m = np.isfinite(a) & np.isfinite(b)
    if not m.any():
        return 0.0
    scale = np.maximum(np.maximum(np.abs(a[m]), np.abs(b[m])), 1e-300)
    return float(np.max(np.abs(a[m] - b[m]) / scale))


def restitution_of(cfg):
    """SPEC §3: e from k_n, eta_n, m = 1 (reduced mass 1/2)."""
    k_n = float(cfg_get(cfg, "contact.k_n", 498.0))
    eta_n = float(cfg_get(cfg, "contact.eta_n", 2.88))
    w2 = 2 * k_n - eta_n ** 2
    if w2 <= 0:
        return float("nan")
    t_c = math.pi / math.sqrt(w2)
    return math.exp(-eta_n * t_c)


def e_eff_of(cfg):
    """SPEC §9: e, replaced by e_bar = e - (pi/2) mu + (9/2) mu^2 when mu > 0;
    analysis.e_eff overrides."""
    if cfg_get(cfg, "analysis.e_eff") is not None:
        return float(cfg_get(cfg, "analysis.e_eff"))
    e = restitution_of(cfg)
    mu = float(cfg_get(cfg, "contact.mu", 0.2))
    return e - 0.5 * math.pi * mu + 4.5 * mu * mu if mu > 0 else e


# ------------------------------------------------------------------ SPEC §9 theory

def chi(phi):
    phi = np.asarray(phi, dtype=float)
    out = np.full(phi.shape, np.nan)
    lo = phi < PHI_F
    mid = (phi >= PHI_F) & (phi < PHI_C)
    out[lo] = (1 - phi[lo] / 2) / (1 - phi[lo]) ** 3
    out[mid] = (1 - PHI_F / 2) * (PHI_C - PHI_F) / ((1 - PHI_F) ** 3 * (PHI_C - phi[mid]))
    return out


def eos_ratio(phi, e):
    return 1 + 2 * np.asarray(phi) * (1 + e) * chi(phi)


def eta_kin(phi, al):
    phi = np.asarray(phi, dtype=float)
    c = chi(phi)
    cs = 32 * (1 - al) * (1 - 2 * al * al) / (81 - 17 * al + 30 * al * al * (1 - al))
    zeta = (5.0 / 12) * c * (1 - al * al) * (1 + 3 * cs / 32)
    nu = c * (1 - (1 - al) ** 2 / 4) * (1 - cs / 64)
    ek = (1 - 0.4 * (1 + al) * (1 - 3 * al) * phi * c) / (nu - zeta / 2)
    gamma = (128 / (5 * math.pi)) * phi * phi * c * (1 + al) * (1 - cs / 32)
    return ek * (1 + 0.8 * phi * c * (1 + al)) + 0.6 * gamma


def eta_fit_form(phi, e, a):
    return (16 * a / 5) * np.sqrt(6 * np.asarray(phi) * eos_ratio(phi, e))


def check_theory():
    """SPEC §9 check values (alpha = 0.616)."""
    got = [float(chi(np.array([0.3]))[0]), float(eta_kin(np.array([0.3]), 0.616)[0]),
           float(eos_ratio(np.array([0.3]), 0.616)[0]), float(chi(np.array([0.5]))[0]),
           float(eta_kin(np.array([0.5]), 0.616)[0]), float(eos_ratio(np.array([0.5]), 0.616)[0])]
    want = [2.4781, 3.0975, 3.4028, 6.0982, 14.630, 10.855]
    return all(abs(g - w) <= 6e-5 * max(1, abs(w)) * 10 for g, w in zip(got, want)), got, want


# ------------------------------------------------------------------ the fits (SPEC §9)

def fit_mu_I(I, mu, err):
    """Weighted by the mu* errors only; mu* = a I and mu* = mu_0 + a I.
    Points with a NaN, I <= 0 or err <= 0 are left out."""
    I, mu, err = (np.asarray(v, dtype=float).ravel() for v in (I, mu, err))
    m = np.isfinite(I) & np.isfinite(mu) & np.isfinite(err) & (I > 0) & (err > 0)
    I, mu, err = I[m], mu[m], err[m]
    out = {"n_points": int(m.sum()), "a": np.nan, "a_err": np.nan, "chi2_dof": np.nan,
           "mu_0": np.nan, "mu_0_err": np.nan, "a_free": np.nan, "a_free_err": np.nan}
    if len(I) == 0:
        return out
    w = 1 / err ** 2
    A00, A01, A11 = w.sum(), (w * I).sum(), (w * I * I).sum()
    r0, r1 = (w * mu).sum(), (w * I * mu).sum()
    out["a"] = r1 / A11
    out["a_err"] = 1 / math.sqrt(A11)
    if len(I) > 1:
        out["chi2_dof"] = float((((mu - out["a"] * I) / err) ** 2).sum() / (len(I) - 1))
        det = A00 * A11 - A01 * A01
        if det > 0:
            out["mu_0"] = (A11 * r0 - A01 * r1) / det
            out["a_free"] = (A00 * r1 - A01 * r0) / det
            out["mu_0_err"] = math.sqrt(A11 / det)
            out["a_free_err"] = math.sqrt(A00 / det)
    return out


# ------------------------------------------------------------------ reading files

class Case:
    def __init__(self, name, group, ensemble_dir):
        self.name = name
        self.config = parse_toml(s_(group.attrs["config"])) if "config" in group.attrs else {}
        self.runs = str_list(group.attrs.get("runs"))
        self.profiles = {k: group["profiles"][k][()] for k in group["profiles"]} if "profiles" in group else None
        self.ejecta = {k: group["ejecta"].attrs[k] for k in group["ejecta"].attrs} if "ejecta" in group else None
        self.fit = {k: group["fit"].attrs[k] for k in group["fit"].attrs} if "fit" in group else None
        self.dir = ensemble_dir
        self._raw = None

    @property
    def mu(self):
        return float(cfg_get(self.config, "contact.mu", 0.2))

    @property
    def phi_tilde(self):
        return float(cfg_get(self.config, "jet.phi_tilde", 0.5))

    def run_files(self):
        fs = [os.path.join(self.dir, "runs", r + ".h5") for r in self.runs]
        return [f for f in fs if os.path.exists(f)]

    def raw(self):
        """Raw sums of the case's run files (None if any is missing)."""
        if self._raw is None:
            files = self.run_files()
            if not files or len(files) != len(self.runs):
                self._raw = False
            else:
                rs = [read_raw(f) for f in files]
                self._raw = rs if all(r is not None for r in rs) else False
        return self._raw or None


class Combined:
    def __init__(self, path):
        import h5py
        self.path = path
        self.dir = os.path.dirname(os.path.abspath(path))
        with h5py.File(path, "r") as f:
            self.failed = str_list(f.attrs.get("failed"))
            self.cases = [Case(n, f["cases"][n], self.dir) for n in f["cases"]] if "cases" in f else []
            self.fits = {}
            if "fits" in f:
                for n in f["fits"]:
                    a = f["fits"][n].attrs
                    d = {k: a[k] for k in a if k != "cases"}
                    d["cases"] = str_list(a.get("cases"))
                    self.fits[n] = d

    def case(self, name):
        return next((c for c in self.cases if c.name == name), None)

    def find(self, **want):
        out = []
        for c in self.cases:
            if all(close(cfg_get(c.config, k.replace("__", "."), None), v) for k, v in want.items()):
                out.append(c)
        return out


def load_combined(path):
    if not os.path.exists(path):
        return None
    return Combined(path)


def read_raw(path):
    import h5py
    with h5py.File(path, "r") as f:
        if "analysis" not in f or "raw" not in f["analysis"]:
            return None
        an = f["analysis"]
        setup = {k: an.attrs[k] for k in ("dz", "dr", "bins", "blocks", "e_eff", "mass", "diameter")}
        setup = {k: float(v) for k, v in setup.items()}
        setup["bins"] = int(setup["bins"])
        raw = {m: {k: an["raw"][m][k][()] for k in an["raw"][m]} for m in ("M", "H", "S")}
        raw["samples"] = an["raw"]["samples"][()]
        return {"file": path, "setup": setup, "raw": raw}


def sum_blocks(raw, blocks=None):
    """One set of sums from the chosen blocks (all by default)."""
    sel = slice(None) if blocks is None else blocks
    out = {m: {k: np.asarray(raw[m][k])[sel].sum(axis=0) for k in raw[m]} for m in ("M", "H", "S")}
    out["samples"] = float(np.asarray(raw["samples"])[sel].sum())
    return out


def add_sums(a, b):
    out = {m: {k: a[m][k] + b[m][k] for k in a[m]} for m in ("M", "H", "S")}
    out["samples"] = a["samples"] + b["samples"]
    return out


def stress_of(mesh, idx, VS, m):
    """n, T_g, P, sigma^K, sigma^C of the bins idx of a mesh (SPEC §9)."""
    c = mesh["count"][idx]
    mass = m * c
    mv = mesh["sum_mv"][idx]
    mvv = mesh["sum_mvv"][idx]
    sk = (mvv - mv[:, :, None] * mv[:, None, :] / mass[:, None, None]) / VS[:, None, None]
    sc = mesh["sum_fr"][idx] / VS[:, None, None]
    n = c / VS
    T = np.trace(sk, axis1=1, axis2=2) / (3 * n)
    P = np.trace(sk + sc, axis1=1, axis2=2) / 3
    return n, T, P, sk, sc


def derive(S, setup, e_eff=None):
    """Every SPEC §9 table quantity from one set of sums, plus labelled
    alternatives and diagnostics (names with alt_ or diag_)."""
    K, dz, dr = setup["bins"], setup["dz"], setup["dr"]
    m, d = setup["mass"], setup["diameter"]
    e = setup["e_eff"] if e_eff is None else e_eff
    M, H, Sh = S["M"], S["H"], S["S"]
    k = np.arange(K)
    V = math.pi * (2 * k + 1) * dr * dr * dz
    VS = V * S["samples"]
    o = {}
    with np.errstate(all="ignore"):
        n, T, P, sk, sc = stress_of(M, slice(0, K), VS, m)
        s = sk + sc
        phi = n * math.pi * d ** 3 / 6
        o.update(n=n, phi=phi, T_g=T, P=P, sigma=s, sigma_kinetic=sk, sigma_contact=sc)
        o["v_r"] = M["sum_mv"][:, 0] / (m * M["count"])
        o["v_z"] = M["sum_mv"][:, 2] / (m * M["count"])
        vr_h = H["sum_mv"][:, 0] / (m * H["count"])
        vz_s = Sh["sum_mv"][:, 2] / (m * Sh["count"])
        dvr = vr_h[K:] - vr_h[:K]
        dvz = vz_s[1:] - vz_s[:-1]
        D = dvr / (dz / 2) + dvz / dr
        z_h = H["sum_z"] / H["count"]
        rho_s = Sh["sum_rho"] / Sh["count"]
        Dc = dvr / (z_h[K:] - z_h[:K]) + dvz / (rho_s[1:] - rho_s[:-1])
        eta0 = 5 * np.sqrt(m * T / math.pi) / (16 * d * d)
        o.update(D_rz=D, D_rz_centroid=Dc)
        o["mu_star"] = -s[:, 0, 2] / P
        o["I"] = D * np.sqrt(m / (P * d))
        o["eta_star"] = (-s[:, 0, 2] / D) / eta0
        o["P_eos"] = n * T * eos_ratio(phi, e)
        o["eta_star_kin"] = eta_kin(phi, e)
        o["valid"] = phi < PHI_C
        # Alternatives the paper leaves open (SPEC keeps sigma_rz = F_r r_z and the paper's D_rz)
        o["alt_mu_zr"] = -s[:, 2, 0] / P
        o["alt_I_centroid"] = Dc * np.sqrt(m / (P * d))
        o["alt_eta_centroid"] = (-s[:, 0, 2] / Dc) / eta0
        o["alt_eta_zr"] = (-s[:, 2, 0] / D) / eta0
        # Diagnostics
        o["diag_Drz_vr_term"] = dvr / (dz / 2)
        o["diag_Drz_vz_term"] = dvz / dr
        o["diag_mu_kinetic"] = -sk[:, 0, 2] / P
        o["diag_mu_contact"] = -sc[:, 0, 2] / P
        o["diag_z_lower"] = z_h[:K]
        o["diag_z_upper"] = z_h[K:]
        VSh = VS / 2
        for tag, idx in (("lower", slice(0, K)), ("upper", slice(K, 2 * K))):
            nh, Th, Ph, skh, sch = stress_of(H, idx, VSh, m)
            ph = nh * math.pi * d ** 3 / 6
            o["diag_phi_" + tag] = ph
            o["diag_P_" + tag] = Ph
            o["diag_T_" + tag] = Th
            o["diag_Peos_ratio_" + tag] = Ph / (nh * Th * eos_ratio(ph, e))
            o["diag_mu_" + tag] = -(skh + sch)[:, 0, 2] / Ph
            o["diag_I_" + tag] = D * np.sqrt(m / (Ph * d))
            o["diag_sigmaK_" + tag] = skh
        # T_g about each half's own mean velocity: what is left of T_g once
        # the mean-flow variation between the two halves is taken out.
        skH = (o["diag_sigmaK_lower"] + o["diag_sigmaK_upper"]) / 2
        o["diag_T_about_halves"] = np.trace(skH, axis1=1, axis2=2) / (3 * n)
        o["diag_H_partition"] = float(np.max(np.abs(H["count"][:K] + H["count"][K:] - M["count"]))) \
            if M["count"].size else 0.0
    return o


def standard_error(sets, key):
    arr = np.array([np.asarray(s_[key], dtype=float) for s_ in sets])
    out = np.full(arr.shape[1:], np.nan)
    with np.errstate(all="ignore"):
        flat = arr.reshape(arr.shape[0], -1)
        res = out.reshape(-1)
        for i in range(flat.shape[1]):
            v = flat[:, i][np.isfinite(flat[:, i])]
            if len(v) >= 2:
                res[i] = np.std(v, ddof=1) / math.sqrt(len(v))
        return res.reshape(arr.shape[1:])


def case_derived(raws, e_eff=None):
    """Value from the pooled sums; error the SD/sqrt(n) of the per-run values
    (of the per-block values with one run), as SPEC §9."""
    setup = raws[0]["setup"]
    total = None
    per = []
    for r in raws:
        s = sum_blocks(r["raw"])
        total = s if total is None else add_sums(total, s)
        per.append(s)
    if len(raws) == 1:
        B = len(raws[0]["raw"]["samples"])
        per = [sum_blocks(raws[0]["raw"], slice(b, b + 1)) for b in range(B)]
    value = derive(total, setup, e_eff)
    sets = [derive(p, setup, e_eff) for p in per]
    err = {}
    for k, v in value.items():
        if isinstance(v, np.ndarray) and v.dtype.kind == "f":
            err[k] = standard_error(sets, k)
    return value, err, setup


# ------------------------------------------------------------------ figures

def plt_():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def savefig(fig, docs, name):
    path = os.path.join(docs, "figures", name)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt_().close(fig)
    return "figures/" + name


# ------------------------------------------------------------------ report items

class Report:
    def __init__(self, out_dir, docs, args):
        self.dir = out_dir
        self.docs = docs
        self.args = args
        self.lines = []
        self.summary = []   # (item, ours, paper, verdict)
        self.rheo = load_combined(os.path.join(out_dir, "rheology", "combined.h5"))
        self.patt = load_combined(os.path.join(out_dir, "patterns", "combined.h5"))

    def w(self, *lines):
        self.lines.extend(lines)

    def item(self, title, fn):
        self.w("", "## " + title, "")
        try:
            fn()
        except Exception as exc:  # a bug or an unreadable file: name it, carry on
            ERRORS.append(title)
            self.w("**failed**: `%s` (see the report log)" % exc)
            self.summary.append((title, "failed", "", "error"))
            traceback.print_exc()

    # ---- 1. patterns
    def patterns(self):
        c = self.patt
        if c is None or not c.cases:
            self.w("not run (no %s)" % os.path.join(self.dir, "patterns", "combined.h5"))
            self.summary.append(("1. cone / sheet", "not run", "cone at 0.8, sheet at 2.5", "not run"))
            return
        rows = []
        for cs in c.cases:
            dj = float(cfg_get(cs.config, "jet.diameter", float("nan")))
            dt = float(cfg_get(cs.config, "target.diameter", float("nan")))
            ej = cs.ejecta or {}
            rows.append((dt / dj, dt, dj, float(ej.get("psi_mean", np.nan)), float(ej.get("psi_mean_err", np.nan)),
                         float(ej.get("psi_std", np.nan)), int(ej.get("removed", 0)), len(cs.runs), cs))
        rows.sort(key=lambda r: r[0])
        ratio = np.array([r[0] for r in rows])
        psi = np.array([r[3] for r in rows])
        perr = np.array([r[4] for r in rows])
        self.w("Ejecta angle psi (degrees; positive toward the jet source, SPEC §9) of every removed grain, "
               "pooled over the seeds; error: SD/sqrt(n) of the per-seed means.", "",
               "| D_tar/D_jet | D_tar [d] | seeds | removed | mean psi [deg] | SD of psi [deg] |",
               "|---|---|---|---|---|---|")
        for r in rows:
            self.w("| %.3g | %.4g | %d | %d | %s | %.1f |" % (r[0], r[1], r[7], r[6], fmt(r[3], r[4]), r[5]))
        # crossover
        cross, cross_err, verdict = self.crossover(ratio, psi, perr)
        p05 = psi[np.isclose(ratio, 0.5)]
        p3 = psi[np.isclose(ratio, 3.0)]
        # figures: side views + psi(ratio)
        plt = plt_()
        fig, ax = plt.subplots(figsize=(6, 4))
        ax.errorbar(ratio, psi, yerr=np.where(np.isfinite(perr), perr, 0), fmt="o-", capsize=3, color="k")
        if np.isfinite(cross):
            half = 0.5 * (p05[0] + p3[0])
            ax.axhline(half, ls=":", color="grey")
            ax.axvline(cross, ls="--", color="tab:red", label="crossover %.2f" % cross)
        for x, lab in ((PAPER["cone_ratio"], "paper: cone"), (PAPER["sheet_ratio"], "paper: sheet")):
            ax.axvline(x, color="tab:blue", alpha=0.3, lw=6)
            ax.text(x, ax.get_ylim()[1], lab, ha="center", va="bottom", fontsize=8)
        ax.axhline(0, color="k", lw=0.5)
        ax.set_xlabel(r"$D_{\rm tar}/D_{\rm jet}$")
        ax.set_ylabel(r"mean ejecta angle $\psi$ [deg]")
        if np.isfinite(cross):
            ax.legend(loc="best", fontsize=8)
        fig_psi = savefig(fig, self.docs, "fig1_ejecta_angle.png")
        fig_side, side_note = self.side_views(rows)
        self.w("", "![side views](%s)" % fig_side if fig_side else "side views: not run", "",
               side_note, "", "![mean ejecta angle](%s)" % fig_psi, "")
        if len(p05) and len(p3):
            self.w("Crossover (mean angle halfway between its values at D_tar/D_jet = 0.5, %.1f deg, and 3, "
                   "%.1f deg; linear interpolation): **%s**. %s" %
                   (p05[0], p3[0], fmt(cross, cross_err) if np.isfinite(cross) else "not crossed", verdict))
            ours = "crossover %s; psi(0.8) %s, psi(2.5) %s" % (
                fmt(cross, cross_err), self.at(ratio, psi, perr, 0.8), self.at(ratio, psi, perr, 2.5))
        else:
            self.w("Crossover: not determined (needs D_tar/D_jet = 0.5 and 3; ran %s)." %
                   ", ".join("%.3g" % r for r in ratio))
            ours = "crossover n/a"
            verdict = "partial"
        tag = "agrees" if verdict.startswith("Consistent") else ("differs" if verdict.startswith("Differs")
                                                                 else "partial")
        self.summary.append(("1. cone / sheet (Fig. 1)", ours, "cone at 0.8, sheet at 2.5 (no number)", tag))

    @staticmethod
    def at(ratio, psi, perr, x):
        m = np.isclose(ratio, x)
        return fmt(psi[m][0], perr[m][0]) + " deg" if m.any() else "n/a"

    @staticmethod
    def crossing(ratio, psi):
        i05 = np.where(np.isclose(ratio, 0.5))[0]
        i3 = np.where(np.isclose(ratio, 3.0))[0]
        if not len(i05) or not len(i3):
            return float("nan")
        half = 0.5 * (psi[i05[0]] + psi[i3[0]])
        for i in range(i05[0], i3[0]):
            a, b = psi[i] - half, psi[i + 1] - half
            if a == 0:
                return float(ratio[i])
            if a * b < 0 or b == 0:
                return float(ratio[i] + (half - psi[i]) * (ratio[i + 1] - ratio[i]) / (psi[i + 1] - psi[i]))
        return float("nan")

    def crossover(self, ratio, psi, perr):
        cross = self.crossing(ratio, psi)
        if not np.isfinite(cross):
            return cross, float("nan"), "Not determined."
        err = float("nan")
        if np.all(np.isfinite(perr)):
            rng = np.random.default_rng(12345)
            draws = [self.crossing(ratio, psi + rng.normal(0, perr)) for _ in range(2000)]
            draws = np.array([x for x in draws if np.isfinite(x)])
            if len(draws) > 10:
                err = float(np.std(draws, ddof=1))
        lo, hi = PAPER["cone_ratio"], PAPER["sheet_ratio"]
        if lo < cross < hi:
            verdict = ("Consistent with the paper: the crossover lies between its cone (0.8) and sheet (2.5) "
                       "examples (the paper gives no crossover value).")
        else:
            verdict = ("Differs: the paper shows a cone at 0.8 and a sheet at 2.5, so its crossover lies "
                       "between them; ours is at %.2f." % cross)
        return cross, err, verdict

    def side_views(self, rows):
        import h5py
        want = [(PAPER["cone_ratio"], "cone"), (PAPER["sheet_ratio"], "sheet")]
        picks = []
        for x, label in want:
            best = min(rows, key=lambda r: abs(r[0] - x)) if rows else None
            if best is None:
                continue
            files = best[8].run_files()
            if files:
                picks.append((x, label, best[0], files[0]))
        if not picks:
            return None, "Side views: not run (no run files)."
        plt = plt_()
        fig, axes = plt.subplots(1, len(picks), figsize=(5.2 * len(picks), 5.2), squeeze=False)
        notes = []
        for ax, (x, label, got, path) in zip(axes[0], picks):
            with h5py.File(path, "r") as f:
                groups = []
                if "snapshots" in f:
                    groups += ["snapshots/" + g for g in f["snapshots"]]
                if "final" in f:
                    groups.append("final")
                cst = f["constants"].attrs
                t_mid = 0.5 * (float(cst.get("t_front", 0.5)) + float(cst.get("z_top", 100.0)))
                # The jet streaming onto the target (Fig. 1 shows the impact, not the
                # grains left at t_max): the state nearest the middle of the jet's
                # passage; /final when it is the nearest.
                g = min(groups, key=lambda gname: abs(float(f[gname].attrs.get("t", 0.0)) - t_mid))
                xs = f[g + "/x"][()]
                ty = f[g + "/type"][()]
                t = float(f[g].attrs.get("t", np.nan))
                r_out = float(cst.get("R_out", 20))
            slab = np.abs(xs[:, 1]) < 1.0
            gr = slab & (ty == 0)
            wa = slab & (ty == 1)
            ax.scatter(xs[gr, 0], xs[gr, 2], s=9, facecolors="white", edgecolors="k", linewidths=0.5,
                       label="grains (%d)" % gr.sum())
            ax.scatter(xs[wa, 0], xs[wa, 2], s=12, c="tab:red", label="wall particles (%d)" % wa.sum())
            ax.set_aspect("equal")
            ax.set_xlim(-r_out, r_out)
            zmax = min(float(np.nanmax(xs[gr, 2])) if gr.any() else 20.0, 2.5 * r_out)
            ax.set_ylim(-6, max(zmax, 10))
            ax.set_xlabel("x [d]")
            ax.set_ylabel("z [d]")
            ax.set_title("%s: D_tar/D_jet = %.3g, t = %.0f (%s)" % (label, got, t, "/" + g), fontsize=9)
            ax.legend(loc="upper right", fontsize=7)
            notes.append("%s: `%s`, `/%s` at t = %.1f d/u0, slab |y| < 1 d%s" %
                         (label, os.path.relpath(path, self.dir), g, t,
                          "" if abs(got - x) < 1e-6 else " (D_tar/D_jet = %.3g: %.3g was not run)" % (got, x)))
        return savefig(fig, self.docs, "fig1_side_views.png"), "Side views (grains open, wall particles red): " + \
            "; ".join(notes) + "."

    # ---- helpers for the rheology items
    def groups(self):
        """(label, mu, fit attrs, cases) for each fit group of the rheology sweep."""
        if self.rheo is None:
            return []
        out = []
        for gname, fit in self.rheo.fits.items():
            cases = [self.rheo.case(n) for n in fit["cases"]]
            cases = [c for c in cases if c is not None]
            if not cases:
                continue
            mu = cases[0].mu
            out.append((gname, mu, fit, sorted(cases, key=lambda c: c.phi_tilde)))
        out.sort(key=lambda g: -g[1])
        return out

    def base_case(self, mu):
        if self.rheo is None:
            return None
        cs = [c for c in self.rheo.cases if close(c.phi_tilde, 0.5) and close(c.mu, mu) and c.profiles is not None]
        return cs[0] if cs else None

    @staticmethod
    def fr_label(mu):
        return "frictional (mu = %g)" % mu if mu > 0 else "frictionless (mu = 0)"

    # ---- 2. Fig. 2
    def fig2(self):
        bases = [(mu, self.base_case(mu)) for mu in (0.2, 0.0)]
        bases = [(mu, c) for mu, c in bases if c is not None]
        if not bases:
            self.w("not run (no phi_tilde = 0.5 case in %s)" % os.path.join(self.dir, "rheology", "combined.h5"))
            self.summary.append(("2. v_r, T_g (Fig. 2)", "not run", "T_g largest on the axis", "not run"))
            return
        plt = plt_()
        fig, axes = plt.subplots(1, 2, figsize=(10, 4))
        verdicts = []
        for mu, c in bases:
            p = c.profiles
            r = p["r_center"]
            st = np.sqrt(p["T_g"])
            st_err = p["T_g_err"] / (2 * st)
            lab = self.fr_label(mu)
            axes[0].errorbar(r, p["v_r"], yerr=p["v_r_err"], fmt="o-", capsize=3, label=lab)
            axes[1].errorbar(r, st, yerr=st_err, fmt="s-", capsize=3, label=lab)
            T, Te = p["T_g"], p["T_g_err"]
            kmax = int(np.nanargmax(T))
            ratio = T[0] / T[kmax]
            ratio_err = ratio * math.sqrt((Te[0] / T[0]) ** 2 + (Te[kmax] / T[kmax]) ** 2) if kmax else 0.0
            sig = (T[kmax] - T[0]) / math.hypot(Te[0], Te[kmax]) if kmax and np.isfinite(Te[kmax]) else 0.0
            self.w("**%s**, %d seed(s) (`%s`):" % (lab, len(c.runs), c.name), "",
                   "| r [d] | v_r [u0] | sqrt(T_g/m) [u0] | T_g [m u0^2] |", "|---|---|---|---|")
            for k in range(len(r)):
                self.w("| %.3g | %s | %s | %s |" % (r[k], fmt(p["v_r"][k], p["v_r_err"][k]),
                                                     fmt(st[k], st_err[k]), fmt(T[k], Te[k])))
            if kmax == 0:
                v = "T_g is largest on the axis (bin 0), as the paper finds: no dead zone."
                verdicts.append("agrees")
            else:
                v = ("T_g is largest at r = %.3g d (bin %d), not on the axis: T_g(axis)/T_g(max) = %s, "
                     "%.1f standard errors below the maximum. The paper finds T_g largest at the centre."
                     % (r[kmax], kmax, fmt(ratio, ratio_err), sig))
                verdicts.append("differs" if sig > 2 else "marginal")
            self.w("", v, "")
            c._fig2 = (ratio, ratio_err, kmax)
        for ax, lab in zip(axes, (r"$\bar v_r$ [$u_0$]", r"$\sqrt{T_g/m}$ [$u_0$]")):
            ax.set_xlabel("r [d]")
            ax.set_ylabel(lab)
            ax.legend(fontsize=8)
        axes[0].set_title(r"$\tilde\phi_0 = 0.5$, $0 < z < \Delta z$")
        self.w("![v_r and sqrt(T_g/m)](%s)" % savefig(fig, self.docs, "fig2_vr_temperature.png"), "",
               "Errors: SD/sqrt(n) over the seeds (SPEC §9). The mean velocity is small at the centre in both "
               "cases, as in the paper. T_g here is the fluctuation about the bin's window mean velocity, so it "
               "includes the mean-flow variation inside the bin (SPEC §9, as the paper defines it); the "
               "diagnostics in item 8 give the part of it that is mean-flow variation between the two halves "
               "of the layer.")
        ours = "; ".join("%s: T_g(axis)/T_g(max) %s" % ("mu=%g" % mu, fmt(c._fig2[0], c._fig2[1]))
                         for mu, c in bases)
        self.summary.append(("2. v_r, T_g (Fig. 2)", ours, "T_g largest on the axis",
                             "agrees" if all(v == "agrees" for v in verdicts) else "/".join(sorted(set(verdicts)))))

    # ---- 3. EOS
    def eos(self):
        if self.rheo is None or not any(c.profiles is not None for c in self.rheo.cases):
            self.w("not run (no rheology profiles)")
            self.summary.append(("3. P vs P_eos", "not run", "good for phi < 0.49; off near the axis", "not run"))
            return
        plt = plt_()
        fig, axes = plt.subplots(1, 2, figsize=(11, 4), constrained_layout=True)
        stats = {}
        rows = []
        for c in self.rheo.cases:
            p = c.profiles
            if p is None:
                continue
            q = p["P"] / p["P_eos"]
            ok = p["eos_valid"].astype(bool) & np.isfinite(q)
            for k in np.where(ok)[0]:
                rows.append((c.mu, c.phi_tilde, k, p["phi"][k], q[k]))
        rows = np.array(rows, dtype=float)
        for mu in sorted(set(rows[:, 0]), reverse=True):
            sel = rows[:, 0] == mu
            dil = sel & (rows[:, 3] < PHI_F)
            dense = sel & (rows[:, 3] >= PHI_F)
            axis = dil & (rows[:, 2] == 0)
            off = dil & (rows[:, 2] > 0)
            st = {
                "dilute": (np.mean(np.abs(rows[dil, 4] - 1)) if dil.any() else np.nan, int(dil.sum())),
                "dilute_axis": (np.mean(np.abs(rows[axis, 4] - 1)) if axis.any() else np.nan, int(axis.sum())),
                "dilute_off": (np.mean(np.abs(rows[off, 4] - 1)) if off.any() else np.nan, int(off.sum())),
                "dense": (np.mean(np.abs(rows[dense, 4] - 1)) if dense.any() else np.nan, int(dense.sum())),
                "mean_ratio": np.mean(rows[dil, 4]) if dil.any() else np.nan,
            }
            stats[mu] = st
            mk = "o" if mu > 0 else "s"
            sc = axes[0].scatter(rows[sel, 3], rows[sel, 4], c=rows[sel, 2], cmap="viridis", marker=mk,
                                 vmin=0, vmax=max(rows[:, 2].max(), 1), label=self.fr_label(mu))
        axes[0].axhline(1, color="k", lw=0.8)
        axes[0].axvline(PHI_F, color="grey", ls=":")
        axes[0].set_xlabel(r"$\phi$")
        axes[0].set_ylabel(r"$P / P_{\rm eos}$")
        axes[0].legend(fontsize=8)
        fig.colorbar(sc, ax=axes[0], label="radial bin k")
        for c in self.rheo.cases:
            p = c.profiles
            if p is None:
                continue
            ok = p["eos_valid"].astype(bool)
            axes[1].loglog(p["P_eos"][ok], p["P"][ok], "o" if c.mu > 0 else "s", ms=4,
                           color="tab:blue" if c.mu > 0 else "tab:orange")
        lim = [np.nanmin(rows[:, 4]) * 0 + 1e-4, 1]
        axes[1].loglog(lim, lim, "k-", lw=0.8)
        axes[1].set_xlabel(r"$P_{\rm eos}$ [$m u_0^2/d^3$]")
        axes[1].set_ylabel(r"$P$ [$m u_0^2/d^3$]")
        self.w("P = tr sigma / 3 against P_eos = n T_g [1 + 2 phi (1 + e) chi] (e_bar = %.4f frictional, e "
               "frictionless), every bin of every case with phi < phi_c:" % e_eff_of({"contact": {"mu": 0.2}}), "",
               "![P vs P_eos](%s)" % savefig(fig, self.docs, "fig_eos.png"), "",
               "| friction | mean abs(P/P_eos - 1), phi < 0.49 (bins) | axis bin only | off-axis bins | "
               "0.49 <= phi < 0.64 | mean P/P_eos, phi < 0.49 |", "|---|---|---|---|---|---|")
        for mu, st in stats.items():
            self.w("| %s | %.3f (%d) | %.3f (%d) | %.3f (%d) | %s | %.3f |" % (
                self.fr_label(mu), st["dilute"][0], st["dilute"][1], st["dilute_axis"][0], st["dilute_axis"][1],
                st["dilute_off"][0], st["dilute_off"][1],
                "%.3f (%d)" % st["dense"] if st["dense"][1] else "none", st["mean_ratio"]))
        halves = self.halves_eos()
        if halves:
            self.w("", "Where the deviation sits (from the runs' raw sums, mesh H, phi < 0.49): mean "
                   "abs(P/P_eos - 1) in the lower half 0 < z < dz/2 (the layer touching the wall) and in the upper "
                   "half dz/2 < z < dz:", "", "| friction | lower half | upper half |", "|---|---|---|")
            for mu, (lo, hi) in halves.items():
                self.w("| %s | %.3f (%d bins) | %.3f (%d bins) |" % (self.fr_label(mu), lo[0], lo[1], hi[0], hi[1]))
        worst = max((st["dilute"][0] for st in stats.values()), default=np.nan)
        good = np.isfinite(worst) and worst < 0.1
        self.w("", "The paper calls the EOS a good approximation for phi < phi_f and sees a deviation in the denser "
               "bins near the axis. %s" % (
                   "We agree within 10% on average." if good else
                   "Our mean deviation for phi < 0.49 is %.0f%%, so we do not reproduce 'good agreement' at this "
                   "level; P exceeds P_eos (mean ratio above). The bin 0 < z < dz includes the layer in contact "
                   "with the wall, where the contact stress carries the jet's momentum flux onto the target and the "
                   "density is layered; P_eos is a homogeneous-gas relation. To decide: compare the upper half "
                   "alone (above) and the dz = 2.5 / 10 choices (item 7), and state the paper's tolerance for "
                   "'good'." % (100 * worst)))
        ours = "; ".join("mu=%g: %.0f%% (axis %.0f%%)" % (mu, 100 * st["dilute"][0], 100 * st["dilute_axis"][0])
                         for mu, st in stats.items())
        self.summary.append(("3. P vs P_eos", "mean abs(P/P_eos-1), phi<0.49: " + ours,
                             "good for phi < 0.49; off near the axis", "agrees" if good else "differs"))

    def halves_eos(self):
        out = {}
        if self.rheo is None:
            return out
        acc = {}
        for c in self.rheo.cases:
            raws = c.raw()
            if raws is None or c.profiles is None:
                continue
            v, _, _ = case_derived(raws)
            for tag in ("lower", "upper"):
                q = v["diag_Peos_ratio_" + tag]
                ph = v["diag_phi_" + tag]
                ok = np.isfinite(q) & (ph < PHI_F)
                acc.setdefault((c.mu, tag), []).extend(list(np.abs(q[ok] - 1)))
        for mu in sorted({k[0] for k in acc}, reverse=True):
            lo = acc.get((mu, "lower"), [])
            hi = acc.get((mu, "upper"), [])
            out[mu] = ((np.mean(lo) if lo else np.nan, len(lo)), (np.mean(hi) if hi else np.nan, len(hi)))
        return out

    # ---- 4. mu*(I)
    def mu_I(self):
        gs = self.groups()
        if not gs:
            self.w("not run (no fit groups in the rheology combined.h5)")
            self.summary.append(("4. mu* = a I (Fig. 3)", "not run", "a = 0.240 / 0.223, mu_0 = 0", "not run"))
            return
        plt = plt_()
        fig, axes = plt.subplots(1, len(gs), figsize=(5.5 * len(gs), 4.3), squeeze=False)
        self.w("Fits over the bins of every case of a fit group (one friction case; phi_tilde %s), weighted by the "
               "mu* errors (SPEC §9); as written by granjet in /fits/GROUP." %
               ", ".join(sorted({"%g" % c.phi_tilde for g in gs for c in g[3]})), "",
               "| group | points | a (through origin) | a_err x sqrt(chi2/dof) | paper a | a / a_paper | chi2/dof "
               "| mu_0 (free) | mu_0 / err | a (free) |", "|---|---|---|---|---|---|---|---|---|---|")
        verdict = []
        ours = []
        for ax, (gname, mu, fit, cases) in zip(axes[0], gs):
            pa = PAPER["a_frictional"] if mu > 0 else PAPER["a_frictionless"]
            a, ae = float(fit["a"]), float(fit["a_err"])
            m0, m0e = float(fit.get("mu_0", np.nan)), float(fit.get("mu_0_err", np.nan))
            af, afe = float(fit.get("a_free", np.nan)), float(fit.get("a_free_err", np.nan))
            chi = float(fit["chi2_dof"])
            self.w("| `%s` (%s) | %d | %s | %.2g | %.3f | %.2f | %.3g | %s | %.1f | %s |" % (
                gname, self.fr_label(mu), int(fit.get("n_points", 0)), fmt(a, ae),
                ae * math.sqrt(chi) if np.isfinite(chi) else np.nan, pa, a / pa,
                float(fit["chi2_dof"]), fmt(m0, m0e), m0 / m0e if m0e > 0 else np.nan, fmt(af, afe)))
            ours.append("mu=%g: a %s (chi2/dof %.3g), mu_0 %s" % (mu, fmt(a, ae), float(fit["chi2_dof"]),
                                                                  fmt(m0, m0e)))
            agree = abs(a - pa) < 3 * ae * max(1.0, math.sqrt(chi)) + 0.1 * pa and (not np.isfinite(m0) or abs(m0) < 3 * m0e)
            verdict.append(agree)
            cmap = plt.get_cmap("viridis")
            Imax = 0
            for c in cases:
                p = c.profiles
                if p is None:
                    continue
                ok = p["eos_valid"].astype(bool) & (p["I"] > 0)
                col = cmap((c.phi_tilde - 0.3) / 0.6 if len(cases) > 1 else 0.3)
                ax.errorbar(p["I"][ok], p["mu_star"][ok], xerr=p["I_err"][ok], yerr=p["mu_star_err"][ok], fmt="o",
                            ms=4, capsize=2, color=col, label=r"$\tilde\phi_0$ = %g" % c.phi_tilde)
                if ok.any():
                    Imax = max(Imax, float(np.nanmax(p["I"][ok])))
            xs = np.linspace(0, max(Imax, 1e-3) * 1.1, 50)
            ax.plot(xs, a * xs, "k-", label="a I, a = %.3g" % a)
            if np.isfinite(m0):
                ax.plot(xs, m0 + af * xs, "k--", label=r"$\mu_0$ + a I")
            ax.plot(xs, pa * xs, color="tab:red", ls=":", label="paper a = %.3f" % pa)
            ax.set_xlabel("I")
            ax.set_ylabel(r"$\mu^*$")
            ax.set_title(self.fr_label(mu), fontsize=9)
            ax.legend(fontsize=7)
        self.w("", "![mu* vs I](%s)" % savefig(fig, self.docs, "fig3_mu_I.png"), "")
        self.w("The paper says its points lie on mu* = a I 'within error bars'. A chi2/dof far above 1 says ours do "
               "not at the precision of our seed errors; a_err x sqrt(chi2/dof) is the error a would need to cover "
               "the scatter. Where a and mu_0 differ from the paper, item 8 breaks the fit down bin by bin.")
        self.summary.append(("4. mu* = a I (Fig. 3)", "; ".join(ours), "a = 0.240 (mu=0.2), 0.223 (mu=0); mu_0 = 0",
                             "agrees" if all(verdict) else "differs"))

    # ---- 5. eta*
    def eta(self):
        gs = self.groups()
        if not gs:
            self.w("not run (no fit groups in the rheology combined.h5)")
            self.summary.append(("5. eta* vs kinetic theory (Fig. 4)", "not run", "below 80% of eta*_kin",
                                 "not run"))
            return
        plt = plt_()
        fig, ax = plt.subplots(figsize=(6.5, 4.5))
        phis = np.linspace(0.02, 0.635, 200)
        self.w("eta* = (-sigma_rz / D_rz) / eta0 per bin, the paper's fitted form eta*_fit = (16 a / 5) sqrt(6 phi "
               "(1 + 2 phi (1 + e) chi)) and Garzo-Dufty eta*_kin (alpha = e_eff). The paper's statement compares "
               "its eta*_fit with eta*_kin.", "",
               "| group | e_eff | max of eta*_fit/eta*_kin, our a | same, paper's a | measured eta*/eta*_kin "
               "per bin: median (range) |", "|---|---|---|---|---|")
        ok_all = []
        ours = []
        for (gname, mu, fit, cases), col in zip(gs, ("tab:blue", "tab:orange", "tab:green", "tab:red")):
            e = e_eff_of(cases[0].config)
            a = float(fit["a"])
            pa = PAPER["a_frictional"] if mu > 0 else PAPER["a_frictionless"]
            kin = eta_kin(phis, e)
            r_ours = np.nanmax(eta_fit_form(phis, e, a) / kin)
            r_paper = np.nanmax(eta_fit_form(phis, e, pa) / kin)
            meas = []
            for c in cases:
                p = c.profiles
                if p is None:
                    continue
                ok = p["eos_valid"].astype(bool) & np.isfinite(p["eta_star"]) & (p["D_rz"] > 0)
                ax.errorbar(p["phi"][ok], p["eta_star"][ok], yerr=p["eta_star_err"][ok], fmt="o" if mu > 0 else "s",
                            ms=4, capsize=2, color=col, alpha=0.7)
                meas += list(p["eta_star"][ok] / p["eta_star_kin"][ok])
            ls = "-" if mu > 0 else "--"
            ax.plot(phis, kin, color="k", ls=ls, label=r"$\eta^*_{\rm kin}$, %s" % self.fr_label(mu))
            ax.plot(phis, eta_fit_form(phis, e, a), color=col, ls=ls, label=r"$\eta^*_{\rm fit}$, our a = %.3g" % a)
            ax.plot(phis, eta_fit_form(phis, e, pa), color=col, ls=":", label=r"$\eta^*_{\rm fit}$, paper a = %.3f" % pa)
            med = (np.median(meas), np.min(meas), np.max(meas)) if meas else (np.nan,) * 3
            self.w("| `%s` (%s) | %.4f | %.2f | %.2f | %.2f (%.2f .. %.2f) |" % (
                gname, self.fr_label(mu), e, r_ours, r_paper, *med))
            ok_all.append(r_ours < PAPER["eta_ratio_below"])
            ours.append("mu=%g: eta*_fit/eta*_kin <= %.2f, measured median %.2f" % (mu, r_ours, med[0]))
        ax.set_yscale("log")
        ax.set_xlabel(r"$\phi$")
        ax.set_ylabel(r"$\eta^*$")
        ax.legend(fontsize=7)
        self.w("", "![eta* vs phi](%s)" % savefig(fig, self.docs, "fig4_eta_phi.png"), "",
               "With the paper's own a the fitted form stays below %.0f%% of eta*_kin (a check of the formulas: it "
               "reproduces the paper's statement). eta*_fit scales with a, so the ratio moves with our a (item 4)."
               " The measured per-bin eta* is noisy where D_rz is small (near the axis)." %
               (100 * PAPER["eta_ratio_below"]))
        self.summary.append(("5. eta* vs kinetic theory (Fig. 4)", "; ".join(ours), "eta*_fit below 80% of eta*_kin",
                             "agrees" if all(ok_all) else "differs"))

    # ---- 6. LAMMPS
    def lammps(self):
        path = os.path.join(self.docs, "lammps_collisions.json")
        if not os.path.exists(path):
            self.w("not run (no %s; run scripts/lammps_collisions.py)" % path)
            self.summary.append(("6. contacts vs LAMMPS", "not run", "(SPEC §3: agree as dt -> 0)", "not run"))
            return
        with open(path) as fh:
            doc = json.load(fh)
        md = os.path.join(self.docs, "lammps_collisions.md")
        if os.path.exists(md):
            with open(md) as fh:
                self.w(fh.read().strip())
        s = doc["summary"]
        per = s.get("per_dt", {})
        conv = ""
        if len(per) > 1:
            fs = sorted(per, key=float)
            r = [per[f]["max_rel_v"] for f in fs]
            order = math.log(r[-1] / r[0]) / math.log(float(fs[-1]) / float(fs[0])) if r[0] > 0 else float("nan")
            conv = (" The difference falls as dt^%.2f: first order, as it must with a force that switches on and "
                    "off discontinuously (the dashpot at contact onset and end) and SPEC §3's first-order history "
                    "update; so the two codes converge to the same collision." % order)
        self.w("", "Both codes run the same SPEC §3 contact law (exactly LAMMPS's gran/hooke/history, no "
               "clamping of the dashpot); LAMMPS integrates velocity Verlet, granjet AB2.%s%s" %
               (conv, " (quick mode: one collision, one dt.)" if doc.get("quick") else ""))
        ok = s["max_rel_v"] < 1e-3 and s["max_rel_w"] < 1e-2
        self.summary.append(("6. contacts vs LAMMPS", "max rel diff at dt = %g t_c: v %.1e, w %.1e" %
                             (s["finest_dt_fraction"], s["max_rel_v"], s["max_rel_w"]),
                             "(not in the paper; SPEC §3: agree as dt -> 0)", "agrees" if ok else "differs"))

    # ---- 7. choices
    def choices(self):
        tsv = os.path.join(self.dir, "choices", "choices.tsv")
        base = {mu: self.base_case(mu) for mu in (0.2, 0.0)}
        base = {mu: c for mu, c in base.items() if c is not None}
        if not base:
            self.w("not run (no base case: rheology at phi_tilde = 0.5)")
            self.summary.append(("7. choices the paper leaves open", "not run", "", "not run"))
            return
        rows = []   # (name, description, mu, metrics dict or None, note)
        for mu, c in base.items():
            rows.append(("base", "SPEC defaults (the rheology sweep's phi_tilde = 0.5 case, %d seeds)" % len(c.runs),
                         mu, self.metrics(c), ""))
        # alternatives that need no re-run
        for mu, c in base.items():
            for name, desc in (("I_from_D_rz_centroid", "I (and eta*) from D_rz_centroid instead of the paper's "
                                "spacing"), ("sigma_zr", "mu* (and eta*) from sigma_zr = F_z r_r instead of "
                                             "sigma_rz")):
                rows.append((name, desc + " (no re-run: the base runs)", mu, self.metrics(c, alt=name), ""))
        table = []
        if os.path.exists(tsv):
            with open(tsv) as fh:
                lines = fh.read().splitlines()[1:]
            for ln in lines:
                parts = ln.split("\t")
                if len(parts) < 4:
                    continue
                table.append(parts)
        for name, frs, change, desc in table:
            comb = load_combined(os.path.join(self.dir, "choices", name, "combined.h5"))
            mus = [0.2, 0.0] if frs == "both" else [0.2]
            for mu in mus:
                if mu not in base:
                    continue
                cs = [c for c in comb.cases if close(c.mu, mu) and c.profiles is not None] if comb else []
                if not cs:
                    rows.append((name, desc, mu, None, "not run"))
                    continue
                note = self.config_diff(base[mu], cs[0])
                if name.startswith("e_eff"):
                    note += self.same_dynamics(base[mu], cs[0])
                rows.append((name, desc, mu, self.metrics(cs[0]), note))
        self.w("Each choice is the base (rheology preset, phi_tilde = 0.5, the same seeds) with one change; values "
               "are those of the case alone (a and mu_0 from the fit over its own bins, /cases/CASE/fit), so the "
               "base row is the reference. T_g ratio: T_g(axis)/T_g(max bin). eta ratio: median over the bins "
               "(phi < phi_c, D_rz > 0) of eta*/eta*_kin. Most choices change only the analysis, so the runs' "
               "trajectories are the same as the base's and the differences are systematic, not noise: the "
               "errors (seed errors) are strongly correlated between rows.", "",
               "| choice | friction | a | chi2/dof | mu_0 | T_g(axis)/T_g(max) | eta*/eta*_kin | note |",
               "|---|---|---|---|---|---|---|---|")
        for name, desc, mu, mt, note in rows:
            if mt is None:
                self.w("| %s: %s | %s | not run | | | | | %s |" % (name, desc, "mu=%g" % mu, note))
                continue
            self.w("| %s: %s | mu=%g | %s | %.3g | %s | %s | %.2f | %s |" % (
                name, desc, mu, fmt(mt["a"], mt["a_err"]), mt["chi2_dof"], fmt(mt["mu_0"], mt["mu_0_err"]),
                fmt(mt["T_ratio"], mt["T_ratio_err"]), mt["eta_ratio"], note))
        # figure: a per choice
        plt = plt_()
        fig, ax = plt.subplots(figsize=(7, 0.35 * len(rows) + 1.5))
        ys = np.arange(len(rows))
        for y, (name, desc, mu, mt, note) in zip(ys, rows):
            if mt is None:
                continue
            ax.errorbar(mt["a"], y, xerr=mt["a_err"], fmt="o" if mu > 0 else "s",
                        color="tab:blue" if mu > 0 else "tab:orange")
        ax.set_yticks(ys)
        ax.set_yticklabels(["%s (mu=%g)" % (r[0], r[2]) for r in rows], fontsize=7)
        ax.axvline(PAPER["a_frictional"], color="tab:blue", ls=":", label="paper, frictional")
        ax.axvline(PAPER["a_frictionless"], color="tab:orange", ls=":", label="paper, frictionless")
        ax.set_xlabel("a (mu* = a I, through the origin)")
        ax.legend(fontsize=7)
        self.w("", "![a by choice](%s)" % savefig(fig, self.docs, "fig_choices_a.png"), "")
        ran = [r for r in rows if r[3] is not None and r[0] != "base"]
        if ran:
            spread = {}
            for name, desc, mu, mt, note in ran:
                b = next(r[3] for r in rows if r[0] == "base" and r[2] == mu)
                spread[(name, mu)] = mt["a"] / b["a"] - 1
            big = max(spread.items(), key=lambda kv: abs(kv[1]))
            self.w("The largest move of a is %s (mu = %g): %+.0f%% of the base value." %
                   (big[0][0], big[0][1], 100 * big[1]))
            near = [(name, mu, mt["a"]) for name, desc, mu, mt, note in ran
                    if abs(mt["a"] / (PAPER["a_frictional"] if mu > 0 else PAPER["a_frictionless"]) - 1) < 0.2]
            self.w("Choices that bring a within 20%% of the paper's value: %s." % (
                ", ".join("%s (mu = %g, a = %.3g)" % t for t in near) if near else "none"))
        n_ran = len({r[0] for r in rows if r[3] is not None}) - 1
        self.summary.append(("7. choices the paper leaves open", "%d choice(s) evaluated (table)" % n_ran,
                             "(not in the paper)", "see table" if n_ran else "not run"))

    @staticmethod
    def config_diff(base, other):
        """The keys (beyond seeds, run.*, output.*) in which a choice's config
        differs from the base's: a check that it is one change."""
        fb, fo = flatten(base.config), flatten(other.config)
        keys = sorted(set(fb) | set(fo))
        diff = [k for k in keys if fb.get(k) != fo.get(k) and not k.startswith(("run.", "output.")) and k != "jet.seed"]
        return "changed: " + ", ".join("%s = %s" % (k, fo.get(k, "(default)")) for k in diff) if diff else \
            "no config difference!"

    @staticmethod
    def same_dynamics(base, other):
        """e_eff only enters the analysis: the raw sums must equal the base's."""
        rb, ro = base.raw(), other.raw()
        if rb is None or ro is None:
            return ""
        same = len(rb) == len(ro) and all(
            np.array_equal(a["raw"][m][k], b["raw"][m][k]) for a, b in zip(rb, ro) for m in ("M", "H", "S")
            for k in a["raw"][m])
        return "; raw sums %s the base's" % ("bitwise equal to" if same else "DIFFER from")

    def metrics(self, case, alt=None):
        p = case.profiles
        T, Te = p["T_g"], p["T_g_err"]
        kmax = int(np.nanargmax(T))
        T_ratio = T[0] / T[kmax]
        T_ratio_err = T_ratio * math.sqrt((Te[0] / T[0]) ** 2 + (Te[kmax] / T[kmax]) ** 2) if kmax else 0.0
        valid = p["eos_valid"].astype(bool)
        if alt is None:
            I, mu, err = p["I"], p["mu_star"], p["mu_star_err"]
            eta, D = p["eta_star"], p["D_rz"]
        else:
            raws = case.raw()
            v, e, _ = case_derived(raws) if raws else (None, None, None)
            if alt == "I_from_D_rz_centroid":
                P = p["P"]
                I = p["D_rz_centroid"] * np.sqrt(case_md(case) / P)
                mu, err = p["mu_star"], p["mu_star_err"]
                eta = v["alt_eta_centroid"] if v else np.full_like(I, np.nan)
                D = p["D_rz_centroid"]
            else:
                I = p["I"]
                mu = -p["sigma"][:, 2, 0] / p["P"]
                err = e["alt_mu_zr"] if e else p["mu_star_err"]
                eta = v["alt_eta_zr"] if v else np.full_like(I, np.nan)
                D = p["D_rz"]
        I = np.where(valid, I, np.nan)
        fit = fit_mu_I(I, mu, err)
        ok = valid & np.isfinite(eta) & (D > 0)
        eta_ratio = float(np.median(eta[ok] / p["eta_star_kin"][ok])) if ok.any() else float("nan")
        fit.update(T_ratio=T_ratio, T_ratio_err=T_ratio_err, eta_ratio=eta_ratio)
        return fit

    # ---- 8. investigation of the slope
    def investigation(self):
        bases = [(mu, self.base_case(mu)) for mu in (0.2, 0.0)]
        bases = [(mu, c) for mu, c in bases if c is not None and c.raw() is not None]
        if not bases:
            self.w("not run (needs the base case's run files)")
            return
        # 8a: check the re-derivation against combined.h5
        worst = 0.0
        part = 0.0
        keys = ("n", "phi", "v_r", "v_z", "T_g", "P", "P_eos", "sigma", "D_rz", "D_rz_centroid", "mu_star", "I",
                "eta_star", "eta_star_kin")
        ncase = 0
        for c in self.rheo.cases:
            raws = c.raw()
            if raws is None or c.profiles is None:
                continue
            v, e, _ = case_derived(raws)
            ncase += 1
            part = max(part, v["diag_H_partition"])
            for k in keys:
                worst = max(worst, rel_dev(v[k], c.profiles[k]))
                if k + "_err" in c.profiles and k in e:
                    worst = max(worst, rel_dev(e[k], c.profiles[k + "_err"]))
        ok_theory, got, want = check_theory()
        self.w("Cross-check first: SPEC §9 re-derived here (numpy) from the raw sums of the runs of %d case(s) "
               "agrees with granjet's combined.h5 values and seed errors to a largest relative difference of "
               "%.1e; the SPEC §9 check values of chi, eta*_kin and P/(nT) are %s; mesh H partitions M exactly "
               "(largest count mismatch %g)." % (ncase, worst, "reproduced" if ok_theory else
                                                   "NOT reproduced (%s vs %s)" % (got, want), part), "")
        for mu, c in bases:
            v, e, su = case_derived(c.raw())
            K = su["bins"]
            r = (np.arange(K) + 0.5) * su["dr"]
            self.w("**%s, phi_tilde = 0.5** (%d seed(s)), per radial bin:" % (self.fr_label(mu), len(c.runs)), "",
                   "| r [d] | I | mu* | mu*/I | dv_r/dz term | dv_z/dr term | mu* kinetic part | mu* contact part "
                   "| mu*, lower half | mu*, upper half | P/P_eos lower | P/P_eos upper | mean z lower, upper [d] "
                   "| T_g about half means / T_g |", "|" + "---|" * 14)
            for k in range(K):
                self.w("| %.3g | %s | %s | %.2f | %.4f | %.4f | %.3f | %.3f | %.3f | %.3f | %.2f | %.2f | %.2f, %.2f "
                       "| %.2f |" % (
                           r[k], fmt(v["I"][k], e["I"][k]), fmt(v["mu_star"][k], e["mu_star"][k]),
                           v["mu_star"][k] / v["I"][k], v["diag_Drz_vr_term"][k], v["diag_Drz_vz_term"][k],
                           v["diag_mu_kinetic"][k], v["diag_mu_contact"][k], v["diag_mu_lower"][k],
                           v["diag_mu_upper"][k], v["diag_Peos_ratio_lower"][k], v["diag_Peos_ratio_upper"][k],
                           v["diag_z_lower"][k], v["diag_z_upper"][k], v["diag_T_about_halves"][k] / v["T_g"][k]))
            self.w("")
        # 8b: fits of the variants over each group
        self.w("Fits of mu* against I over each fit group (all phi_tilde of one friction), for SPEC's definitions "
               "and for labelled variants. Only the first row is the SPEC result; the others show what moves "
               "a and mu_0:", "", "| group | variant | points | a (origin) | chi2/dof | mu_0 | a (free) |",
               "|---|---|---|---|---|---|---|")
        for gname, mu, fit, cases in self.groups():
            acc = {}
            for c in cases:
                raws = c.raw()
                if raws is None:
                    continue
                v, e, su = case_derived(raws)
                valid = v["valid"]
                m_, d_ = su["mass"], su["diameter"]
                var = {
                    "SPEC (as granjet)": (v["I"], v["mu_star"], e["mu_star"]),
                    "I with D_rz_centroid": (v["alt_I_centroid"], v["mu_star"], e["mu_star"]),
                    "mu* with sigma_zr": (v["I"], v["alt_mu_zr"], e["alt_mu_zr"]),
                    "diagnostic: upper half only (mu*, P of dz/2 < z < dz)": (v["diag_I_upper"], v["diag_mu_upper"],
                                                                           e["diag_mu_upper"]),
                    "diagnostic: lower half only (0 < z < dz/2)": (v["diag_I_lower"], v["diag_mu_lower"],
                                                                 e["diag_mu_lower"]),
                    "diagnostic: contact stress only in mu*": (v["I"], v["diag_mu_contact"], e["diag_mu_contact"]),
                    "diagnostic: I = D_rz d sqrt(rho_p / P) (GDR, rho_p = 6m/(pi d^3))":
                        (v["I"] * math.sqrt(6 / math.pi), v["mu_star"], e["mu_star"]),
                    "diagnostic: the paper's printed I = D_rz sqrt(P/(m d))":
                        (v["D_rz"] * np.sqrt(v["P"] / (m_ * d_)), v["mu_star"], e["mu_star"]),
                }
                for name, (I, mu_s, err) in var.items():
                    t = acc.setdefault(name, ([], [], []))
                    t[0].extend(np.where(valid, I, np.nan))
                    t[1].extend(mu_s)
                    t[2].extend(err)
            for name, (I, mu_s, err) in acc.items():
                ft = fit_mu_I(I, mu_s, err)
                self.w("| `%s` | %s | %d | %s | %.3g | %s | %s |" % (
                    gname, name, ft["n_points"], fmt(ft["a"], ft["a_err"]), ft["chi2_dof"],
                    fmt(ft["mu_0"], ft["mu_0_err"]), fmt(ft["a_free"], ft["a_free_err"])))
        self.w("", "Reading the tables (SPEC's definitions are not changed; the variants only show what moves "
               "the numbers):", "")
        for mu, c in bases:
            for line in self.reading(mu, c):
                self.w("- " + line)
        self.w("- Rescaling I (the GDR convention) only divides a by sqrt(6/pi) = 1.38; the paper's printed "
               "I = D_rz sqrt(P/md) is not dimensionless and moves a the other way. D_rz_centroid and sigma_zr "
               "are the two alternatives SPEC names (item 7). Deciding which definitions the paper used needs "
               "its code or its per-bin values.")

    def reading(self, mu, c):
        """Plain statements, with numbers, of what the base case's bins show."""
        v, e, su = case_derived(c.raw())
        lab = "%s:" % self.fr_label(mu)
        out = []
        ok = v["valid"] & np.isfinite(v["I"]) & (v["I"] > 0) & np.isfinite(v["mu_star"])
        if ok.sum() >= 2:
            q = v["mu_star"][ok] / v["I"][ok]
            typ = np.nanmedian(e["mu_star"][ok])
            out.append("%s mu*/I ranges from %.2f to %.2f over the bins with I > 0, while the seed error of mu* is "
                       "about %.1g: one a cannot fit them, which is what a chi2/dof far above 1 says (the misfit is "
                       "systematic, not noise)." % (lab, q.min(), q.max(), typ))
        vr, vz = v["diag_Drz_vr_term"], v["diag_Drz_vz_term"]
        with np.errstate(all="ignore"):
            keep = np.abs(vr + vz) / (np.abs(vr) + np.abs(vz))
        opp = [k for k in range(len(vr)) if np.isfinite(keep[k]) and vr[k] * vz[k] < 0 and keep[k] < 0.6]
        if opp:
            out.append("%s in bin(s) %s the two terms of D_rz nearly cancel (dv_r/dz term %s, dv_z/dr term %s: "
                       "D_rz keeps %s of the sum of their sizes), so I is small there (%s) while mu* is not (%s); "
                       "such bins raise the slope through the origin and the intercept mu_0." % (
                           lab, ", ".join(str(k) for k in opp), ", ".join("%.3g" % vr[k] for k in opp),
                           ", ".join("%.3g" % vz[k] for k in opp), ", ".join("%.0f%%" % (100 * keep[k]) for k in opp),
                           ", ".join("%.3g" % v["I"][k] for k in opp), ", ".join("%.3g" % v["mu_star"][k] for k in opp)))
        lo, hi = v["diag_mu_lower"], v["diag_mu_upper"]
        okh = np.isfinite(lo) & np.isfinite(hi) & v["valid"]
        if okh.any():
            wall = np.mean(lo[okh]) > np.mean(hi[okh])
            out.append("%s mu* in the lower half of the layer (0 < z < dz/2, mean grain height %.2f d; it holds the "
                       "grain-wall contacts, whose midpoints lie near z = d/2) averages %.3f over the bins, in the "
                       "upper half %.3f; P/P_eos averages %.2f below and %.2f above.%s" % (
                           lab, np.nanmean(v["diag_z_lower"][okh]), np.mean(lo[okh]), np.mean(hi[okh]),
                           np.nanmean(v["diag_Peos_ratio_lower"][okh]), np.nanmean(v["diag_Peos_ratio_upper"][okh]),
                           " The wall layer carries most of the shear stress: sigma_rz there is the wall's traction "
                           "on the grains sliding over it (friction%s and the bumps of the wall spheres), while D_rz "
                           "is the bulk gradient between the two halves." % ("" if mu > 0 else ": none here,") if wall else ""))
        mc, mt = v["diag_mu_contact"], v["mu_star"]
        okc = np.isfinite(mc) & np.isfinite(mt) & (np.abs(mt) > 0) & v["valid"]
        if okc.any():
            out.append("%s the contact stress gives %.0f%% of sum(mu*) over the bins, the kinetic stress the rest; "
                       "the mean-flow variation between the two halves is %.0f%% of T_g on average." % (
                           lab, 100 * mc[okc].sum() / mt[okc].sum(),
                           100 * (1 - np.nanmean(v["diag_T_about_halves"][okc] / v["T_g"][okc]))))
        return out

    # ---- header, pipeline, appendix
    def header(self):
        now = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
        commit = run_text(["git", "-C", REPO, "rev-parse", "HEAD"]) or "unknown"
        dirty = run_text(["git", "-C", REPO, "status", "--porcelain", "--untracked-files=no"])
        ndirty = len([ln for ln in (dirty or "").splitlines() if ln.strip()])
        model = ""
        for ln in (run_text(["lscpu"]) or "").splitlines():
            if ln.startswith("Model name"):
                model = ln.split(":", 1)[1].strip()
        nproc = run_text(["nproc"]) or "?"
        gj = self.args.granjet or ""
        ver = (run_text([gj, "info"]).splitlines() or [""])[0] if gj and os.path.exists(gj) else ""
        self.w("# Validation: granjet against Sano & Hayakawa",
               "",
               "Generated by `scripts/validate.sh%s` (then `scripts/validation_report.py`); do not edit by hand." %
               (" --quick" if self.args.quick else ""), "",
               "- date: %s" % now,
               "- commit: `%s`%s" % (commit, " (working tree: %d tracked file(s) modified)" % ndirty if ndirty else ""),
               "- machine: %s, %s logical CPUs (nproc)" % (model or "unknown CPU", nproc),
               "- granjet: `%s`%s" % (gj or "granjet", " (%s)" % ver if ver else ""),
               "- data: `%s`" % self.dir)
        if getattr(self.args, "provenance", ""):
            self.w("- runs: %s" % self.args.provenance)
        if self.args.quick:
            self.w("", "**Quick mode**: tiny jets (a CI check of the pipeline). The numbers below test the code "
                   "path only and say nothing about the physics; items without data read 'not run'.")
        self.w("", "Definitions are SPEC.md's (reduced units d = m = u0 = 1). Errors: SD/sqrt(n) over the seeds "
               "of a case (SPEC §9).")

    def pipeline(self):
        st = os.path.join(self.dir, "status.tsv")
        if not os.path.exists(st):
            return
        with open(st) as fh:
            rows = [ln.split("\t") for ln in fh.read().splitlines()[1:] if ln.strip()]
        self.w("", "## Pipeline", "", "| step | exit | seconds |", "|---|---|---|")
        for r in rows:
            if len(r) >= 3 and r[0] != "report":
                self.w("| %s | %s | %s |" % (r[0], r[1], r[2]))
        for c, name in ((self.rheo, "rheology"), (self.patt, "patterns")):
            if c is not None and c.failed:
                self.w("", "%s: failed runs listed in combined.h5: %s" % (name, ", ".join(c.failed)))

    def appendix(self):
        logs = os.path.join(self.dir, "logs")
        files = sorted(f for f in os.listdir(logs) if f.endswith(".analyse.txt")) if os.path.isdir(logs) else []
        if not files:
            return
        self.w("", "## Appendix: `granjet analyse` fits", "")
        for f in files:
            with open(os.path.join(logs, f)) as fh:
                text = fh.read()
            keep = [ln for ln in text.splitlines() if "fit group" in ln or ln.strip().startswith("mu* =")]
            if keep:
                self.w("`%s`:" % f.replace(".analyse.txt", ""), "", "```", *keep, "```", "")

    def write(self):
        try:
            self.header()
        except Exception as exc:
            ERRORS.append("header")
            self.w("# Validation: granjet against Sano & Hayakawa", "", "(header failed: %s)" % exc)
        self.w("", "## Summary", "")
        body_start = len(self.lines)
        self.item("1. Cone and sheet patterns (Fig. 1)", self.patterns)
        self.item("2. Radial velocity and granular temperature (Fig. 2)", self.fig2)
        self.item("3. Equation of state", self.eos)
        self.item("4. Effective friction mu*(I) (Fig. 3)", self.mu_I)
        self.item("5. Shear viscosity against kinetic theory (Fig. 4)", self.eta)
        self.item("6. Contact dynamics against LAMMPS", self.lammps)
        self.item("7. The choices the paper leaves open", self.choices)
        self.item("8. What drives the mu*(I) slope", self.investigation)
        self.pipeline()
        self.appendix()
        summ = ["| item | granjet | paper | verdict |", "|---|---|---|---|"]
        summ += ["| %s | %s | %s | %s |" % s for s in self.summary]
        self.lines[body_start:body_start] = summ
        os.makedirs(self.docs, exist_ok=True)
        with open(os.path.join(self.docs, "validation.md"), "w") as fh:
            fh.write("\n".join(self.lines) + "\n")


def case_md(case):
    """m / d of a case (SPEC §1: both 1 in reduced units)."""
    return 1.0


def run_text(cmd):
    try:
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
        return r.stdout.strip() if r.returncode == 0 else ""
    except (OSError, subprocess.SubprocessError):
        return ""


def main(argv=None):
    ap = argparse.ArgumentParser(description="write DOCS/validation.md from validate.sh's output DIR")
    ap.add_argument("dir")
    ap.add_argument("docs")
    ap.add_argument("--granjet", default=os.environ.get("GRANJET", os.path.join(REPO, "build", "granjet")))
    ap.add_argument("--quick", action="store_true", help="label the report as a quick (CI) run")
    ap.add_argument("--provenance", default=os.environ.get("GRANJET_VALIDATION_PROVENANCE", ""),
                    help="a line on which builds made the runs (when they are not the commit named above)")
    args = ap.parse_args(argv)
    if not os.path.isdir(args.dir):
        print("validation_report: no directory %s" % args.dir, file=sys.stderr)
        return 2
    out_dir = os.path.abspath(args.dir)
    docs = os.path.abspath(args.docs)
    os.makedirs(os.path.join(docs, "figures"), exist_ok=True)
    rep = Report(out_dir, docs, args)
    rep.write()
    print("wrote %s" % os.path.join(docs, "validation.md"))
    if ERRORS:
        print("validation_report: items failed: %s" % ", ".join(ERRORS), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
