#!/usr/bin/python3
"""Issue 3's targets on the full simulated machine (ODE table, rendered frames,
sub-pixel localiser on the fair camera of issue 3, the ideal camera profile:
poi_run --camera ideal, since the machine's default is the faithful camera of
issue 14, whose per-die errors no filter removes): the Monte Carlo mean beats
every SSE and MAE cell of the seed's Table I and the median settling time
beats every ST cell, at h_vision = 1 ms and 8 ms, for both scenarios.

Table I's cells are 10-40x above what the machine reaches (SSE ~0.007 um
against 0.06-1.2 um), so they cannot see a regression.  The Monte Carlo
statistics are also held to the values measured with the test's own seeds
(test/golden/full_machine_mc.json): the mean, median and p95 of SSE, MAE and ST
of every die must lie within K_SE standard errors of the reference (see
MeasuredStatistics below for the standard errors and K_SE).

CI runs SEEDS seeds per setting to stay quick; the closing note gives the
200-seed tables (poi_run CONFIG --machine both --camera ideal --seeds 200).

usage: test_full_machine_targets.py PATH/TO/poi_run CONFIG_DIR
       test_full_machine_targets.py PATH/TO/poi_run CONFIG_DIR --regenerate [BLOCKS]
           measures the reference statistics again (BLOCKS x SEEDS seeds per
           setting, default 20 blocks, ~5 min on one core) and rewrites
           test/golden/full_machine_mc.json
"""
import json
import math
import os
import sys
import unittest

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import summary_main  # noqa: E402
import timed_run  # noqa: E402

POI_RUN = sys.argv[1] if len(sys.argv) > 1 else "poi_run"
CONFIG = sys.argv[2] if len(sys.argv) > 2 else os.path.join(HERE, "..", "config")
SEEDS = 30
CONFIGS = ("scenario1_hv1", "scenario1_hv8", "scenario2_hv1", "scenario2_hv8")
METRICS = ("sse_um", "mae_um", "st_ms")
STATS = ("mean", "median", "p95")
GOLDEN = os.path.join(HERE, "golden", "full_machine_mc.json")
REGENERATE = "/usr/bin/python3 test/test_full_machine_targets.py POI_RUN config --regenerate %d"
BLOCKS = 20
# A 30-seed run takes 2-6 s (h_vision = 1 ms renders 8x the frames of 8 ms) on the
# shared 2-core machine; 60 s (10x the slowest) only stops a hung poi_run.
RUN_TIMEOUT_S = 60
# K_SE: a code change that only re-draws the noise moves a 30-seed statistic by
# ~N(0, 2 SE^2) (two independent 30-seed samples), so a cell leaves a +-5 SE band
# with probability 2 Phi(-5 / sqrt 2) = 4e-4, ~0.07 expected over the 180 cells;
# a real shift of 7 SE (about the mean itself for SSE, whose SE is ~13 % of it)
# fails with probability > 0.9.
K_SE = 5.0
# ST is counted on the 0.125 ms encoder grid and barely varies from seed to seed
# (its SE is 0 for most dies): its band is at least one encoder period.
ST_FLOOR_MS = 0.125


def run(cfg, seed=None):
    cmd = [POI_RUN, os.path.join(CONFIG, cfg + ".yaml"), "--machine", "full", "--camera", "ideal",
           "--seeds", str(SEEDS), "--json"]
    if seed is not None:
        cmd += ["--seed", str(seed)]
    return json.loads(timed_run.run(cmd, timeout=RUN_TIMEOUT_S, capture_output=True).stdout)


RESULTS = {}


def results(cfg):
    if cfg not in RESULTS:
        RESULTS[cfg] = run(cfg)
    return RESULTS[cfg]


def table1(cfg):
    import yaml  # python3-yaml
    with open(os.path.join(CONFIG, cfg + ".yaml")) as f:
        return yaml.safe_load(f)["seed_table1"]


def load_golden():
    with open(GOLDEN) as f:
        return json.load(f)


class FullMachineBeatsTableI(unittest.TestCase):
    def check(self, cfg):
        res = results(cfg)
        t1 = table1(cfg)
        v = res["variants"][0]
        self.assertEqual(v["machine"], "full")
        self.assertEqual(v["mc_seeds"], SEEDS)
        status = v["vision_status"]
        self.assertGreater(status["found"], 0)
        self.assertEqual(status["bad_image"], 0)
        self.assertEqual([mc["die"] for mc in v["mc"]], list(range(1, len(t1["sse_um"]) + 1)))
        for mc in v["mc"]:
            d = mc["die"] - 1
            where = "%s die %d" % (cfg, mc["die"])
            self.assertLess(mc["sse_um"]["mean"], t1["sse_um"][d], where)
            self.assertLess(mc["mae_um"]["mean"], t1["mae_um"][d], where)
            self.assertIsNotNone(mc["st_ms"]["median"], where + ": median run never settles")
            self.assertLess(mc["st_ms"]["median"], t1["st_ms"][d], where)
            print("  %-14s die %d  SSE mean %.4f (T1 %.3f)  MAE mean %.4f (T1 %.3f)  ST median %.2f ms (T1 %.2f)" % (
                cfg, mc["die"], mc["sse_um"]["mean"], t1["sse_um"][d], mc["mae_um"]["mean"], t1["mae_um"][d],
                mc["st_ms"]["median"], t1["st_ms"][d]))
        tm = v["timing_s"]
        print("  %-14s single run: %.1f x real time (render %.1f ms, localise %.1f ms, plant %.1f ms of %.1f ms)" % (
            cfg, tm["simulated"] / tm["total"], tm["render"] * 1e3, tm["localize"] * 1e3, tm["plant"] * 1e3,
            tm["total"] * 1e3))

    def test_scenario1_hv1(self):
        self.check("scenario1_hv1")

    def test_scenario1_hv8(self):
        self.check("scenario1_hv8")

    def test_scenario2_hv1(self):
        self.check("scenario2_hv1")

    def test_scenario2_hv8(self):
        self.check("scenario2_hv8")


class MeasuredStatistics(unittest.TestCase):
    """Mean, median and p95 of SSE, MAE and ST per die, against the values this
    test's seeds gave (test/golden/full_machine_mc.json, written by --regenerate).

    The standard errors of a 30-seed statistic were measured on BLOCKS disjoint
    blocks of 30 seeds (seeds 1 + 30 b .. 30 + 30 b; block 0 is the test's): the mean's is sd / sqrt(30) with sd the
    per-seed spread pooled over the blocks; the median's and the p95's (no
    closed form for such skewed distributions) the standard deviation of that
    statistic over the blocks.  Each value must lie within max(K_SE * SE, floor)
    of the reference; floor = ST_FLOOR_MS for ST, 0 otherwise."""

    @classmethod
    def setUpClass(cls):
        cls.golden = load_golden()

    def test_reference_is_for_these_settings(self):
        g = self.golden
        self.assertEqual(g["seeds"], SEEDS)
        self.assertEqual(sorted(g["configs"]), sorted(CONFIGS))
        self.assertGreaterEqual(g["blocks"], 10, "too few blocks to estimate a standard error")
        # The test's own seeds are not an outlier among the blocks: the reference lies within
        # K_SE standard errors of the mean over all blocks (floor for ST as in the check).
        for cfg in CONFIGS:
            for d in g["configs"][cfg]["dies"]:
                for metric in METRICS:
                    for stat in STATS:
                        r = d[metric][stat]
                        band = max(K_SE * r["se"], ST_FLOOR_MS if metric == "st_ms" else 0.0)
                        self.assertLessEqual(abs(r["ref"] - r["block_mean"]), band,
                                             "%s die %d %s %s" % (cfg, d["die"], metric, stat))

    def check(self, cfg):
        ref = self.golden["configs"][cfg]
        v = results(cfg)["variants"][0]
        self.assertEqual(v["mc_seeds"], SEEDS)
        self.assertEqual(len(v["mc"]), len(ref["dies"]), cfg)
        bad = []
        for mc, rd in zip(v["mc"], ref["dies"]):
            self.assertEqual(mc["die"], rd["die"])
            for metric in METRICS:
                for stat in STATS:
                    r = rd[metric][stat]
                    x = mc[metric][stat]
                    band = max(K_SE * r["se"], ST_FLOOR_MS if metric == "st_ms" else 0.0)
                    self.assertGreater(band, 0.0, "%s die %d %s %s: zero band" % (cfg, mc["die"], metric, stat))
                    if x is None or not abs(x - r["ref"]) <= band:
                        bad.append("%s die %d %s %s = %s, reference %.6g +- %.3g (%.0f SE of %.3g)" % (
                            cfg, mc["die"], metric, stat, x, r["ref"], band, K_SE, r["se"]))
            print("  %-14s die %d  SSE mean %.5f (ref %.5f +- %.5f)  MAE mean %.4f (ref %.4f +- %.4f)  "
                  "ST median %.3f (ref %.3f +- %.3f) ms" % (
                      cfg, mc["die"], mc["sse_um"]["mean"], rd["sse_um"]["mean"]["ref"],
                      K_SE * rd["sse_um"]["mean"]["se"], mc["mae_um"]["mean"], rd["mae_um"]["mean"]["ref"],
                      K_SE * rd["mae_um"]["mean"]["se"], mc["st_ms"]["median"], rd["st_ms"]["median"]["ref"],
                      max(K_SE * rd["st_ms"]["median"]["se"], ST_FLOOR_MS)))
        if bad:
            self.fail("%d statistics outside the measured bands (if the change is meant, regenerate: %s):\n  %s"
                      % (len(bad), REGENERATE % self.golden["blocks"], "\n  ".join(bad)))

    def test_scenario1_hv1(self):
        self.check("scenario1_hv1")

    def test_scenario1_hv8(self):
        self.check("scenario1_hv8")

    def test_scenario2_hv1(self):
        self.check("scenario2_hv1")

    def test_scenario2_hv8(self):
        self.check("scenario2_hv8")


def _sd(values):
    m = sum(values) / len(values)
    return math.sqrt(sum((x - m) ** 2 for x in values) / (len(values) - 1))


def regenerate(blocks):
    """Runs `blocks` disjoint 30-seed blocks per setting and writes GOLDEN."""
    out = {"command": REGENERATE % blocks, "seeds": SEEDS, "blocks": blocks,
           "k_se": K_SE, "note": "ref: the statistic of seeds 1..30 (the test's run); se: its standard error "
                                 "(mean: pooled sd / sqrt(seeds); median, p95: sd over the blocks); "
                                 "block_sd: the sd of the statistic over the blocks", "configs": {}}
    for cfg in CONFIGS:
        test_run = run(cfg)  # block 0: without --seed (the scenario's seed), as the test runs it
        seed0 = test_run["seed"]
        runs = [test_run]
        for b in range(1, blocks):
            runs.append(run(cfg, seed=seed0 + SEEDS * b))
            sys.stderr.write("  %s block %d / %d (seeds %d..%d)\n" % (
                cfg, b + 1, blocks, seed0 + SEEDS * b, seed0 + SEEDS * (b + 1) - 1))
        dies = []
        for d, mc0 in enumerate(test_run["variants"][0]["mc"]):
            die = {"die": mc0["die"]}
            for metric in METRICS:
                per_block = [r["variants"][0]["mc"][d][metric] for r in runs]
                pooled_sd = math.sqrt(sum(s["std"] ** 2 for s in per_block) / blocks)
                die[metric] = {}
                for stat in STATS:
                    vals = [s[stat] for s in per_block]
                    block_sd = _sd(vals)
                    se = pooled_sd / math.sqrt(SEEDS) if stat == "mean" else block_sd
                    die[metric][stat] = {"ref": mc0[metric][stat], "se": _sig(se), "block_sd": _sig(block_sd),
                                         "block_mean": _sig(sum(vals) / blocks, 6)}
            dies.append(die)
        out["configs"][cfg] = {"dies": dies}
    write_golden(out)


def _sig(x, digits=3):
    return float("%.*g" % (digits, x))


def write_golden(g):
    """GOLDEN with one line per die and metric (diffs stay readable)."""
    lines = ["{"]
    for k in ("command", "seeds", "blocks", "k_se", "note"):
        lines.append(" %s: %s," % (json.dumps(k), json.dumps(g[k])))
    lines.append(' "configs": {')
    for i, cfg in enumerate(sorted(g["configs"])):
        lines.append('  %s: {"dies": [' % json.dumps(cfg))
        dies = g["configs"][cfg]["dies"]
        for j, d in enumerate(dies):
            metrics = ",\n    ".join("%s: %s" % (json.dumps(m), json.dumps(d[m], sort_keys=True)) for m in METRICS)
            lines.append('   {"die": %d,\n    %s}%s' % (d["die"], metrics, "," if j + 1 < len(dies) else ""))
        lines.append("  ]}%s" % ("," if i + 1 < len(g["configs"]) else ""))
    lines.append(" }")
    lines.append("}")
    os.makedirs(os.path.dirname(GOLDEN), exist_ok=True)
    with open(GOLDEN, "w") as f:
        f.write("\n".join(lines) + "\n")
    load_golden()  # it parses
    print("wrote " + GOLDEN)


if __name__ == "__main__":
    if "--regenerate" in sys.argv:
        i = sys.argv.index("--regenerate")
        regenerate(int(sys.argv[i + 1]) if len(sys.argv) > i + 1 else BLOCKS)
        sys.exit(0)
    summary_main.run()
