#!/usr/bin/python3
"""Bode plot of the measured and fitted FRFs written by poi_identify --csv.

    plot_frf.py frf.csv [out_prefix]

Writes <out_prefix>.png and <out_prefix>.svg (default: the CSV's path without
its extension): magnitude [m/N] and phase [deg] of the encoder FRF P^y and of
the point-of-interest FRF P^z (from the accelerometer), measured (markers)
and fitted (lines); the simulator's true P^z (dotted) when the CSV has it.
"""
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

REQUIRED = [
    "f_hz",
    "Py_meas_mag_m_per_n", "Py_meas_phase_deg", "Py_fit_mag_m_per_n", "Py_fit_phase_deg",
    "Pz_meas_mag_m_per_n", "Pz_meas_phase_deg", "Pz_fit_mag_m_per_n", "Pz_fit_phase_deg",
]


def unwrap_deg(phase_deg):
    """Unwrapped phase [deg], shifted by whole turns so that it starts in (-360, 0]."""
    p = np.degrees(np.unwrap(np.radians(phase_deg)))
    return p - 360.0 * np.ceil(p[0] / 360.0)


def main(argv):
    if len(argv) < 2 or argv[1] in ("-h", "--help"):
        print(__doc__.strip(), file=sys.stderr)
        return 2
    path = argv[1]
    prefix = argv[2] if len(argv) > 2 else os.path.splitext(path)[0]
    data = np.genfromtxt(path, delimiter=",", names=True)
    if data.size == 0:
        print("plot_frf: %s holds no rows" % path, file=sys.stderr)
        return 1
    data = np.atleast_1d(data)
    missing = [c for c in REQUIRED if c not in data.dtype.names]
    if missing:
        print("plot_frf: %s lacks the columns %s" % (path, ", ".join(missing)), file=sys.stderr)
        return 1
    f = data["f_hz"]

    fig, (ax_m, ax_p) = plt.subplots(2, 1, sharex=True, figsize=(8.0, 7.0))
    series = [
        ("Py_meas", "o", "C0", r"$P^y$ measured (encoder)"),
        ("Py_fit", "-", "C0", r"$P^y$ fitted"),
        ("Pz_meas", "s", "C3", r"$P^z$ measured (accelerometer)"),
        ("Pz_fit", "-", "C3", r"$P^z$ fitted"),
    ]
    if "Pz_true_mag_m_per_n" in data.dtype.names:
        series.append(("Pz_true", ":", "k", r"$P^z$ true (simulation)"))
    for key, style, colour, label in series:
        mag = data[key + "_mag_m_per_n"]
        phase = unwrap_deg(data[key + "_phase_deg"])
        if style in ("o", "s"):
            kw = dict(linestyle="none", marker=style, markersize=3.5, markerfacecolor="none")
        else:
            kw = dict(linestyle=style, linewidth=1.3)
        ax_m.loglog(f, mag, color=colour, label=label, **kw)
        ax_p.semilogx(f, phase, color=colour, label=label, **kw)
    ax_m.set_ylabel("magnitude [m/N]")
    ax_m.grid(True, which="both", alpha=0.3)
    ax_m.legend(loc="lower left", fontsize=8)
    ax_m.set_title("Flexible machine: force to encoder ($P^y$) and to point of interest ($P^z$)")
    ax_p.set_ylabel("phase [deg]")
    ax_p.set_xlabel("frequency [Hz]")
    ax_p.grid(True, which="both", alpha=0.3)
    ax_p.set_yticks(np.arange(-720, 1, 90))
    lo = min(np.nanmin(unwrap_deg(data[k + "_phase_deg"])) for k, _, _, _ in series)
    ax_p.set_ylim(max(-720.0, 90.0 * np.floor(lo / 90.0) - 10.0), 10.0)
    fig.tight_layout()
    for ext in ("png", "svg"):
        out = "%s.%s" % (prefix, ext)
        fig.savefig(out, dpi=150)
        print("plot_frf: wrote %s" % out)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
