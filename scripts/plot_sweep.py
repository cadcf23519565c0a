#!/usr/bin/python3
"""Figures of a poi_sweep table: heat maps over two swept parameters and the
accuracy against the camera period.

usage: plot_sweep.py TABLE.csv [--out-dir DIR] [--prefix sweep_] [--x KEY] [--y KEY]
                     [--stat mean|median|p95] [--dies mean|max|each] [--where KEY=VALUE ...]
                     [--formats png,svg]

Writes (PNG and SVG, matplotlib Agg):
  PREFIXheatmap_sse   SSE over y x x (default: sensors.h_vision_ms x sensors.tau_vision_ms)
  PREFIXheatmap_mae   MAE
  PREFIXheatmap_st    settling time (the per-die median over the seeds; 'n/s' where more
                      than half of the runs never settle within +-1 um)
  PREFIXheatmap_never share of runs that never settle
  PREFIXvs_h_vision   SSE, MAE, ST and the never-settled share against h_vision, one line per
                      tau_vision (for the panel with the most computed points), with the
                      statistical floor sigma_vision / sqrt(n) (n = frames fused per die,
                      from the table) and E|e| = sqrt(2/pi) sigma_vision / sqrt(n) of an
                      estimate at that floor

--stat picks the per-die statistic over the Monte Carlo seeds (mean, median or
p95 column of the table); --dies combines the dies of a point: mean (with
--stat mean this is the mean over dies and seeds), max (the worst die) or
each (one row of panels per die).  Every other parameter that varies in the
table gets its own panel (--where KEY=VALUE keeps only the rows where a
column has that value, e.g. --where estimator.fusion=repropagate).  Cells of
points poi_run refused read 'refused'; cells missing from the table stay blank.
"""
import argparse
import csv
import math
import os
import sys

import numpy as np

import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.colors import LogNorm, Normalize  # noqa: E402
from matplotlib.ticker import FormatStrFormatter, LogLocator, NullFormatter  # noqa: E402

RUN_INFO = {"key", "status", "error", "elapsed_s", "host", "die", "n_dies", "seed", "seeds"}
STATS = ("mean", "median", "p95")


def fail(msg):
    sys.stderr.write("plot_sweep: %s\n" % msg)
    sys.exit(1)


def num(s):
    try:
        return float(s)
    except (TypeError, ValueError):
        return math.nan


def read(path):
    try:
        with open(path, newline="") as f:
            rows = list(csv.DictReader(f))
    except OSError as e:
        fail("cannot read '%s': %s" % (path, e.strerror or e))
    if not rows:
        fail("'%s' has no rows" % path)
    for c in ("key", "status", "die"):
        if c not in rows[0]:
            fail("'%s' is not a poi_sweep table: no column '%s'" % (path, c))
    return rows


def param_columns(rows):
    """Parameter columns: scenario keys (dotted) plus scenario and machine."""
    return [c for c in rows[0] if ("." in c or c in ("scenario", "machine")) and c not in RUN_INFO]


def sort_values(vals):
    if all(not math.isnan(num(v)) for v in vals):
        return sorted(vals, key=num)
    return sorted(vals)


def label_value(v):
    x = num(v)
    if not math.isnan(x):
        return ("%g" % x)
    return v


class Cells:
    """Per-point rows grouped by (facet, y, x) -> list of rows (dies)."""

    def __init__(self, rows, xk, yk, facets):
        self.xk, self.yk, self.facets = xk, yk, facets
        self.xs = sort_values(list({r[xk] for r in rows}))
        self.ys = sort_values(list({r[yk] for r in rows}))
        self.fvals = sorted({tuple(r[f] for f in facets) for r in rows})
        self.cells = {}
        for r in rows:
            self.cells.setdefault((tuple(r[f] for f in facets), r[yk], r[xk]), []).append(r)
        dies = sorted({int(num(r["die"])) for r in rows if not math.isnan(num(r["die"]))})
        self.dies = dies

    def value(self, fv, y, x, column, dies_mode, die=None):
        """(value, status text) of one cell."""
        rs = self.cells.get((fv, y, x))
        if not rs:
            return math.nan, ""
        ok = [r for r in rs if r["status"] == "ok"]
        if not ok:
            st = rs[0]["status"]
            return math.nan, st
        if die is not None:
            ok = [r for r in ok if int(num(r["die"])) == die]
            if not ok:
                return math.nan, ""
        vals = np.array([num(r[column]) for r in ok])
        if np.isnan(vals).any():
            return math.nan, "n/s"
        return (float(vals.max()) if dies_mode == "max" else float(vals.mean())), ""


def metric_specs(stat):
    st_stat = "median" if stat == "mean" else stat
    return [
        ("sse", "sse_%s_um" % stat, "SSE %s [um]" % stat, "log"),
        ("mae", "mae_%s_um" % stat, "MAE %s [um]" % stat, "log"),
        ("st", "st_%s_ms" % st_stat, "settling time (+-1 um) %s [ms]" % st_stat, "lin"),
        ("never", "st_never_share", "share of runs that never settle (+-1 um)", "lin01"),
    ]


def heatmap(cells, column, title, scale, dies_mode, out_base, formats, suptitle, note=""):
    per_die = dies_mode == "each"
    # Panels: one per facet value (and per die with --dies each); dies run along the columns
    # when there is a single facet, else along the rows.
    panels = [(d, fv) for d in (cells.dies if per_die else [None]) for fv in cells.fvals]
    if per_die and len(cells.fvals) == 1:
        ncol = min(len(panels), 3)
    else:
        ncol = len(cells.fvals)
    nrow = (len(panels) + ncol - 1) // ncol
    grids = []
    for die, fv in panels:
        g = np.full((len(cells.ys), len(cells.xs)), math.nan)
        t = [["" for _ in cells.xs] for _ in cells.ys]
        for a, y in enumerate(cells.ys):
            for b, x in enumerate(cells.xs):
                g[a, b], t[a][b] = cells.value(fv, y, x, column, dies_mode, die)
        grids.append((g, t))
    allv = np.concatenate([g[np.isfinite(g)] for g, _ in grids] + [np.array([])])
    if scale == "log" and allv.size and allv.min() > 0:
        norm = LogNorm(vmin=allv.min(), vmax=max(allv.max(), allv.min() * 1.01))
    elif scale == "lin01":
        norm = Normalize(vmin=0.0, vmax=1.0)
    else:
        norm = Normalize(vmin=allv.min() if allv.size else 0, vmax=allv.max() if allv.size else 1)
    w = max(4.8, 0.62 * len(cells.xs) + 1.8)
    h = max(3.2, 0.45 * len(cells.ys) + 1.5)
    fig, axes = plt.subplots(nrow, ncol, figsize=(w * ncol + 1.0, h * nrow + 0.8), squeeze=False,
                             constrained_layout=True)
    cmap = plt.get_cmap("viridis").copy()
    cmap.set_bad("#d9d9d9")
    im = None
    for k, ((die, fv), (g, t)) in enumerate(zip(panels, grids)):
        ax = axes[k // ncol][k % ncol]
        im = ax.imshow(np.ma.masked_invalid(g), origin="lower", aspect="auto", cmap=cmap, norm=norm)
        for a in range(len(cells.ys)):
            for b in range(len(cells.xs)):
                v, s = g[a, b], t[a][b]
                if math.isfinite(v):
                    txt = ("%.2f" % v) if scale != "lin" else ("%.1f" % v)
                    rgba = cmap(norm(v))
                    lum = 0.299 * rgba[0] + 0.587 * rgba[1] + 0.114 * rgba[2]
                    ax.text(b, a, txt, ha="center", va="center", fontsize=7.5, color="k" if lum > 0.5 else "w")
                elif s:
                    ax.text(b, a, s, ha="center", va="center", fontsize=6.5, color="#555555")
        ax.set_xticks(range(len(cells.xs)))
        ax.set_xticklabels([label_value(x) for x in cells.xs])
        ax.set_yticks(range(len(cells.ys)))
        ax.set_yticklabels([label_value(y) for y in cells.ys])
        ax.set_xlabel(cells.xk)
        ax.set_ylabel(cells.yk)
        sub = ", ".join("%s = %s" % (f, label_value(v)) for f, v in zip(cells.facets, fv))
        if die is not None:
            sub = ("die %d" % die) + ("; " + sub if sub else "")
        ax.set_title(sub, fontsize=9)
    for k in range(len(panels), nrow * ncol):
        axes[k // ncol][k % ncol].set_visible(False)
    cb = fig.colorbar(im, ax=axes, shrink=0.9, label=title)
    if isinstance(norm, LogNorm):
        cb.ax.yaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
        cb.ax.yaxis.set_major_formatter(FormatStrFormatter("%g"))
        cb.ax.yaxis.set_minor_formatter(NullFormatter())
    over = {"mean": "mean over dies", "max": "worst die", "each": "per die"}[dies_mode]
    fig.suptitle("%s (%s)%s" % (title, over, ("\n" + suptitle) if suptitle else ""), fontsize=10)
    if note:
        fig.supxlabel(note, fontsize=8, color="#444444")
    save(fig, out_base, formats)


def save(fig, base, formats):
    for ext in formats:
        kw = {"metadata": {"Date": None}} if ext == "svg" else {"metadata": {"Software": None}} if ext == "png" else {}
        fig.savefig("%s.%s" % (base, ext), dpi=130, **kw)
        print("wrote %s.%s" % (base, ext))
    plt.close(fig)


def vs_h_vision(cells, stat, dies_mode, out_base, formats, suptitle):
    """SSE, MAE, ST and the never-settled share against h (the y parameter), one line per x value,
    for the facet with the most computed points (--where picks another)."""
    def n_ok(fv):
        return sum(1 for (f, _, _), rs in cells.cells.items() if f == fv and any(r["status"] == "ok" for r in rs))
    fv = max(cells.fvals, key=n_ok)
    hs = np.array([num(y) for y in cells.ys])
    if np.isnan(hs).any():
        return None
    specs = metric_specs(stat)
    fig, axs = plt.subplots(2, 2, figsize=(12, 8.2), constrained_layout=True)
    axes = axs.ravel()
    cmap = plt.get_cmap("plasma")
    n_x = len(cells.xs)
    mode = "max" if dies_mode == "max" else "mean"
    short = cells.xk.split(".")[-1]
    for b, x in enumerate(cells.xs):
        color = cmap(0.05 + 0.8 * b / max(1, n_x - 1))
        for ax, (_, col, title, _) in zip(axes, specs):
            v = np.array([cells.value(fv, y, x, col, mode)[0] for y in cells.ys])
            if np.isfinite(v).any():
                ax.plot(hs, v, "o-", color=color, ms=4, lw=1.3, label="%s = %s" % (short, label_value(x)))
    # Statistical floor sigma_v / sqrt(n), n = frames fused per die (from the table), at the
    # x value nearest the seed's 0.875 ms delay.
    xs_num = np.array([num(x) for x in cells.xs])
    ref = int(np.nanargmin(np.abs(xs_num - 0.875))) if np.isfinite(xs_num).any() else 0
    floor, floor_h = [], []
    for y in cells.ys:
        rs = [r for r in cells.cells.get((fv, y, cells.xs[ref]), []) if r["status"] == "ok"]
        fl = [num(r.get("floor_sigma_um")) for r in rs]
        fl = [f for f in fl if math.isfinite(f)]
        if fl:
            floor.append(max(fl) if mode == "max" else float(np.mean(fl)))
            floor_h.append(num(y))
    if floor:
        floor = np.array(floor)
        at = "%s = %s" % (short, label_value(cells.xs[ref]))
        axes[0].plot(floor_h, floor, "k--", lw=1.5, label="floor sigma_v/sqrt(n) (%s)" % at)
        for ax in axes[:2]:
            ax.plot(floor_h, math.sqrt(2 / math.pi) * floor, "k:", lw=1.5,
                    label="E|e| at the floor: sqrt(2/pi) sigma_v/sqrt(n)")
    for ax, (_, col, title, scale) in zip(axes, specs):
        ax.set_xscale("log", base=2)
        ax.set_xticks(hs)
        ax.set_xticklabels([label_value(y) for y in cells.ys])
        ax.minorticks_off()
        if scale == "log":
            ax.set_yscale("log")
            ax.yaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
            ax.yaxis.set_major_formatter(FormatStrFormatter("%g"))
            ax.yaxis.set_minor_formatter(NullFormatter())
        ax.set_xlabel(cells.yk)
        ax.set_title(title + (" (worst die)" if mode == "max" else " (mean over dies)"), fontsize=9)
        ax.grid(True, which="both", alpha=0.3)
    axes[2].set_title(axes[2].get_title()
                      + "\n(missing where a die's median is undefined: over half its runs never settle)", fontsize=9)
    axes[3].set_ylim(-0.03, 1.03)
    # The tau lines' legend where the settling-time panel has room (it is the same in every panel);
    # the floor lines' legends in their panels.
    handles = [ln for ln in axes[0].get_lines() if not ln.get_label().startswith(("floor", "E|e|"))]
    if handles:
        axes[2].legend(handles=handles, labels=[ln.get_label() for ln in handles], fontsize=7.5,
                       loc="center right", title=cells.xk, title_fontsize=7.5)
    for ax, loc in ((axes[0], "upper left"), (axes[1], "lower right")):
        fl = [ln for ln in ax.get_lines() if ln.get_label().startswith(("floor", "E|e|"))]
        if fl:
            ax.legend(handles=fl, labels=[ln.get_label() for ln in fl], fontsize=7.5, loc=loc)
    facet = ", ".join("%s = %s" % (f, label_value(v)) for f, v in zip(cells.facets, fv))
    fig.suptitle("Accuracy as the camera slows down%s (n = frames fused per die)%s" % (
        (" (" + facet + ")") if facet else "", ("\n" + suptitle) if suptitle else ""), fontsize=10)
    save(fig, out_base, formats)
    return floor


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("table")
    ap.add_argument("--out-dir", default=".")
    ap.add_argument("--prefix", default="sweep_")
    ap.add_argument("--x", default=None, help="column along x (default sensors.tau_vision_ms, else tau_vision_ms)")
    ap.add_argument("--y", default=None, help="column along y (default sensors.h_vision_ms, else h_vision_ms)")
    ap.add_argument("--stat", default="mean", help="per-die statistic over the seeds: %s" % ", ".join(STATS))
    ap.add_argument("--dies", default="mean", help="dies of a point: mean, max (worst die), each (panel per die)")
    ap.add_argument("--where", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--formats", default="png,svg")
    a = ap.parse_args()
    if a.stat not in STATS:
        fail("--stat = '%s': must be one of %s" % (a.stat, ", ".join(STATS)))
    if a.dies not in ("mean", "max", "each"):
        fail("--dies = '%s': must be one of mean, max, each" % a.dies)
    formats = [f for f in a.formats.split(",") if f]
    for f in formats:
        if f not in ("png", "svg", "pdf"):
            fail("--formats: '%s': must be png, svg or pdf" % f)
    plt.rcParams["svg.hashsalt"] = "poi_motion"
    rows = read(a.table)
    cols = set(rows[0])
    for w in a.where:
        if "=" not in w:
            fail("--where = '%s': must be KEY=VALUE" % w)
        k, v = w.split("=", 1)
        if k not in cols:
            fail("--where: no column '%s' (columns: %s)" % (k, ", ".join(sorted(param_columns(rows)))))
        rows = [r for r in rows if r[k] == v or (not math.isnan(num(v)) and num(r[k]) == num(v))]
        if not rows:
            fail("--where %s: no rows" % w)
    xk = a.x or ("sensors.tau_vision_ms" if "sensors.tau_vision_ms" in cols else "tau_vision_ms")
    yk = a.y or ("sensors.h_vision_ms" if "sensors.h_vision_ms" in cols else "h_vision_ms")
    for k, opt in ((xk, "--x"), (yk, "--y")):
        if k not in cols:
            fail("%s = '%s': no such column" % (opt, k))
    facets = [c for c in param_columns(rows) if c not in (xk, yk) and len({r[c] for r in rows}) > 1]
    cells = Cells(rows, xk, yk, facets)
    os.makedirs(a.out_dir, exist_ok=True)
    seeds = sorted({r["seeds"] for r in rows})
    machines = sorted({r["machine"] for r in rows})
    scen = sorted({r["scenario"] for r in rows})
    n_points = len({r["key"] for r in rows})
    sup = "%s, %s machine, %s seeds per point, %d points" % (", ".join(scen), "/".join(machines),
                                                            "/".join(seeds), n_points)
    for name, col, title, scale in metric_specs(a.stat):
        if col not in cols:
            fail("the table has no column '%s'" % col)
        note = ("n/s: a die's median is undefined (more than half of its runs never settle within +-1 um)"
                if name == "st" else "")
        heatmap(cells, col, title, scale, a.dies, os.path.join(a.out_dir, a.prefix + "heatmap_" + name),
                formats, sup, note)
    vs_h_vision(cells, a.stat, a.dies, os.path.join(a.out_dir, a.prefix + "vs_h_vision"), formats, sup)


if __name__ == "__main__":
    main()
