#!/usr/bin/python3
"""Figures, tables and a MATLAB export of one poi_run results folder.

    poi_report.py RESULTS_DIR [--scenario FILE] [--learning DIR] [--out DIR] [--zoom-ms MS]

RESULTS_DIR is a folder written by scripts/run_experiment.sh (results/<scenario>/)
or by hand with poi_run --csv / --json.  Read from it:

  series.csv        (required) time series of the configured estimator
                    (poi_run --csv); the synthetic machine by default
  series_full.csv   (optional) the same scenario on the full simulated machine
                    (poi_run --machine both --csv)
  metrics.json      (optional) per-die metrics and Monte Carlo statistics
                    (poi_run --compare --seeds N --json)
  machines.json     (optional) the same for both machines (poi_run --machine both --seeds N --json)
  table.txt, machines.txt, ros/table.txt   (optional) poi_run's / the ROS run's printed tables

Written to RESULTS_DIR/report/ (or into DIR itself with --out DIR):

  fig*.png / .svg   the seed's Fig. 7a, 7b, 8 and 9 for this run, estimator
                    diagnostics (innovations, NIS, offset), forces, synthetic
                    vs full machine, ILC learning curves (--learning)
  report.md         tables (per die beside the seed's Table I), settings,
                    versions and the figures (relative links)
  report.html       the same as ONE self-contained page (figures embedded)
  series.mat        every column of series.csv (and of series_full.csv with
                    the prefix full_) as a MATLAB variable; units in the names
  series_units.csv  name, unit, description of every variable in series.mat

--scenario FILE  the scenario YAML (settings, seed_table1, pitch, target); by
                 default the file named in metrics.json / machines.json
--learning DIR   a poi_learn --out folder (learning_trials.csv, theta.csv,
                 learning.mat): learning curves of seed 001's RBF ILC
--zoom-ms MS     length of the Fig. 7a window (default 8 ms, as in the seed)

A missing optional file gives a report of what is there, with a note; a
missing folder or series.csv is an error naming it (exit status 2).  The last
line printed is the path of report.html.
"""
import argparse
import base64
import csv
import html
import json
import os
import platform
import re
import subprocess
import sys

import numpy as np

PROG = "poi_report"
REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# Every series column's unit and description: poi_run's own schema
# (include/poi_motion/experiment/series.hpp, `poi_run --print-series-schema`),
# filled by load_columns() before the report is made.
COLUMNS = {}


def find_poi_run(given=None):
    """poi_run: the one given, beside this script (the install space), the
    repository's install space, or on PATH."""
    import shutil
    for c in ([given] if given else []) + [os.path.join(os.path.dirname(os.path.abspath(__file__)), "poi_run"),
                                           os.path.join(REPO, "install", "poi_motion", "lib", "poi_motion", "poi_run"),
                                           shutil.which("poi_run")]:
        if c and os.path.isfile(c) and os.access(c, os.X_OK):
            return c
    raise SystemExit("%s: poi_run not found (give --poi-run PATH): it owns the series' column schema" % PROG)


def load_columns(poi_run):
    """COLUMNS from `poi_run --print-series-schema`."""
    import json
    import subprocess
    out = subprocess.run([poi_run, "--print-series-schema"], check=True, capture_output=True, text=True,
                         timeout=60).stdout
    COLUMNS.clear()
    for c in json.loads(out):
        COLUMNS[c["name"]] = (c["unit"], c["meaning"])


REQUIRED = ["t_s", "die", "z_true_m", "z_hat_m", "z_encoder_die_m", "vision_m", "vision_capture_s", "r_m"]
SERIES_FILES = (("series.csv", ""), ("series_full.csv", "full_"))
# The seed's basis of the feedforward (eq. 22): theta_1..theta_6 multiply these.
THETA_NAMES = ["jerk r''' [N s^3/m]", "acceleration r'' (mass) [kg]", "velocity r' (damping) [N s/m]",
               "Coulomb sign(r') [N]", "position r [N/m]", "offset 1 [N]"]


class ReportError(Exception):
    """A bad input: the message names the file or the folder."""


def fail(msg):
    raise ReportError(msg)


# ---------------------------------------------------------------------------
# Inputs

class Series:
    """One series.csv: columns as float arrays (NaN for empty cells) plus die ranges."""

    def __init__(self, path, label, key):
        self.path, self.label, self.key = path, label, key
        with open(path, newline="") as f:
            header = next(csv.reader(f), None)
        if not header:
            fail("%s is empty (expected the header of poi_run --csv)" % path)
        self.names = [h.strip() for h in header]
        missing = [c for c in REQUIRED if c not in self.names]
        if missing:
            fail("%s lacks the column(s) %s (is it a poi_run --csv file?)" % (path, ", ".join(missing)))
        data = np.genfromtxt(path, delimiter=",", skip_header=1, dtype=float, invalid_raise=False)
        if data.size == 0:
            fail("%s holds no rows" % path)
        data = np.atleast_2d(data)
        if data.shape[1] != len(self.names):
            fail("%s: %d columns in the header but %d in the rows" % (path, len(self.names), data.shape[1]))
        self.cols = {n: data[:, i] for i, n in enumerate(self.names)}
        self.n = data.shape[0]
        self.t = self.cols["t_s"]
        if not np.all(np.isfinite(self.t)) or (self.n > 1 and np.any(np.diff(self.t) <= 0)):
            fail("%s: t_s is not strictly increasing" % path)
        self.h = float(np.median(np.diff(self.t))) if self.n > 1 else 1.25e-4
        self.die = self.cols["die"].astype(int)
        self.order = []  # dies in the order of their iterations
        self.ranges = {}  # die -> (first index, one past the last)
        for d in self.die:
            if d not in self.ranges:
                self.order.append(int(d))
                idx = np.nonzero(self.die == d)[0]
                self.ranges[int(d)] = (int(idx[0]), int(idx[-1]) + 1)
        self.notes = []

    def has(self, name):
        return name in self.cols and np.any(np.isfinite(self.cols[name]))

    def frames(self, i0=0, i1=None):
        """Indices of rows in [i0, i1) where a frame was released."""
        i1 = self.n if i1 is None else i1
        v = self.cols["vision_m"][i0:i1]
        return i0 + np.nonzero(np.isfinite(v))[0]


def read_json(path, notes, what):
    if not os.path.isfile(path):
        notes.append("%s not found: %s are left out." % (os.path.basename(path), what))
        return None
    try:
        with open(path) as f:
            doc = json.load(f)
    except (OSError, ValueError) as e:
        notes.append("%s could not be read (%s): %s are left out." % (path, e, what))
        return None
    if not isinstance(doc, dict) or not isinstance(doc.get("variants"), list) or not all(
            isinstance(v, dict) for v in doc["variants"]):
        notes.append("%s is not poi_run --json output (no list of variants): %s are left out." % (path, what))
        return None
    return doc


def find_scenario(args, results, metrics, machines, notes):
    """The scenario file: --scenario, else the source named in the JSON, else config/<folder name>.yaml."""
    import yaml  # python3-yaml (in /usr/bin/python3)
    if args.scenario:
        if not os.path.isfile(args.scenario):
            fail("scenario file %s not found (--scenario)" % args.scenario)
        path = args.scenario
    else:
        path = None
        names = [j.get("source") for j in (metrics, machines) if j and j.get("source")]
        for src in names:
            for base in ("", os.getcwd(), REPO, os.path.dirname(os.path.dirname(os.path.abspath(results)))):
                p = os.path.join(base, src) if base else src
                if os.path.isabs(p) and os.path.isfile(p):
                    path = p
                    break
            if path:
                break
        if names and not path:
            notes.append("The scenario file named in the JSON (%s) was not found; pass --scenario FILE for the "
                         "settings and the seed's Table I." % names[0])
        if not path and not names:
            guess = os.path.join(REPO, "config", os.path.basename(os.path.abspath(results).rstrip("/")) + ".yaml")
            if os.path.isfile(guess):
                path = guess
                notes.append("No JSON names the scenario file; %s was taken from the folder's name "
                             "(pass --scenario FILE if the run used another)." % guess)
            else:
                notes.append("No scenario file (no metrics.json / machines.json names one and no --scenario): "
                             "settings and the seed's Table I are left out; pitch and target are taken from the data.")
    if not path:
        return None, None, None
    with open(path) as f:
        text = f.read()
    try:
        doc = yaml.safe_load(text) or {}
    except yaml.YAMLError as e:
        fail("scenario file %s is not valid YAML: %s" % (path, e))
    if not isinstance(doc, dict):
        fail("scenario file %s is not a YAML mapping" % path)
    return os.path.abspath(path), text, doc


def sub(doc, *keys, default=None):
    for k in keys:
        if not isinstance(doc, dict) or k not in doc:
            return default
        doc = doc[k]
    return doc


def read_learning(folder, notes):
    path = os.path.join(folder, "learning_trials.csv")
    if not os.path.isdir(folder):
        fail("learning folder %s does not exist (--learning: a poi_learn --out folder)" % folder)
    if not os.path.isfile(path):
        fail("%s not found (--learning expects a poi_learn --out folder)" % path)
    out = {"trials": read_csv_rows(path), "theta": None, "mat": None, "folder": os.path.abspath(folder)}
    if not out["trials"]:
        fail("%s holds no rows" % path)
    need = ["variant", "task", "trial", "ez_true_2norm_m", "ez_true_peak_m"]
    missing = [c for c in need if c not in out["trials"][0]]
    if missing:
        fail("%s lacks the column(s) %s (is it poi_learn --out output?)" % (path, ", ".join(missing)))
    tp = os.path.join(folder, "theta.csv")
    if os.path.isfile(tp):
        out["theta"] = read_csv_rows(tp)
    else:
        notes.append("%s not found: the learned-parameter figure is left out." % tp)
    mp = os.path.join(folder, "learning.mat")
    if os.path.isfile(mp):
        try:
            import scipy.io
            out["mat"] = scipy.io.loadmat(mp)
        except Exception as e:  # noqa: BLE001 - a broken .mat only loses one figure
            notes.append("%s could not be read (%s): the POI error figure is left out." % (mp, e))
    return out


def fnum(x):
    """A CSV cell as a float (NaN when empty or absent)."""
    try:
        return float(x)
    except (TypeError, ValueError):
        return float("nan")


def read_csv_rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


# ---------------------------------------------------------------------------
# Derived quantities

def at_time(t, y, t0):
    """Value at t0 of the straight line fitted to (t, y): the offsets may drift (exact for constant ones)."""
    if len(t) < 3 or np.ptp(y) == 0:
        return float(np.mean(y))
    slope, icpt = np.polyfit(t - t0, y, 1)
    return float(icpt)


class Geometry:
    """Pitch, target, die size and the true die offsets of a run."""

    def __init__(self, scen, sets, notes):
        s0 = sets[0]
        self.pitch = None
        self.target = None
        self.die_size = 200e-6
        self.offsets = None  # scenario's Delta_i [m]
        self.clean = False  # no slips / drift / vibration / flexible POI: Delta_i is exact
        if scen:
            p = sub(scen, "dies", "pitch_um")
            self.pitch = 220e-6 if p is None else float(p) * 1e-6
            t = sub(scen, "dies", "target_um")
            self.target = 220e-6 if t is None else float(t) * 1e-6
            ds = sub(scen, "camera", "die_size_um")
            if ds is not None:
                self.die_size = float(ds) * 1e-6
            offs = sub(scen, "dies", "offsets_um")
            self.offsets = [x * 1e-6 for x in (offs if offs is not None else [20, 15, 10, 5, 0])]
            self.clean = (not sub(scen, "disturbances", "slips") and not sub(scen, "disturbances", "drift_um_per_s")
                          and not sub(scen, "disturbances", "vibration_amplitude_um")
                          and not sub(scen, "table", "flexible"))
        if self.target is None:
            i0, i1 = s0.ranges[s0.order[0]]
            self.target = float(s0.cols["r_m"][i1 - 1])
            notes.append("Target taken from the reference at the end of die %d's iteration: %.3f um."
                         % (s0.order[0], self.target * 1e6))
        if self.pitch is None:
            jumps = []
            for a, b in zip(s0.order[:-1], s0.order[1:]):
                zl = s0.cols["z_encoder_die_m"][s0.ranges[a][1] - 1]
                zf = s0.cols["z_encoder_die_m"][s0.ranges[b][0]]
                jumps.append((zl - zf) / (b - a))
            # one tick of table motion is in each jump: round to 0.1 um
            self.pitch = round(float(np.median(jumps)) * 1e7) * 1e-7 if jumps else 220e-6
            notes.append("Die pitch inferred from the encoder's view at the die changes: %.3f um." % (self.pitch * 1e6))

    def true_offset(self, s):
        """Per tick true offset of the die under the camera [m], and whether it is exact."""
        raw = s.cols["z_true_m"] - s.cols["z_encoder_die_m"]  # carries the encoder noise
        if self.clean and self.offsets:
            exact = np.array([self.offsets[d - 1] if 0 < d <= len(self.offsets) else np.nan for d in s.die])
            if np.all(np.isfinite(exact)) and np.nanmedian(np.abs(raw - exact)) < 50e-9:
                return exact, True
        # 1 ms moving mean of z - z_e within each die (the encoder noise averaged down)
        out = raw.copy()
        w = max(1, int(round(1e-3 / s.h)))
        for d in s.order:
            i0, i1 = s.ranges[d]
            seg = raw[i0:i1]
            if len(seg) >= w:
                k = np.ones(w) / w
                sm = np.convolve(seg, k, mode="same")
                # edges: fall back to the raw values where the window is incomplete
                sm[: w // 2] = seg[: w // 2]
                sm[len(seg) - (w - 1) // 2:] = seg[len(seg) - (w - 1) // 2:]
                out[i0:i1] = sm
        return out, False

    def die_offsets(self, s):
        """Delta of each die (median of the true offset over its iteration) [m]."""
        off, _ = self.true_offset(s)
        return {d: float(np.median(off[s.ranges[d][0]:s.ranges[d][1]])) for d in s.order}

    def end_errors(self, s):
        """Signed true error of each die to the target at the end of its iteration [m].

        The end of die d's iteration is the first tick of the next die: die d then
        sits at z_true(next) + (next - d) pitch + Delta_d - Delta_next, both Deltas
        taken at that instant (exact from the scenario, else a line through the
        last / first 20 ms of z - z_e, for drifts; ~1 nm from the encoder noise).
        The last die is extrapolated by one tick (quadratic through the last three)."""
        off, exact = self.true_offset(s)
        if not exact:  # fit the raw z - z_e (white encoder noise), not the 1 ms mean
            off = s.cols["z_true_m"] - s.cols["z_encoder_die_m"]
        z = s.cols["z_true_m"]
        out = {}
        for k, d in enumerate(s.order):
            i0, i1 = s.ranges[d]
            if k + 1 < len(s.order):
                n = s.order[k + 1]
                j0 = s.ranges[n][0]
                w = max(1, min(160, (i1 - i0) // 2, (s.ranges[n][1] - j0) // 2))
                dd = at_time(s.t[i1 - w:i1], off[i1 - w:i1], s.t[j0]) - at_time(s.t[j0:j0 + w], off[j0:j0 + w],
                                                                              s.t[j0])
                zend = z[j0] + (n - d) * self.pitch + dd
            elif i1 - i0 >= 3:
                zend = 3 * z[i1 - 1] - 3 * z[i1 - 2] + z[i1 - 3]
            else:
                zend = z[i1 - 1]
            out[d] = float(zend - self.target)
        return out

    def series_metrics(self, s):
        """poi_run's per-die SSE / MAE / ST (src/experiment/metrics.cpp) recomputed from a series, as a variant dict."""
        end = self.end_errors(s)
        deltas = self.die_offsets(s)
        band = 1e-6
        single = []
        for d in s.order:
            i0, i1 = s.ranges[d]
            zt, zh = s.cols["z_true_m"][i0:i1], s.cols["z_hat_m"][i0:i1]
            st = None
            if abs(end[d]) <= band:
                out = np.nonzero(np.abs(zt - self.target) > band)[0]
                st = (float(out[-1] + 1) if len(out) else 0.0) * s.h * MS
            single.append({"die": d, "offset_um": deltas[d] * UM, "sse_um": abs(end[d]) * UM,
                           "mae_um": float(np.mean(np.abs(zt - zh))) * UM, "st_ms": st})
        return {"single": single, "mc": [], "mc_seeds": 0}

    def positions_at(self, s, idx, dies, deltas):
        """Position of every die in `dies` at row idx (table frame) [m]."""
        c = int(s.die[idx])
        zc = s.cols["z_true_m"][idx]
        return {j: zc + (c - j) * self.pitch + deltas.get(j, 0.0) - deltas.get(c, 0.0) for j in dies}


def symlog(ax, linthresh, up=True):
    """Symmetric log y axis, linear within +-linthresh rounded to a power of ten (clean ticks)."""
    lt = max(float(linthresh), 1e-4)
    lt = 10.0 ** (np.ceil(np.log10(lt)) if up else np.floor(np.log10(lt)))
    ax.set_yscale("symlog", linthresh=lt)


def chi2_bounds(dof, p=0.95):
    from scipy.stats import chi2
    return float(chi2.ppf((1 - p) / 2, dof)), float(chi2.ppf(1 - (1 - p) / 2, dof))


def variant_by_machine(doc, machine):
    if not doc:
        return None
    for v in doc.get("variants", []):
        if v.get("machine") == machine:
            return v
    return None


# ---------------------------------------------------------------------------
# Figures

class Figures:
    def __init__(self, outdir):
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        self.plt = plt
        plt.rcParams.update({
            "svg.hashsalt": "poi_motion",  # stable ids: the same run gives the same SVG
            "svg.fonttype": "none",  # text stays text in the SVG (editable, searchable)
            "font.size": 9, "axes.titlesize": 10, "axes.labelsize": 9, "legend.fontsize": 7.5,
            "axes.grid": True, "grid.alpha": 0.3, "lines.linewidth": 1.1,
        })
        self.outdir = outdir
        self.made = []  # (name, title, caption)

    def save(self, fig, name, title, caption):
        fig.savefig(os.path.join(self.outdir, name + ".png"), dpi=130, metadata={"Software": None})
        fig.savefig(os.path.join(self.outdir, name + ".svg"), metadata={"Date": None})
        self.plt.close(fig)
        self.made.append((name, title, caption))


UM, MS = 1e6, 1e3


def plot_frames(ax, s, i0, i1, delay_lines=True, label=True, ms=4):
    """Camera frames in rows [i0, i1): a marker at the capture time and a line to the release."""
    f = s.frames(i0, i1)
    if len(f) == 0:
        return
    cap = s.cols["vision_capture_s"][f]
    rel = s.t[f]
    v = s.cols["vision_m"][f] * UM
    if delay_lines:
        xs = np.column_stack([cap * MS, rel * MS, np.full(len(f), np.nan)]).ravel()
        ys = np.column_stack([v, v, np.full(len(f), np.nan)]).ravel()
        ax.plot(xs, ys, color="C1", linewidth=0.9, alpha=0.9)
        ax.plot(rel * MS, v, linestyle="none", marker="|", color="C1", markersize=ms + 2)
    ax.plot(cap * MS, v, linestyle="none", marker="o", markersize=ms, markerfacecolor="none", color="C1",
            label=("camera frame $z_v$ at capture" + (" — release (delay)" if delay_lines else "")) if label else None)


def plot_positions(ax, s, i0, i1, delay_lines=True, legend=True, ms=4):
    t = s.t[i0:i1] * MS
    ax.plot(t, s.cols["z_true_m"][i0:i1] * UM, color="k", label="true die position $z$")
    ax.plot(t, s.cols["z_encoder_die_m"][i0:i1] * UM, color="C0", linestyle="--", label="encoder's view $z_e$")
    ax.plot(t, s.cols["z_hat_m"][i0:i1] * UM, color="C3", label=r"estimate $\hat z$")
    ax.plot(t, s.cols["r_m"][i0:i1] * UM, color="C2", linestyle=":", linewidth=1.4, label="reference $r$")
    plot_frames(ax, s, i0, i1, delay_lines, ms=ms)
    ax.set_ylabel("die position [µm]")
    if legend:
        ax.legend(loc="lower right")


def fig7(F, sets, geo, zoom_s, whole):
    plt = F.plt
    ncol = len(sets)
    if not whole:
        fig, axes = plt.subplots(2, ncol, figsize=(6.2 * ncol, 5.6), squeeze=False, sharex="col",
                                 gridspec_kw={"height_ratios": [4, 1]})
    else:
        fig, axes = plt.subplots(1, ncol, figsize=(6.2 * ncol, 4.4), squeeze=False)
    for c, s in enumerate(sets):
        d = s.order[0]
        i0, i1 = s.ranges[d]
        if not whole:
            i1 = i0 + int(np.searchsorted(s.t[i0:i1], s.t[i0] + zoom_s - 1e-12))
        ax = axes[0][c]
        plot_positions(ax, s, i0, i1, legend=False)
        ax.legend(loc="lower right" if whole else "upper left")
        if not whole:
            # inset: the first frames, where the delay and the first correction show
            fr = s.frames(i0, i1)
            k1 = fr[min(2, len(fr) - 1)] + 2 if len(fr) else i0 + min(i1 - i0, 24)
            k1 = min(k1, i1)
            ins = ax.inset_axes([0.6, 0.06, 0.38, 0.4])
            plot_positions(ins, s, i0, k1, legend=False)
            ins.set_ylabel("")
            ins.set_title("first %.2f ms" % ((s.t[k1 - 1] - s.t[i0]) * MS), fontsize=7)
            ins.tick_params(labelsize=6)
        else:
            ax.axhline(geo.target * UM, color="0.5", linewidth=0.7)
        ax.set_title("%s — die %d, %s" % (s.label, d, "first %.3g ms" % (zoom_s * MS) if not whole
                                          else "iteration 1 (%.0f ms)" % ((s.t[i1 - 1] - s.t[i0] + s.h) * MS)))
        if whole:
            ax.set_xlabel("time [ms]")
            # inset: the end of the iteration, where the estimate meets the target
            k0 = i0 + int(0.6 * (i1 - i0))
            ins = ax.inset_axes([0.3, 0.45, 0.33, 0.3])
            tt = s.t[k0:i1] * MS
            et, eh = (s.cols["z_true_m"][k0:i1] - geo.target) * UM, (s.cols["z_hat_m"][k0:i1] - geo.target) * UM
            ins.plot(tt, et, color="k")
            ins.plot(tt, eh, color="C3")
            lim = max(1.3 * float(np.nanmax(np.abs(np.concatenate([et, eh])))), 0.005)
            ins.axhspan(-1, 1, color="C2", alpha=0.08)
            ins.set_ylim(-lim, lim)
            ins.set_title("error to target [µm]", fontsize=7)
            ins.tick_params(labelsize=6)
        else:
            axm = axes[1][c]
            if "mode" in s.cols:
                axm.step(s.t[i0:i1] * MS, s.cols["mode"][i0:i1], where="post", color="C4")
            axm.set_yticks([1, 2, 3])
            axm.set_ylim(0.5, 3.5)
            axm.set_ylabel("mode")
            axm.set_xlabel("time [ms]")
    fig.tight_layout()
    if whole:
        F.save(fig, "fig7b_die1_iteration", "Fig. 7b: die 1 over its whole iteration",
               "The first die over iteration 1 (the seed's Fig. 7b): the encoder's view stays off by the die "
               "offset while the estimate follows the camera and the true die reaches the target; inset: the "
               "error of the true die (black) and of the estimate (red) to the target in the last 40 % of the "
               "iteration (green: the ±1 µm settling band).")
    else:
        F.save(fig, "fig7a_die1_start", "Fig. 7a: die 1, first %.3g ms" % (zoom_s * MS),
               "The first milliseconds of die 1 (the seed's Fig. 7a): true die position, encoder's view (table + "
               "nominal die position, blind to the offset), camera frames at their capture time (circle) with a "
               "line to their release time (the processing delay), estimate and reference, in µm; below, the "
               "seed's mode of each tick (1 encoder only, 2 frame in processing, 3 frame arrives). Inset: the first "
               "frames.")


def fig8(F, sets, geo):
    plt = F.plt
    fig, axes = plt.subplots(2 * len(sets), 1, figsize=(13, 3.3 * 2 * len(sets)), squeeze=False,
                             gridspec_kw={"height_ratios": [3, 2] * len(sets)})
    for k, s in enumerate(sets):
        ax, axe = axes[2 * k][0], axes[2 * k + 1][0]
        plot_positions(ax, s, 0, s.n, delay_lines=len(s.frames()) <= 400, legend=False, ms=3)
        ax.legend(loc="upper left", bbox_to_anchor=(1.005, 1.0), fontsize=7)
        ax.axhline(geo.target * UM, color="0.5", linewidth=0.7)
        t = s.t * MS
        e = (s.cols["z_true_m"] - geo.target) * UM
        eh = (s.cols["z_hat_m"] - s.cols["z_true_m"]) * UM
        axe.plot(t, e, color="k", label="true die − target")
        axe.plot(t, eh, color="C3", label=r"estimation error $\hat z - z$")
        axe.axhspan(-1, 1, color="C2", alpha=0.1, label="±1 µm (settling band)")
        symlog(axe, min(3 * float(np.nanmedian(np.abs(eh))), 1.0), up=False)
        axe.set_ylabel("error [µm]")
        axe.legend(loc="upper left", bbox_to_anchor=(1.005, 1.0), fontsize=7)
        for a in (ax, axe):
            for d in s.order:
                i0, _ = s.ranges[d]
                a.axvline(s.t[i0] * MS, color="0.6", linewidth=0.6, linestyle="--")
        ymax = ax.get_ylim()[1]
        if len(s.order) <= 20:
            for d in s.order:
                i0, i1 = s.ranges[d]
                ax.text((s.t[i0] + 0.5 * (s.t[i1 - 1] - s.t[i0])) * MS, ymax, "die %d" % d, ha="center",
                        va="bottom", fontsize=8)
        ax.set_title("%s — all dies" % s.label, pad=14)
        axe.set_xlabel("time [ms]")
    fig.tight_layout()
    F.save(fig, "fig8_all_dies", "Fig. 8: all dies",
           "Every die on one time axis (the seed's Fig. 8; dashed lines: the camera moves to the next die): "
           "true position, encoder's view, camera frames, estimate and reference; below, the true die's error to "
           "the target and the estimation error (symmetric log scale, linear near zero; green: the ±1 µm settling "
           "band).")


def fig9(F, sets, geo, seed_t1, mc_main, mc_full):
    plt = F.plt
    s0 = sets[0]
    fig, (axp, axb) = plt.subplots(1, 2, figsize=(13, 5.4), gridspec_kw={"width_ratios": [1.15, 1]})
    # (a) the seed's Fig. 9: every die along x at the start and at the end of each iteration
    deltas = geo.die_offsets(s0)
    dies = s0.order[:10]
    rows = [(0, "start")]
    for k, d in enumerate(s0.order[:10]):
        if k + 1 < len(s0.order):
            rows.append((s0.ranges[s0.order[k + 1]][0], "after iteration %d" % (k + 1)))
        else:
            rows.append((s0.n - 1, "after iteration %d" % (k + 1)))
    w = geo.die_size * UM
    from matplotlib.patches import Rectangle
    for r, (idx, name) in enumerate(rows):
        pos = geo.positions_at(s0, idx, dies, deltas)
        y = len(rows) - 1 - r
        for j in dies:
            x = pos[j] * UM
            axp.add_patch(Rectangle((x - w / 2, y - 0.32), w, 0.64, facecolor="C0" if j != (
                s0.order[r] if r < len(s0.order) else -1) else "C1", alpha=0.35, edgecolor="k", linewidth=0.6))
            axp.text(x, y, "%d" % j, ha="center", va="center", fontsize=8)
    axp.axvline(geo.target * UM, color="C3", linewidth=1.0, label="target %.0f µm" % (geo.target * UM))
    axp.set_yticks(range(len(rows)))
    axp.set_yticklabels([n for _, n in rows][::-1])
    allx = [p * UM for idx, _ in rows for p in geo.positions_at(s0, idx, dies, deltas).values()]
    axp.set_xlim(min(allx) - w, max(max(allx), geo.target * UM) + w)
    axp.set_ylim(-0.7, len(rows) - 0.3)
    axp.set_xlabel("die position along x [µm] (orange: the die the camera looks at next)")
    axp.grid(False)
    axp.legend(loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=1)
    axp.set_title("%s — die positions (cf. seed Fig. 9)%s" % (
        s0.label, "" if len(s0.order) <= 10 else "\nthe first 10 of %d dies and iterations" % len(s0.order)))
    # (b) error to the target at the end of each iteration, beside Table I's SSE
    groups = []
    for s in sets:
        ee = geo.end_errors(s)
        groups.append(("|e(t_end)| %s" % s.key, [abs(ee.get(d, np.nan)) * UM for d in s0.order], None))
    if mc_main:
        groups.append(("MC mean %s (%d seeds), whisker to p95" % (mc_main[0], mc_main[1]),
                       [mc_stat(mc_main[2], d, "sse_um", "mean") for d in s0.order],
                       [mc_stat(mc_main[2], d, "sse_um", "p95") for d in s0.order]))
    if mc_full:
        groups.append(("MC mean %s (%d seeds), whisker to p95" % (mc_full[0], mc_full[1]),
                       [mc_stat(mc_full[2], d, "sse_um", "mean") for d in s0.order],
                       [mc_stat(mc_full[2], d, "sse_um", "p95") for d in s0.order]))
    if seed_t1 and seed_t1.get("sse_um"):
        t1 = seed_t1["sse_um"]
        groups.append(("seed's Table I SSE", [t1[d - 1] if d - 1 < len(t1) else np.nan for d in s0.order], None))
    x = np.arange(len(s0.order))
    bw = 0.8 / len(groups)
    colours = ["C0", "C1", "C2", "C4", "0.45"]
    for g, (name, vals, whisk) in enumerate(groups):
        col = "0.45" if name.startswith("seed") else colours[g % 4]
        vals = np.array(vals, dtype=float)
        xs = x - 0.4 + bw * (g + 0.5)
        axb.bar(xs, np.maximum(vals, 1e-4), bw, color=col, alpha=0.85, label=name)
        if whisk is not None:
            hi = np.array(whisk, dtype=float)
            axb.vlines(xs, vals, hi, color="k", linewidth=0.8)
    axb.set_yscale("log")
    step = max(1, int(np.ceil(len(s0.order) / 20)))
    axb.set_xticks(x[::step])
    axb.set_xticklabels([("die %d" if len(s0.order) <= 8 else "%d") % d for d in s0.order][::step])
    if len(s0.order) > 8:
        axb.set_xlabel("die")
    axb.set_ylabel("|true die − target| at the end of the iteration [µm]")
    axb.axhline(1.0, color="C3", linewidth=0.7, linestyle="--")
    axb.legend(loc="upper center", bbox_to_anchor=(0.5, -0.08), ncol=2, fontsize=7)
    pos = [v for _, vals, _ in groups for v in vals if np.isfinite(v) and v > 0]
    if pos:
        axb.set_ylim(min(pos) / 3, max(max(pos), 1.0) * 3)
    axb.set_title("SSE per die beside the seed's Table I")
    ee0 = geo.end_errors(s0)
    for k, d in enumerate(s0.order if len(s0.order) <= 12 else []):
        axb.annotate("%+.3f" % (ee0[d] * UM), (x[k] - 0.4 + bw * 0.5, max(abs(ee0[d]) * UM, 1e-4)),
                     textcoords="offset points", xytext=(0, 3), ha="center", fontsize=6.5, rotation=90)
    fig.tight_layout()
    F.save(fig, "fig9_end_of_iteration", "Fig. 9: die positions and the error at the end of each iteration",
           "Left (the seed's Fig. 9): every die along x at the start and after each iteration, from the true "
           "positions of this run; the die that the camera looks at next is orange. Right: the true die's "
           "distance to the target at the end of its iteration (the SSE) for this run (signed values in µm "
           "above the first bars, up to 12 dies), the Monte Carlo mean with a whisker to the 95th "
           "percentile, and the seed's Table I SSE (log scale; dashed: 1 µm).")


def mc_stat(variant, die, metric, stat):
    for m in variant.get("mc", []):
        if m.get("die") == die:
            v = m.get(metric, {}).get(stat)
            return np.nan if v is None else float(v)
    return np.nan


def fig_innovations(F, sets, gate_p):
    plt = F.plt
    usable = [s for s in sets if s.has("innovation_m")]
    if not usable:
        return False
    lo1, hi1 = chi2_bounds(1)
    W = 10
    loW, hiW = chi2_bounds(W)
    fig, axes = plt.subplots(2, len(usable), figsize=(6.4 * len(usable), 7.0), squeeze=False, sharex="col")
    g = None
    if gate_p:
        from scipy.stats import chi2
        g = float(chi2.ppf(gate_p, 1))
    for c, s in enumerate(usable):
        f = np.nonzero(np.isfinite(s.cols["innovation_m"]))[0]
        t = s.t[f] * MS
        nu = s.cols["innovation_m"][f] * UM
        sg = s.cols["innovation_sigma_m"][f] * UM
        nis = s.cols["nis"][f]
        gated = nis > g if g is not None else np.zeros(len(f), bool)
        ok = ~gated
        ax = axes[0][c]
        ax.fill_between(t, -2 * sg, 2 * sg, step="mid", color="C0", alpha=0.18, label="±2σ predicted")
        ax.plot(t[ok], nu[ok], linestyle="none", marker=".", markersize=3, color="C3", label="innovation ν")
        if np.any(gated):
            ax.plot(t[gated], nu[gated], linestyle="none", marker="x", markersize=4, color="k",
                    label="gated (rejected)")
        if np.nanmax(np.abs(nu)) > 20 * np.nanmedian(sg):
            symlog(ax, 2 * float(np.nanmedian(sg)))
        ax.set_ylabel("innovation [µm]")
        outside = float(np.mean(np.abs(nu[ok]) > 2 * sg[ok])) if np.any(ok) else 0
        ax.set_title("%s\n%d frames, %d gated; %.1f %% of the fused outside ±2σ (5 %% expected)"
                     % (s.label, len(f), int(np.sum(gated)), 100 * outside))
        ax.legend(loc="upper right")
        axn = axes[1][c]
        axn.plot(t[ok], np.maximum(nis[ok], 1e-8), linestyle="none", marker=".", markersize=3, color="C3",
                 label="NIS")
        if np.any(gated):
            axn.plot(t[gated], nis[gated], linestyle="none", marker="x", markersize=4, color="k", label="gated")
        axn.axhline(lo1, color="C0", linestyle="--", linewidth=0.8,
                    label="χ²(1) 95 %% bounds [%.4f, %.2f]" % (lo1, hi1))
        axn.axhline(hi1, color="C0", linestyle="--", linewidth=0.8)
        if g is not None:
            axn.axhline(g, color="k", linestyle=":", linewidth=0.8, label="gate χ²(1, %g) = %.1f" % (gate_p, g))
        fused = nis[ok]
        if len(fused) >= W:
            run = np.convolve(fused, np.ones(W) / W, mode="valid")
            axn.plot(t[ok][W - 1:], run, color="C2", linewidth=1.0, label="mean of %d fused frames" % W)
            axn.axhspan(loW / W, hiW / W, color="C2", alpha=0.1,
                        label="its 95 %% band [%.2f, %.2f]" % (loW / W, hiW / W))
        axn.set_yscale("log")
        n = len(fused)
        lo, hi = chi2_bounds(n) if n else (0, 0)
        axn.set_title("mean NIS %.3f over %d fused frames\n(95 %% band of a consistent filter: [%.3f, %.3f])"
                      % (float(np.mean(fused)) if n else np.nan, n, lo / max(n, 1), hi / max(n, 1)))
        axn.set_ylabel("NIS")
        axn.set_xlabel("time [ms]")
        axn.legend(loc="lower right", ncol=2, framealpha=0.7)
        for a in (ax, axn):
            for d in s.order[1:]:
                a.axvline(s.t[s.ranges[d][0]] * MS, color="0.6", linewidth=0.6, linestyle="--")
    fig.tight_layout()
    F.save(fig, "estimator_innovations", "Estimator: innovations and NIS",
           "Every frame the filter processed: its innovation with the predicted ±2σ band (a consistent filter "
           "leaves 5 % outside), and its normalised innovation squared against the χ²(1) 95 % bounds, the "
           "gate (crosses: frames above it, rejected) and a running mean of 10 fused frames with its own 95 % "
           "band; the title gives the mean NIS of all fused frames and its 95 % band.")
    return True


def fig_offset(F, sets, geo):
    plt = F.plt
    usable = [s for s in sets if s.has("offset_hat_m")]
    if not usable:
        return False
    fig, axes = plt.subplots(2, len(usable), figsize=(6.2 * len(usable), 6.0), squeeze=False, sharex="col")
    for c, s in enumerate(usable):
        t = s.t * MS
        oh = s.cols["offset_hat_m"] * UM
        sg = s.cols["offset_sigma_m"] * UM if "offset_sigma_m" in s.cols else np.zeros_like(oh)
        tru, exact = geo.true_offset(s)
        tru = tru * UM
        ax = axes[0][c]
        ax.fill_between(t, oh - 2 * sg, oh + 2 * sg, color="C3", alpha=0.2, label="±2σ predicted")
        ax.plot(t, oh, color="C3", label="offset estimate")
        ax.plot(t, tru, color="k", linewidth=0.9,
                label="true offset Δ (scenario)" if exact else "true offset z − z_e (1 ms mean)")
        lo = min(float(np.nanmin(tru)), float(np.nanmin(oh)))
        hi = max(float(np.nanmax(tru)), float(np.nanmax(oh)))
        pad = 0.15 * (hi - lo) + 4 * float(np.nanmedian(sg))
        ax.set_ylim(lo - pad, hi + pad)
        ax.set_ylabel("die offset [µm]")
        ax.set_title("%s — offset estimate" % s.label)
        ax.legend(loc="upper right")
        axe = axes[1][c]
        err = oh - tru
        axe.fill_between(t, -2 * sg, 2 * sg, color="C3", alpha=0.2, label="±2σ predicted")
        axe.plot(t, err, color="C3", linewidth=0.9, label="estimate − true")
        med = float(np.nanmedian(2 * sg)) if np.any(sg > 0) else 1.0
        if np.nanmax(np.abs(err)) > 10 * med:
            symlog(axe, med)
        inside = float(np.mean(np.abs(err) <= 2 * sg))
        axe.set_title("error inside ±2σ in %.1f %% of the ticks (95 %% expected)" % (100 * inside))
        axe.set_ylabel("offset error [µm]")
        axe.set_xlabel("time [ms]")
        axe.legend(loc="upper right")
        for a in (ax, axe):
            for d in s.order[1:]:
                a.axvline(s.t[s.ranges[d][0]] * MS, color="0.6", linewidth=0.6, linestyle="--")
    fig.tight_layout()
    F.save(fig, "estimator_offset", "Estimator: the die offset",
           "The estimated die offset with its predicted ±2σ band against the true offset (the scenario's Δ_i "
           "when the run has no slip, drift or vibration; else z − z_e averaged over 1 ms), and the error of "
           "the estimate with its band. The band is re-opened when the camera moves to the next die.")
    return True


def fig_camera(F, results, notes):
    """The faithful camera (poi_camera_study --sources-csv / --csv): the vision
    error source by source over one run with its spectrum, and the modelled
    filter's estimate with its band through one die."""
    src = os.path.join(results, "camera_sources.csv")
    ser = os.path.join(results, "series_faithful.csv")
    if not os.path.exists(src):
        notes.append("camera_sources.csv not found (poi_camera_study --sources-csv): no faithful-camera figures.")
        return False
    plt = F.plt
    d = np.genfromtxt(src, delimiter=",", names=True)
    names = [("vibration_m", "bridge vibration"), ("edge_m", "edges (per die + per frame)"),
             ("drift_m", "thermal drift"), ("calibration_m", "calibration residual"),
             ("exposure_m", "exposure and trigger jitter"), ("total_m", "total")]
    t = d["t_s"]
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 1e-3
    fig, axes = plt.subplots(len(names), 2, figsize=(12.0, 1.7 * len(names)), squeeze=False,
                             gridspec_kw={"width_ratios": [2.2, 1.0]})
    for r, (col, label) in enumerate(names):
        y = d[col] * UM
        ax = axes[r][0]
        ax.plot(t * MS, y, color="C%d" % r, linewidth=0.8)
        ax.set_ylabel("µm")
        ax.set_title("%s: σ %.2f µm over the run" % (label, float(np.std(y))), loc="left")
        for k in range(1, int(np.max(d["die"])) if len(d) else 0):
            i = np.argmax(d["die"] > k)
            ax.axvline(t[i] * MS, color="0.6", linewidth=0.6, linestyle="--")
        axs = axes[r][1]
        yy = (y - np.mean(y)) * np.hanning(len(y))
        spec = np.abs(np.fft.rfft(yy)) ** 2 * 2.0 * dt / max(1.0, np.sum(np.hanning(len(y)) ** 2))
        f = np.fft.rfftfreq(len(y), dt)
        axs.semilogy(f[1:], spec[1:] + 1e-30, color="C%d" % r, linewidth=0.8)
        axs.set_ylabel("µm²/Hz")
        if len(f) > 2:
            pk = 1 + int(np.argmax(spec[1:]))
            axs.set_title("peak %.0f Hz" % f[pk], loc="left")
    axes[-1][0].set_xlabel("time [ms]")
    axes[-1][1].set_xlabel("frequency [Hz]")
    fig.tight_layout()
    F.save(fig, "camera_sources", "Faithful camera: the vision error by source",
           "The error of every frame of one run (Scenario file, faithful camera_errors, the modelled filter's run, "
           "seed 1), source by source, and each one's periodogram (Hann window, one-sided). The bridge's mode rings "
           "at 120 Hz after every move; edges and drift are constant over a die, which no filter can average away.")
    if not os.path.exists(ser):
        return True
    s = np.genfromtxt(ser, delimiter=",", names=True)
    die = 3 if np.max(s["die"]) >= 3 else int(np.max(s["die"]))
    m = s["die"] == die
    tt = s["t_s"][m] * MS
    zt, zh = s["z_true_m"][m] * UM, s["z_hat_m"][m] * UM
    sg = s["offset_sigma_m"][m] * UM
    fig, (a0, a1) = plt.subplots(2, 1, figsize=(10.0, 6.0), sharex=True)
    a0.plot(tt, zt, color="k", linewidth=0.9, label="true die position")
    a0.fill_between(tt, zh - 2 * sg, zh + 2 * sg, color="C3", alpha=0.2, label="±2σ (offset) predicted")
    a0.plot(tt, zh, color="C3", label="estimate (modelled filter)")
    v = s["vision_m"][m] * UM
    cap = s["vision_capture_s"][m] * MS
    ok = np.isfinite(v)
    a0.plot(cap[ok], v[ok], ".", color="C0", ms=3, label="frames (at capture)")
    a0.set_ylabel("position [µm]")
    a0.set_title("die %d through the faithful camera" % die, loc="left")
    a0.legend(loc="lower right")
    err = zh - zt
    a1.fill_between(tt, -2 * sg, 2 * sg, color="C3", alpha=0.2, label="±2σ predicted")
    a1.plot(tt, err, color="C3", linewidth=0.9, label="estimate − true")
    a1.set_ylim(-max(8.0, 4 * float(np.nanmedian(sg))), max(8.0, 4 * float(np.nanmedian(sg))))
    a1.set_ylabel("error [µm]")
    a1.set_xlabel("time [ms]")
    a1.legend(loc="upper right")
    fig.tight_layout()
    F.save(fig, "camera_estimate", "Faithful camera: the estimate through one die",
           "The modelled filter (exposure term, bridge mode, drift walk, jitter, field walk) on the faithful "
           "camera: the estimate with its predicted band, the frames, and the error. What is left at the end is "
           "the die's constant error (edges, drift), which the band cannot know.")
    return True


def fig_force(F, sets):
    plt = F.plt
    if not all("u_n" in s.cols and "ff_n" in s.cols for s in sets):
        return False
    fig, axes = plt.subplots(2, len(sets), figsize=(6.2 * len(sets), 5.4), squeeze=False, sharex="col")
    for c, s in enumerate(sets):
        t = s.t * MS
        u, ff = s.cols["u_n"], s.cols["ff_n"]
        ax = axes[0][c]
        ax.plot(t, u, color="k", label="force command u")
        ax.plot(t, ff, color="C1", label="ILC feedforward")
        ax.set_ylabel("force [N]")
        ax.set_title("%s — forces" % s.label)
        ax.legend(loc="upper right")
        axf = axes[1][c]
        axf.plot(t, u - ff, color="C0", label="feedback share u − ff")
        rms = ["die %d: %.2f N" % (d, float(np.sqrt(np.mean((u - ff)[s.ranges[d][0]:s.ranges[d][1]] ** 2))))
               for d in s.order[:6]]
        axf.set_title("feedback RMS per iteration: " + ", ".join(rms), fontsize=8)
        axf.set_ylabel("feedback [N]")
        axf.set_xlabel("time [ms]")
        for a in (ax, axf):
            for d in s.order[1:]:
                a.axvline(s.t[s.ranges[d][0]] * MS, color="0.6", linewidth=0.6, linestyle="--")
    fig.tight_layout()
    F.save(fig, "control_force", "Control: force, feedforward and feedback",
           "The force command, the basis-function ILC's feedforward and the feedback's share (command minus "
           "feedforward) over all dies; the title gives the feedback's RMS per iteration, i.e. what the learned "
           "feedforward leaves to the feedback (plus its response to the estimate's noise).")
    return True


def fig_machines(F, sets, geo):
    if len(sets) < 2:
        return False
    plt = F.plt
    fig, (ax, axe) = plt.subplots(2, 1, figsize=(11, 6.2), sharex=True)
    for s, col in zip(sets, ("C0", "C3")):
        t = s.t * MS
        ax.plot(t, (s.cols["z_true_m"] - geo.target) * UM, color=col, label=s.label)
        axe.plot(t, (s.cols["z_hat_m"] - s.cols["z_true_m"]) * UM, color=col, label=s.label, linewidth=0.9)
    for a, name in ((ax, "true die − target [µm]"), (axe, r"estimation error $\hat z - z$ [µm]")):
        a.axhspan(-1, 1, color="C2", alpha=0.1)
        a.set_yscale("symlog", linthresh=0.1)
        a.set_ylabel(name)
        a.legend(loc="upper right")
        for d in sets[0].order[1:]:
            a.axvline(sets[0].t[sets[0].ranges[d][0]] * MS, color="0.6", linewidth=0.6, linestyle="--")
    ax.set_title("The same scenario on the synthetic and on the full simulated machine")
    axe.set_xlabel("time [ms]")
    fig.tight_layout()
    F.save(fig, "machines_compare", "Synthetic vs full machine",
           "The true die's error to the target and the estimation error on the synthetic machine (exact model, "
           "Gaussian frames of σ_vision) and on the full machine (ODE table, rendered frames, sub-pixel "
           "localiser); symmetric log scale, linear within ±0.1 µm; green: ±1 µm.")
    return True


def fig_learning(F, learn):
    plt = F.plt
    rows = learn["trials"]
    variants = []
    for r in rows:
        key = (r["variant"], r["task"])
        if key not in variants:
            variants.append(key)
    metrics = [("ez_true_2norm_m", r"true POI error $\|e^z\|_2$"), ("ez_true_peak_m", r"true POI peak $\max|e^z|$"),
               ("ey_2norm_m", r"encoder error $\|e^y\|_2$"),
               ("estimate_error_2norm_m", r"estimate error $\|\hat z - z\|_2$")]
    fig, axes = plt.subplots(2, 2, figsize=(11, 7.4))
    markers = "osD^v<>ph*"
    for k, (col, title) in enumerate(metrics):
        ax = axes[k // 2][k % 2]
        for m, (v, task) in enumerate(variants):
            sel = [r for r in rows if r["variant"] == v and r["task"] == task]
            tr = [int(r["trial"]) for r in sel]
            val = [fnum(r.get(col)) * UM for r in sel]
            ls = "-" if task == "default" else "--"
            ax.plot(tr, val, linestyle=ls if len(tr) > 1 else "none", marker=markers[m % len(markers)],
                    markersize=4, label="%s (%s task)" % (v, task))
        ax.set_yscale("log")
        ax.set_title(title)
        ax.set_ylabel("[µm]")
        ax.set_xlabel("trial j")
        if k == 0:
            ax.legend(fontsize=7, ncol=2)
    fig.suptitle("Seed 001 learning on the flexible machine (%s)" % learn["folder"], fontsize=9)
    fig.tight_layout()
    F.save(fig, "learning_curves", "ILC learning curves (poi_learn)",
           "Per trial j of poi_learn: the true point-of-interest error (2-norm and peak), the encoder error and "
           "the fused estimate's own error for each variant: RBF ILC minimising the encoder, the fused estimate "
           "or the true error, the polynomial and norm-optimal baselines, and the second task (dashed: carried "
           "θ and relearning). Log scale.")
    if learn.get("theta"):
        th = learn["theta"]
        cols = [c for c in th[0].keys() if c not in ("variant", "task", "trial")]
        n = len(cols)
        nc = 3
        nr = (n + nc - 1) // nc
        fig, axes = plt.subplots(nr, nc, figsize=(11, 2.6 * nr), squeeze=False)
        tv = []
        for r in th:
            key = (r["variant"], r["task"])
            if key not in tv:
                tv.append(key)
        for k, c in enumerate(cols):
            ax = axes[k // nc][k % nc]
            for m, (v, task) in enumerate(tv):
                sel = [r for r in th if r["variant"] == v and r["task"] == task]
                ax.plot([int(r["trial"]) for r in sel], [fnum(r.get(c)) for r in sel], marker=markers[m % len(markers)],
                        markersize=3, linestyle="-" if task == "default" else "--", label="%s (%s)" % (v, task))
            ax.set_title(c, fontsize=9)
            ax.set_xlabel("trial j")
        for k in range(n, nr * nc):
            axes[k // nc][k % nc].axis("off")
        axes[0][0].legend(fontsize=6.5)
        fig.tight_layout()
        F.save(fig, "learning_theta", "ILC: learned parameters per trial (poi_learn theta.csv)",
               "The feedforward parameters after each trial: the rigid-body K_v, K_a and the rational basis's "
               "θ_1…θ_n of seed 001 (Algorithm 1), per variant.")
    mat = learn.get("mat")
    if mat is not None and "t_s" in mat:
        t = np.ravel(mat["t_s"]) * MS
        names = [v for v, task in variants if task == "default" and (v + "_ez_true_m") in mat]
        if names:
            fig, axes = plt.subplots(len(names), 1, figsize=(11, 1.9 * len(names) + 0.6), sharex=True, squeeze=False)
            for k, v in enumerate(names):
                ez = np.asarray(mat[v + "_ez_true_m"]) * UM
                ax = axes[k][0]
                ax.plot(t, ez[:, 0], color="0.5", linewidth=0.8, label="trial 0")
                ax.plot(t, ez[:, -1], color="C3", linewidth=0.9, label="trial %d" % (ez.shape[1] - 1))
                ax.set_ylabel("e^z [µm]")
                ax.set_title(v, fontsize=9, loc="left")
                ax.legend(loc="upper right")
            axes[-1][0].set_xlabel("time [ms]")
            fig.tight_layout()
            F.save(fig, "learning_poi_error", "ILC: the true POI error, first and last trial (learning.mat)",
                   "The true point-of-interest error r − z over the default task in the first and in the last "
                   "trial of each variant.")


def fig_ilc_theta(F, metrics):
    """The first seed's basis ILC theta per iteration, when metrics.json carries it."""
    found = []
    for v in (metrics or {}).get("variants", []):
        th = v.get("ilc_theta") or v.get("theta")
        if isinstance(th, list) and th and isinstance(th[0], list):
            found.append((v.get("label", "?"), np.array(th, dtype=float), v.get("ilc_theta_names")))
    if not found:
        return False
    plt = F.plt
    n = found[0][1].shape[1]
    names = found[0][2] or THETA_NAMES[:n] + ["theta_%d" % (i + 1) for i in range(len(THETA_NAMES), n)]
    nc = 3
    nr = (n + nc - 1) // nc
    fig, axes = plt.subplots(nr, nc, figsize=(11, 2.6 * nr), squeeze=False)
    for k in range(n):
        ax = axes[k // nc][k % nc]
        for label, th, _ in found:
            ax.plot(np.arange(1, th.shape[0] + 1), th[:, k], marker="o", markersize=3, label=label)
        ax.set_title(names[k], fontsize=9)
        ax.set_xlabel("iteration (die)")
    for k in range(n, nr * nc):
        axes[k // nc][k % nc].axis("off")
    axes[0][0].legend(fontsize=6.5)
    fig.tight_layout()
    F.save(fig, "ilc_theta", "Basis-function ILC: θ per iteration (metrics.json)",
           "The feedforward parameters of the first seed's basis ILC (eq. 22–28) used in each iteration.")
    return True


# ---------------------------------------------------------------------------
# Export

def unit_of(name):
    if name in COLUMNS:
        return COLUMNS[name][0]
    for suffix, unit in (("_m_per_s2", "m/s^2"), ("_m_per_s", "m/s"), ("_s", "s"), ("_m", "m"), ("_n", "N")):
        if name.endswith(suffix):
            return unit
    return "-"


def export_mat(outdir, sets):
    import scipy.io
    mdict, rows = {}, []
    for s in sets:
        prefix = "full_" if s.key == "full" else ""
        for n in s.names:
            var = re.sub(r"[^A-Za-z0-9_]", "_", prefix + n)
            mdict[var] = s.cols[n].reshape(-1, 1)
            desc = COLUMNS.get(n, ("", "column %s of %s" % (n, os.path.basename(s.path))))[1]
            rows.append((var, unit_of(n), desc, "%s (%s)" % (os.path.basename(s.path), s.label)))
    mat = os.path.join(outdir, "series.mat")
    scipy.io.savemat(mat, mdict, do_compression=True, oned_as="column")
    # The 116-byte text header carries a creation date: a fixed one keeps the file the same for the same run.
    text = "MATLAB 5.0 MAT-file, written by poi_report.py from " + " + ".join(
        os.path.basename(s.path) for s in sets)
    with open(mat, "r+b") as f:
        f.write(text.encode("ascii", "replace")[:116].ljust(116, b" "))
    with open(os.path.join(outdir, "series_units.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["name", "unit", "description", "source"])
        w.writerows(rows)
    return [r[0] for r in rows]


# ---------------------------------------------------------------------------
# Versions

def run_cmd(cmd, cwd=None):
    try:
        r = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=20)
        return r.stdout.strip() if r.returncode == 0 else None
    except (OSError, subprocess.SubprocessError):
        return None


def versions(results):
    out = []
    for d in (REPO, os.path.abspath(results)):
        top = run_cmd(["git", "-C", d, "rev-parse", "--show-toplevel"])
        if top:
            out.append(("git repository", top))
            out.append(("git describe", run_cmd(["git", "-C", top, "describe", "--always", "--dirty", "--tags"])
                        or "?"))
            out.append(("git commit", run_cmd(["git", "-C", top, "rev-parse", "HEAD"]) or "?"))
            out.append(("commit date", run_cmd(["git", "-C", top, "log", "-1", "--format=%cI"]) or "?"))
            break
    else:
        out.append(("git", "not a git checkout (no version of the sources recorded)"))
    import matplotlib
    import scipy
    out.append(("python", "%s (%s)" % (platform.python_version(), sys.executable)))
    out.append(("numpy / scipy / matplotlib", "%s / %s / %s" % (np.__version__, scipy.__version__,
                                                             matplotlib.__version__)))
    for pkg in ("ros-base-dev", "libopencv-dev", "libode-dev", "libeigen3-dev"):
        v = run_cmd(["dpkg-query", "-W", "-f=${Version}", pkg])
        out.append((pkg + " (dpkg)", v if v else "not installed / no dpkg"))
    out.append(("system", "%s %s, %s" % (platform.system(), platform.release(), platform.machine())))
    import datetime
    out.append(("report generated", datetime.datetime.now().astimezone().isoformat(timespec="seconds")))
    return out


# ---------------------------------------------------------------------------
# The document: a list of blocks rendered to Markdown and to HTML

def num(v, prec=3, never="never"):
    if v is None:
        return never
    try:
        v = float(v)
    except (TypeError, ValueError):
        return str(v)
    if not np.isfinite(v):
        return "–"
    return "%.*f" % (prec, v)


def seed_num(v, prec):
    """A Table I value as the seed prints it (3 decimals for um, 2 for ms, more where it has more)."""
    if v is None:
        return "–"
    v = float(v)
    return ("%.*f" % (prec, v)) if round(v, prec) == v else ("%g" % v)


NUMERIC = re.compile(r"^([+-]?[0-9.]+(e[+-]?[0-9]+)?|never|–|[0-9 /]+)$")


class Doc:
    def __init__(self):
        self.blocks = []

    def h(self, level, text, anchor=None):
        self.blocks.append(("h", level, text, anchor or re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-")))

    def p(self, text):
        self.blocks.append(("p", text))

    def ul(self, items, cls=None):
        self.blocks.append(("ul", list(items), cls))

    def table(self, header, rows, caption=None, seed_cols=()):
        self.blocks.append(("table", header, rows, caption, set(seed_cols)))

    def code(self, text, summary=None):
        self.blocks.append(("code", text, summary))

    def fig(self, name, title, caption):
        self.blocks.append(("fig", name, title, caption))

    # -- Markdown
    def markdown(self):
        out = []
        for b in self.blocks:
            if b[0] == "h":
                out.append("%s %s\n" % ("#" * b[1], b[2]))
            elif b[0] == "p":
                out.append(b[1] + "\n")
            elif b[0] == "ul":
                out.append("\n".join("- " + i for i in b[1]) + "\n")
            elif b[0] == "table":
                _, header, rows, caption, _ = b
                if caption:
                    out.append("*%s*\n" % caption)
                esc = lambda c: str(c).replace("|", "\\|")  # noqa: E731
                right = [k > 0 and all(NUMERIC.match(str(r[k])) for r in rows if k < len(r))
                         for k in range(len(header))]
                lines = ["| " + " | ".join(esc(c) for c in header) + " |",
                         "|" + "|".join("---:" if right[k] else "---" for k in range(len(header))) + "|"]
                lines += ["| " + " | ".join(esc(c) for c in r) + " |" for r in rows]
                out.append("\n".join(lines) + "\n")
            elif b[0] == "code":
                if b[2]:
                    out.append("%s:\n" % b[2])
                out.append("```\n" + b[1].rstrip("\n") + "\n```\n")
            elif b[0] == "fig":
                _, name, title, caption = b
                out.append("![%s](%s.png)\n\n*%s* %s ([SVG](%s.svg))\n" % (title, name, title, caption, name))
        return "\n".join(out)

    # -- HTML (one self-contained page)
    def html(self, title, figdir):
        def inline(t):
            t = html.escape(t)
            t = re.sub(r"`([^`]+)`", r"<code>\1</code>", t)
            return re.sub(r"\*\*([^*]+)\*\*", r"<b>\1</b>", t)

        body, toc = [], []
        for b in self.blocks:
            if b[0] == "h":
                body.append('<h%d id="%s">%s</h%d>' % (b[1], b[3], inline(b[2]), b[1]))
                if b[1] == 2:
                    toc.append('<a href="#%s">%s</a>' % (b[3], html.escape(b[2])))
            elif b[0] == "p":
                body.append("<p>%s</p>" % inline(b[1]))
            elif b[0] == "ul":
                body.append("<ul%s>%s</ul>" % (' class="%s"' % b[2] if b[2] else "",
                                               "".join("<li>%s</li>" % inline(i) for i in b[1])))
            elif b[0] == "table":
                _, header, rows, caption, seed_cols = b
                cls = lambda k: ' class="seed"' if k in seed_cols else ""  # noqa: E731
                t = ["<table>"]
                if caption:
                    t.append("<caption>%s</caption>" % inline(caption))
                t.append("<tr>%s</tr>" % "".join("<th%s>%s</th>" % (cls(k), html.escape(str(c)))
                                                  for k, c in enumerate(header)))
                for r in rows:
                    t.append("<tr>%s</tr>" % "".join("<td%s>%s</td>" % (cls(k), html.escape(str(c)))
                                                      for k, c in enumerate(r)))
                t.append("</table>")
                body.append("\n".join(t))
            elif b[0] == "code":
                pre = "<pre>%s</pre>" % html.escape(b[1])
                body.append("<details><summary>%s</summary>%s</details>" % (inline(b[2]), pre) if b[2] else pre)
            elif b[0] == "fig":
                _, name, ftitle, caption = b
                with open(os.path.join(figdir, name + ".png"), "rb") as f:
                    data = base64.b64encode(f.read()).decode("ascii")
                body.append('<figure id="%s"><img alt="%s" src="data:image/png;base64,%s"><figcaption><b>%s</b> %s'
                            '</figcaption></figure>' % (name, html.escape(ftitle), data, html.escape(ftitle),
                                                        inline(caption)))
        css = """
body{font-family:"DejaVu Sans",Helvetica,Arial,sans-serif;font-size:14px;line-height:1.45;color:#222;
max-width:1200px;margin:1.5em auto;padding:0 1.2em}
h1{font-size:1.6em;border-bottom:2px solid #345;padding-bottom:.2em}h2{font-size:1.3em;margin-top:1.6em;
border-bottom:1px solid #ccd}h3{font-size:1.08em}
nav{background:#f3f5f8;padding:.5em .8em;border-radius:4px}nav a{margin-right:1.1em;color:#245}
table{border-collapse:collapse;margin:.6em 0 1.2em;font-size:13px}caption{text-align:left;font-style:italic;
padding-bottom:.3em}th,td{border:1px solid #c8ced6;padding:.2em .55em;text-align:right}
th{background:#e8edf3}tr:nth-child(even) td{background:#fafbfc}td:first-child,th:first-child{text-align:left}
.seed{background:#fff4dc !important}
pre{background:#f6f8fa;border:1px solid #dde;padding:.6em;overflow-x:auto;font-size:12px}
code{background:#f0f2f4;padding:0 .2em}summary{cursor:pointer;color:#245}
figure{margin:1.2em 0}figure img{max-width:100%;border:1px solid #e2e6ea}
figcaption{font-size:13px;color:#444;margin-top:.3em}
.note{background:#fff8e1;border-left:4px solid #e0a800;padding:.4em .8em}
"""
        return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>%s</title>"
                "<style>%s</style></head><body>\n<nav>%s</nav>\n%s\n</body></html>\n"
                % (html.escape(title), css, " ".join(toc), "\n".join(body)))


# ---------------------------------------------------------------------------
# The report

def per_die_tables(doc, dies, sources, seed_t1, deltas, end_err):
    """SSE / MAE / ST per die: each source's single run and MC statistics, beside the seed's Table I.

    sources: list of (name, variant dict)."""
    header_base = ["die", "Δ [µm]"]
    for metric, unit, prec, t1key in (("sse_um", "µm", 3, "sse_um"), ("mae_um", "µm", 3, "mae_um"),
                                      ("st_ms", "ms", 2, "st_ms")):
        header = list(header_base)
        if metric == "sse_um" and end_err:
            header.append("e(t_end) signed, series [µm]")
        for name, v in sources:
            n = v.get("mc_seeds", 0) if v.get("mc") else 0
            header.append("%s single" % name)
            if n:
                if metric == "st_ms":
                    header += ["%s median (%d)" % (name, n), "%s p95" % name, "%s never %%" % name]
                else:
                    header += ["%s mean (%d)" % (name, n), "%s median" % name, "%s p95" % name]
        has_t1 = bool(seed_t1 and seed_t1.get(t1key))
        if has_t1:
            header.append("seed Table I")
        rows = []
        for d in dies:
            row = [str(d), num(deltas.get(d), 3)]
            if metric == "sse_um" and end_err:
                row.append("%+.4f" % (end_err[d] * UM) if d in end_err else "–")
            for name, v in sources:
                single = next((x for x in v.get("single", []) if x.get("die") == d), None)
                row.append(num(single.get(metric) if single else float("nan"), prec))
                if v.get("mc"):
                    mc = next((x for x in v["mc"] if x.get("die") == d), {}).get(metric, {})
                    if metric == "st_ms":
                        row += [num(mc.get("median"), prec), num(mc.get("p95"), prec),
                                num(100 * mc["never_share"], 1) if mc.get("never_share") is not None else "–"]
                    else:
                        row += [num(mc.get("mean"), prec), num(mc.get("median"), prec), num(mc.get("p95"), prec)]
            if has_t1:
                t1 = seed_t1[t1key]
                row.append(seed_num(t1[d - 1], prec) if d - 1 < len(t1) else "–")
            rows.append(row)
        title = {"sse_um": "SSE = |true − target| at the end of the iteration [µm]",
                 "mae_um": "MAE = mean |true − estimated| over the iteration [µm]",
                 "st_ms": "ST = time after which |true − target| stays within ±1 µm [ms] (never: not settled)"}[metric]
        doc.table(header, rows, caption=title, seed_cols=[len(header) - 1] if has_t1 else [])


def build(args):
    results = args.results
    if not os.path.isdir(results):
        fail("results folder %s does not exist (expected a folder written by scripts/run_experiment.sh or "
             "poi_run --csv, holding series.csv)" % results)
    spath = os.path.join(results, "series.csv")
    if not os.path.isfile(spath):
        fail("%s not found: the results folder %s needs series.csv (poi_run SCENARIO --csv %s)"
             % (spath, results, spath))
    notes = []
    metrics = read_json(os.path.join(results, "metrics.json"), notes,
                        "the estimator comparison and the Monte Carlo statistics of series.csv's run")
    machines = read_json(os.path.join(results, "machines.json"), notes,
                         "the full machine's metrics and Monte Carlo statistics")
    main_v = metrics["variants"][0] if metrics and metrics.get("variants") else None
    if main_v is None and machines:
        main_v = variant_by_machine(machines, (metrics or machines).get("machine", "synthetic"))
    full_v = variant_by_machine(machines, "full")
    label0 = main_v["label"] if main_v else "series.csv"
    sets = [Series(spath, label0, main_v.get("machine", "synthetic") if main_v else "series")]
    fpath = os.path.join(results, "series_full.csv")
    if os.path.isfile(fpath):
        sets.append(Series(fpath, full_v["label"] if full_v else "full machine (series_full.csv)", "full"))
        if sets[0].key == "full":
            sets[0].key = "series"
    else:
        notes.append("series_full.csv not found: the figures show series.csv only (no synthetic vs full machine).")
    scen_path, scen_text, scen = find_scenario(args, results, metrics, machines, notes)
    seed_t1 = sub(scen, "seed_table1") if scen else None
    if scen and not seed_t1:
        notes.append("The scenario file has no seed_table1: the seed's Table I is left out.")
    for s in sets:
        if not s.has("innovation_m"):
            notes.append("%s has no innovation_m / innovation_sigma_m / nis columns (written by an older poi_run): "
                         "no innovation / NIS figure for it." % os.path.basename(s.path))
    learn = read_learning(args.learning, notes) if args.learning else None

    outdir = args.out or os.path.join(results, "report")
    os.makedirs(outdir, exist_ok=True)
    geo = Geometry(scen, sets, notes)

    # ---- figures
    F = Figures(outdir)
    fig7(F, sets, geo, args.zoom_ms * 1e-3, whole=False)
    fig7(F, sets, geo, args.zoom_ms * 1e-3, whole=True)
    fig8(F, sets, geo)
    mc_main = (sets[0].key, main_v["mc_seeds"], main_v) if main_v and main_v.get("mc") else None
    mc_full = ("full", full_v["mc_seeds"], full_v) if full_v and full_v.get("mc") and len(sets) > 1 else None
    fig9(F, sets, geo, seed_t1, mc_main, mc_full)
    gate_p = None
    if scen is None or sub(scen, "estimator", "gating", default=True):
        gate_p = float(sub(scen, "estimator", "gate_probability", default=0.9999) if scen else 0.9999)
    fig_innovations(F, sets, gate_p)
    fig_offset(F, sets, geo)
    fig_force(F, sets)
    fig_machines(F, sets, geo)
    fig_camera(F, results, notes)
    if not fig_ilc_theta(F, metrics) and metrics:
        notes.append("metrics.json carries no basis-ILC θ per iteration (poi_run does not write it): "
                     "no θ figure for the first seed's ILC.")
    if learn:
        fig_learning(F, learn)
    exported = export_mat(outdir, sets)

    # ---- consistency: the metrics recomputed from the series vs poi_run's
    end_err = geo.end_errors(sets[0])
    computed = [geo.series_metrics(s) for s in sets]
    for s, comp, v, src in ((sets[0], computed[0], main_v, "metrics.json"),
                            (sets[-1], computed[-1], full_v if len(sets) > 1 else None, "machines.json")):
        if not v:
            continue
        worst = []
        for x in v.get("single", []):
            c = next((y for y in comp["single"] if y["die"] == x.get("die")), None)
            if c is None:
                continue
            for key, tol in (("sse_um", 0.005), ("mae_um", 0.005)):
                if x.get(key) is not None and abs(c[key] - x[key]) > tol:
                    worst.append("die %d %s %.4f vs %.4f" % (x["die"], key, c[key], x[key]))
            if (x.get("st_ms") is None) != (c["st_ms"] is None) or (
                    c["st_ms"] is not None and abs(c["st_ms"] - x["st_ms"]) > 1.01 * s.h * MS):
                worst.append("die %d st_ms %s vs %s" % (x["die"], num(c["st_ms"], 3), num(x.get("st_ms"), 3)))
        if worst:
            notes.append("The metrics recomputed from %s differ from %s's single run (%s%s): is the series "
                         "from the same run?" % (os.path.basename(s.path), src, "; ".join(worst[:4]),
                                                 "; …" if len(worst) > 4 else ""))

    # ---- document
    name = (metrics or machines or {}).get("scenario") or sub(scen, "name") or os.path.basename(
        os.path.abspath(results))
    doc = Doc()
    doc.h(1, "poi_motion report — %s" % name, "top")
    doc.p("Results folder `%s`; report written by `scripts/poi_report.py`. All positions are in µm, times in ms "
          "(SI in the data files). The run's data: `series.mat` (MATLAB / `scipy.io.loadmat`, every column of "
          "the CSV files, units in the names, listed in `series_units.csv`)." % os.path.abspath(results))
    if notes:
        doc.h(2, "Notes")
        doc.ul(notes, cls="note")

    doc.h(2, "Per-die results beside the seed's Table I")
    dies = sets[0].order
    deltas = geo.die_offsets(sets[0])
    sources = []
    if main_v:
        sources.append((sets[0].key, main_v))
    if full_v:
        sources.append(("full", full_v))
    if main_v and machines:
        mv_syn = variant_by_machine(machines, "synthetic")
        if mv_syn and mv_syn.get("mc_seeds") != main_v.get("mc_seeds") and main_v.get("machine") == "synthetic":
            sources.insert(1, ("synthetic (machines.json)", mv_syn))
    recomputed = []
    if not main_v:
        sources.insert(0, ("series.csv", computed[0]))
        recomputed.append("series.csv")
    if len(sets) > 1 and not full_v:
        sources.append(("series_full.csv", computed[-1]))
        recomputed.append("series_full.csv")
    if recomputed:
        doc.p("No poi_run metrics for %s: its columns are recomputed from the time series with poi_run's "
              "definitions (single run only, no Monte Carlo statistics)." % " and ".join(recomputed))
    if main_v or full_v:
        doc.p("Single run = the noise seed %s of the run; the Monte Carlo columns are over seeds S, S+1, … "
              "(count in brackets). The last column (shaded in the HTML) is the seed's Table I, which gives "
              "single runs. e(t_end) is the signed error derived from series.csv." % (
                  (metrics or machines).get("seed", "?")))
    per_die_tables(doc, dies, sources, seed_t1, {d: deltas[d] * UM for d in dies}, end_err)

    if metrics and len(metrics.get("variants", [])) > 1:
        doc.h(2, "Estimators compared (metrics.json)")
        hdr = ["estimator"] + ["die %d" % d for d in dies]
        for metric, stat, prec, cap in (("sse_um", "mean", 3, "SSE Monte Carlo mean [µm]"),
                                        ("mae_um", "mean", 3, "MAE Monte Carlo mean [µm]"),
                                        ("st_ms", "median", 2, "ST Monte Carlo median [ms]")):
            rows = []
            for v in metrics["variants"]:
                if v.get("mc"):
                    rows.append([v["label"]] + [num(next((x for x in v["mc"] if x["die"] == d), {}).get(
                        metric, {}).get(stat), prec) for d in dies])
                else:
                    rows.append([v["label"] + " (single run)"] + [num(next((x for x in v["single"] if x["die"] == d),
                                                                           {}).get(metric), prec) for d in dies])
            if seed_t1 and seed_t1.get(metric):
                rows.append(["seed's Table I (single run)"] + [seed_num(seed_t1[metric][d - 1], prec)
                                                               if d - 1 < len(seed_t1[metric]) else "–" for d in dies])
            doc.table(hdr, rows, caption=cap)

    diag_rows = []
    for src, j in (("metrics.json", metrics), ("machines.json", machines)):
        for v in (j or {}).get("variants", []):
            g, vs, tm = v.get("diagnostics", {}), v.get("vision_status", {}), v.get("timing_s", {})
            rtf = (tm.get("simulated", 0) / tm["total"]) if tm.get("total") else float("nan")
            diag_rows.append([v.get("label", "?"), src, g.get("frames_received", "–"), g.get("frames_fused", "–"),
                              g.get("frames_gated", "–"), g.get("frames_stale_die", "–"), g.get("frames_too_old", "–"),
                              g.get("slip_alarms", "–"),
                              "%s / %s / %s / %s / %s" % tuple(vs.get(k, "–") for k in (
                                  "found", "no_die", "partial_die", "several_candidates", "bad_image")),
                              num(rtf, 1)])
    if diag_rows:
        doc.h(2, "Frames and diagnostics (single run)")
        doc.table(["estimator", "from", "received", "fused", "gated", "stale die", "too old", "slip alarms",
                   "localiser found / no die / partial / several / bad", "× real time"], diag_rows)

    if learn:
        doc.h(2, "ILC learning (poi_learn)")
        rows = []
        keys = []
        for r in learn["trials"]:
            if (r["variant"], r["task"]) not in keys:
                keys.append((r["variant"], r["task"]))
        for v, task in keys:
            sel = [r for r in learn["trials"] if r["variant"] == v and r["task"] == task]
            a, b = sel[0], sel[-1]
            upd = sorted(set(r["update"] for r in sel if r["update"] not in ("", "-")))
            rows.append([v, task, len(sel), num(fnum(a.get("ez_true_2norm_m")) * UM, 3),
                         num(fnum(b.get("ez_true_2norm_m")) * UM, 3), num(fnum(b.get("ez_true_peak_m")) * UM, 3),
                         num(fnum(b.get("ey_2norm_m")) * UM, 3), num(fnum(b.get("estimate_error_2norm_m")) * UM, 3),
                         ", ".join(upd) or "–"])
        doc.table(["variant", "task", "trials", "‖e^z‖₂ first [µm]", "‖e^z‖₂ last [µm]", "max|e^z| last [µm]",
                   "‖e^y‖₂ last [µm]", "‖ẑ − z‖₂ last [µm]", "update status"], rows,
                  caption="From %s/learning_trials.csv" % learn["folder"])

    doc.h(2, "Figures")
    for fname, ftitle, caption in F.made:
        doc.fig(fname, ftitle, caption)

    doc.h(2, "Settings")
    srows = [["results folder", os.path.abspath(results)]]
    src = metrics or machines
    if src:
        srows += [["scenario", src.get("scenario", "?")], ["noise seed of the single run", src.get("seed", "?")],
                  ["machine of series.csv", main_v.get("machine", "?") if main_v else "?"],
                  ["h_vision [ms]", src.get("h_vision_ms", "?")], ["tau_vision [ms]", src.get("tau_vision_ms", "?")]]
        if main_v:
            srows += [["estimator of series.csv", "%s + %s" % (main_v.get("fusion"), main_v.get("bias"))],
                      ["Monte Carlo seeds", main_v.get("mc_seeds", 0)]]
    srows += [["time series", ", ".join("%s (%d ticks of %.4g ms, dies %s)" % (
        os.path.basename(s.path), s.n, s.h * MS, ",".join(map(str, s.order[:12])) + ("…" if len(s.order) > 12 else ""))
        for s in sets)],
              ["die pitch / target [µm]", "%.3f / %.3f" % (geo.pitch * UM, geo.target * UM)]]
    if learn:
        srows.append(["learning folder", learn["folder"]])
    doc.table(["setting", "value"], [[a, str(b)] for a, b in srows])
    if scen_text is not None:
        doc.code(scen_text, "Scenario file `%s`" % scen_path)
    for fname, what in (("table.txt", "poi_run's tables (table.txt)"),
                        ("machines.txt", "poi_run's synthetic vs full machine tables (machines.txt)"),
                        (os.path.join("ros", "table.txt"), "the ROS run's per-die table (ros/table.txt)")):
        p = os.path.join(results, fname)
        if os.path.isfile(p):
            with open(p, errors="replace") as f:
                doc.code(f.read(), what)

    doc.h(2, "Versions")
    doc.table(["component", "version"], versions(results))
    doc.h(2, "Data files")
    doc.p("`series.mat` holds %d variables: %s. Empty CSV cells (no frame in that tick) are NaN. "
          "`series_units.csv` lists each with its unit and meaning. Load in MATLAB with `load('series.mat')`, in "
          "Python with `scipy.io.loadmat('series.mat')`." % (len(exported), ", ".join("`%s`" % e for e in exported)))

    with open(os.path.join(outdir, "report.md"), "w") as f:
        f.write(doc.markdown())
    hpath = os.path.join(outdir, "report.html")
    with open(hpath, "w") as f:
        f.write(doc.html("poi_motion report — %s" % name, outdir))
    for n in notes:
        print("%s: note: %s" % (PROG, n), file=sys.stderr)
    print("%s: %d figures (PNG + SVG), report.md, report.html, series.mat (%d variables), series_units.csv in %s"
          % (PROG, len(F.made), len(exported), outdir))
    return os.path.abspath(hpath)


def main(argv):
    ap = argparse.ArgumentParser(prog="poi_report.py", description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=None)
    ap.add_argument("results", metavar="RESULTS_DIR", help="a results folder holding series.csv")
    ap.add_argument("--scenario", metavar="FILE", help="scenario YAML (default: the one named in metrics.json)")
    ap.add_argument("--learning", metavar="DIR", help="a poi_learn --out folder (learning curves)")
    ap.add_argument("--out", metavar="DIR", help="write the report into DIR instead of RESULTS_DIR/report/")
    ap.add_argument("--zoom-ms", type=float, default=8.0, help="length of the Fig. 7a window [ms] (default 8)")
    ap.add_argument("--poi-run", metavar="PATH", help="poi_run, for the series' column schema (default: beside this "
                    "script, the install space, or PATH)")
    args = ap.parse_args(argv[1:])
    load_columns(find_poi_run(args.poi_run))
    if not (args.zoom_ms > 0):
        print("%s: --zoom-ms = %g: must be > 0" % (PROG, args.zoom_ms), file=sys.stderr)
        return 2
    try:
        path = build(args)
    except ReportError as e:
        print("%s: %s" % (PROG, e), file=sys.stderr)
        return 2
    print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
