#!/usr/bin/python3
"""scripts/poi_report.py on a real run of Scenario 1 (h_vision = 1 ms).

Runs poi_run into a temporary results folder the way scripts/run_experiment.sh
does (series.csv + metrics.json with --compare --seeds 20; series_full.csv +
machines.json with --machine both --seeds 2), poi_learn for the learning
curves (when it sits beside poi_run; else a small learning_trials.csv of the
same shape), then poi_report.py, and checks:
  - every figure exists as PNG and SVG and is not blank, and every figure made
    is embedded in report.html and linked from report.md;
  - report.html is one self-contained page (every src is a data: URI, every
    href an in-page anchor); in report.html and in report.md the SSE / MAE / ST
    tables have exactly the expected columns, and every die's row holds its
    offset, poi_run's single-run, mean / median / p95 (never %) numbers of each
    source (metrics.json, machines.json synthetic and full) and the seed's
    Table I value; report.md's image links resolve, it holds the scenario file
    verbatim, and both name this run's numpy / scipy / matplotlib and git commit;
  - series.mat loads with scipy.io.loadmat, has every column of both CSV files
    with the CSV's length and values (NaN for empty cells), series_units.csv
    lists exactly its variables, each with the unit its name ends in;
  - the end-of-iteration error behind Fig. 9 equals poi_run's single-run SSE, and
    the MAE / ST recomputed from the series (for a folder without JSON) equal poi_run's;
  - a folder with only series.csv still gives a report (with notes), --out works;
  - a missing folder, a folder without series.csv and a bad --learning folder
    fail with exit status 2 and name what is missing.
Every command has a time limit (timed_run).

usage: test_report.py PATH/TO/poi_run CONFIG_DIR
"""
import csv
import html.parser
import importlib.util
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import unittest

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import summary_main  # noqa: E402
import timed_run  # noqa: E402

POI_RUN = sys.argv[1] if len(sys.argv) > 1 else "poi_run"
CONFIG = sys.argv[2] if len(sys.argv) > 2 else os.path.join(HERE, "..", "config")
REPORT = os.path.join(HERE, "..", "scripts", "poi_report.py")
SCENARIO = os.path.join(CONFIG, "scenario1_hv1.yaml")
FIGURES = ["fig7a_die1_start", "fig7b_die1_iteration", "fig8_all_dies", "fig9_end_of_iteration",
           "estimator_innovations", "estimator_offset", "control_force", "machines_compare", "learning_curves",
           "learning_theta"]
# Made only from metrics.json's basis-ILC theta, and from poi_learn's learning.mat (not in the fixture).
ILC_FIGURE, LEARNING_MAT_FIGURE = "ilc_theta", "learning_poi_error"
ONLY_FIGURES = ["fig7a_die1_start", "fig7b_die1_iteration", "fig8_all_dies", "fig9_end_of_iteration",
                "estimator_innovations", "estimator_offset", "control_force"]

TMP = None
RES = None  # the full results folder
RUNS = {}  # name -> CompletedProcess of poi_report.py
TIMES = {}
POI_LEARN_USED = False
# poi_run and poi_learn take 0.2-0.8 s here, poi_report.py up to 11 s (the full report);
# the limits (~75x and ~10x) only stop a hung command (timed_run names it).
TOOL_TIMEOUT_S = 60
REPORT_TIMEOUT_S = 120


def sh(cmd, out=None, cwd=None):
    if out:
        with open(out, "w") as f:
            r = timed_run.run(cmd, timeout=TOOL_TIMEOUT_S, stdout=f, stderr=subprocess.PIPE, cwd=cwd)
    else:
        r = timed_run.run(cmd, timeout=TOOL_TIMEOUT_S, capture_output=True, cwd=cwd)
    return r.seconds


def report(*args):
    r = timed_run.run([sys.executable, REPORT, "--poi-run", POI_RUN] + list(args), timeout=REPORT_TIMEOUT_S, check=False,
                      capture_output=True)
    TIMES["poi_report.py " + " ".join(os.path.basename(a) for a in args)] = r.seconds
    return r


def write_learning_fixture(folder):
    """A learning_trials.csv / theta.csv of poi_learn's shape (when poi_learn is not at hand)."""
    os.makedirs(folder, exist_ok=True)
    with open(os.path.join(folder, "learning_trials.csv"), "w") as f:
        f.write("variant,task,trial,ez_true_2norm_m,ez_true_peak_m,ey_2norm_m,ey_peak_m,estimate_error_2norm_m,"
                "update\n")
        for v, k in (("rbf_encoder", 1.0), ("rbf_fused", 0.3)):
            for j in range(3):
                e = 6.8e-4 * (k ** j)
                f.write("%s,default,%d,%r,%r,%r,%r,%r,ok\n" % (v, j, e, e / 9, 1.3e-4, 1.3e-5, 6.9e-5))
    with open(os.path.join(folder, "theta.csv"), "w") as f:
        f.write("variant,task,trial,kv_n_s_per_m,ka_kg,theta_1,theta_2\n")
        for v in ("rbf_encoder", "rbf_fused"):
            for j in range(3):
                f.write("%s,default,%d,40.1,4.5,%r,%r\n" % (v, j, 0.01 * j, -0.2 * j))


def setUpModule():
    global TMP, RES, POI_LEARN_USED
    TMP = tempfile.mkdtemp(prefix="poi_report_test_")
    RES = os.path.join(TMP, "scenario1_hv1")
    os.makedirs(RES)
    TIMES["poi_run --compare --seeds 20"] = sh(
        [POI_RUN, SCENARIO, "--compare", "--seeds", "20", "--csv", os.path.join(RES, "series.csv"), "--json"],
        out=os.path.join(RES, "metrics.json"))
    TIMES["poi_run --machine both --seeds 2"] = sh(
        [POI_RUN, SCENARIO, "--machine", "both", "--seeds", "2", "--csv", os.path.join(RES, "series_full.csv"),
         "--json"], out=os.path.join(RES, "machines.json"))
    learn = os.path.join(TMP, "learning")
    poi_learn = os.path.join(os.path.dirname(os.path.abspath(POI_RUN)), "poi_learn")
    if os.access(poi_learn, os.X_OK):
        POI_LEARN_USED = True
        TIMES["poi_learn --trials 3"] = sh(
            [poi_learn, "--setup", os.path.join(CONFIG, "flexible_machine.yaml"),
             "--models", os.path.join(CONFIG, "flexible_models.yaml"),
             "--learning", os.path.join(CONFIG, "flexible_learning.yaml"),
             "--trials", "3", "--sections", "1", "--quiet", "--out", learn])
    else:
        print("  (poi_learn not beside poi_run: a learning_trials.csv fixture is used)")
        write_learning_fixture(learn)
    RUNS["full"] = report(RES, "--learning", learn)
    only = os.path.join(TMP, "only_series")
    os.makedirs(only)
    shutil.copy(os.path.join(RES, "series.csv"), only)
    RUNS["only"] = report(only, "--out", os.path.join(TMP, "only_out"))


def tearDownModule():
    for k, v in TIMES.items():
        print("  %-60s %6.1f s" % (k, v))
    if TMP:
        shutil.rmtree(TMP, ignore_errors=True)


def read(path):
    with open(path, encoding="utf-8") as f:
        return f.read()


class Links(html.parser.HTMLParser):
    def __init__(self):
        super().__init__()
        self.attrs = []  # (tag, attribute, value)
        self.tags = set()

    def handle_starttag(self, tag, attrs):
        self.tags.add(tag)
        for k, v in attrs:
            if k in ("src", "href", "srcset", "data", "poster", "action"):
                self.attrs.append((tag, k, v or ""))


def seed_formats(v, prec):
    return {"%.*f" % (prec, v), "%g" % v}


class Tables(html.parser.HTMLParser):
    """Every <table> of the HTML as (caption, header, rows) of cell texts."""

    def __init__(self):
        super().__init__()
        self.tables, self.cell, self.row, self.where = [], None, None, None

    def handle_starttag(self, tag, attrs):
        if tag == "table":
            self.tables.append(["", None, []])
        elif tag == "caption":
            self.where = "caption"
        elif tag == "tr":
            self.row = []
        elif tag in ("td", "th"):
            self.cell = ""

    def handle_endtag(self, tag):
        if tag == "caption":
            self.where = None
        elif tag in ("td", "th") and self.row is not None:
            self.row.append(self.cell.strip())
            self.cell = None
        elif tag == "tr" and self.tables:
            t = self.tables[-1]
            if t[1] is None:
                t[1] = self.row
            else:
                t[2].append(self.row)
            self.row = None

    def handle_data(self, data):
        if self.where == "caption" and self.tables:
            self.tables[-1][0] += data
        elif self.cell is not None:
            self.cell += data


def html_tables(text):
    p = Tables()
    p.feed(text)
    return [tuple(t) for t in p.tables]


def md_tables(text):
    """Every Markdown table that follows an *italic caption* line, as (caption, header, rows)."""
    out, lines = [], text.splitlines()
    for i, line in enumerate(lines):
        if not (line.startswith("*") and line.endswith("*") and len(line) > 2):
            continue
        j = i + 1
        while j < len(lines) and not lines[j].strip():
            j += 1
        block = []
        while j < len(lines) and lines[j].startswith("|"):
            block.append([c.strip() for c in lines[j].strip().strip("|").split("|")])
            j += 1
        if len(block) >= 2 and set("".join(block[1])) <= set("-:"):
            out.append((line.strip("*"), block[0], block[2:]))
    return out


def fmt(v, prec):
    """A cell of the per-die tables: prec decimals, 'never' for a run that does not settle."""
    return "never" if v is None else "%.*f" % (prec, v)


PER_DIE = (("SSE = ", "sse_um", 3), ("MAE = ", "mae_um", 3), ("ST = ", "st_ms", 2))


def expected_unit(var):
    """The unit a series.mat variable's name gives (the README: units in the names)."""
    name = var[5:] if var.startswith("full_") else var
    if name in ("die", "nis", "mode"):
        return "-"
    for suffix, unit in (("_m_per_s2", "m/s^2"), ("_s", "s"), ("_m", "m"), ("_n", "N")):
        if name.endswith(suffix):
            return unit
    raise AssertionError("%s: no unit in the name" % var)


class FullReport(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        r = RUNS["full"]
        if r.returncode != 0:
            raise AssertionError("poi_report.py failed (%d):\n%s%s" % (r.returncode, r.stdout, r.stderr))
        cls.dir = os.path.join(RES, "report")
        cls.html = read(os.path.join(cls.dir, "report.html"))
        cls.md = read(os.path.join(cls.dir, "report.md"))
        import yaml
        with open(SCENARIO) as f:
            cls.t1 = yaml.safe_load(f)["seed_table1"]
        with open(os.path.join(RES, "metrics.json")) as f:
            cls.metrics = json.load(f)
        with open(os.path.join(RES, "machines.json")) as f:
            cls.machines = json.load(f)
        with open(SCENARIO) as f:
            cls.offsets = yaml.safe_load(f)["dies"]["offsets_um"]

    def sources(self):
        """The per-die tables' sources (column label prefix -> poi_run variant) in their order."""
        by_machine = {v["machine"]: v for v in self.machines["variants"]}
        return [("synthetic", self.metrics["variants"][0]), ("synthetic (machines.json)", by_machine["synthetic"]),
                ("full", by_machine["full"])]

    def check_per_die_tables(self, tables, where):
        """SSE / MAE / ST tables: the exact columns, and every die's row holds poi_run's single-run
        and Monte Carlo numbers of each source and the seed's Table I value."""
        for prefix, metric, prec in PER_DIE:
            found = [t for t in tables if t[0].startswith(prefix)]
            self.assertEqual(len(found), 1, "%s: %d tables with a caption starting %r" % (where, len(found), prefix))
            _, header, rows = found[0]
            expected = ["die", "Δ [µm]"] + (["e(t_end) signed, series [µm]"] if metric == "sse_um" else [])
            cells = {}  # column -> function(die) giving the expected text
            for name, v in self.sources():
                n = v["mc_seeds"]
                single = {x["die"]: x for x in v["single"]}
                mc = {x["die"]: x[metric] for x in v["mc"]}
                cols = [("%s single" % name, lambda d, s=single: fmt(s[d][metric], prec))]
                if metric == "st_ms":
                    cols += [("%s median (%d)" % (name, n), lambda d, m=mc: fmt(m[d]["median"], prec)),
                             ("%s p95" % name, lambda d, m=mc: fmt(m[d]["p95"], prec)),
                             ("%s never %%" % name, lambda d, m=mc: "%.1f" % (100 * m[d]["never_share"]))]
                else:
                    cols += [("%s mean (%d)" % (name, n), lambda d, m=mc: fmt(m[d]["mean"], prec)),
                             ("%s median" % name, lambda d, m=mc: fmt(m[d]["median"], prec)),
                             ("%s p95" % name, lambda d, m=mc: fmt(m[d]["p95"], prec))]
                expected += [c for c, _ in cols]
                cells.update(cols)
            expected.append("seed Table I")
            self.assertEqual(header, expected, "%s: %s table columns" % (where, metric))
            self.assertEqual([r[0] for r in rows], [str(d) for d in range(1, len(self.offsets) + 1)],
                             "%s: %s table rows" % (where, metric))
            sse_single = {x["die"]: x["sse_um"] for x in self.metrics["variants"][0]["single"]}
            for r in rows:
                d = int(r[0])
                got = dict(zip(header, r))
                at = "%s: %s die %d" % (where, metric, d)
                self.assertEqual(got["Δ [µm]"], "%.3f" % self.offsets[d - 1], at)
                for col, want in cells.items():
                    self.assertEqual(got[col], want(d), "%s, column %r" % (at, col))
                self.assertIn(got["seed Table I"], seed_formats(self.t1[metric][d - 1], prec), at)
                if metric == "sse_um":  # from the series: |e| is poi_run's SSE (4 vs 3 decimals, series vs JSON)
                    self.assertAlmostEqual(abs(float(got["e(t_end) signed, series [µm]"])), sse_single[d],
                                           delta=1.1e-3, msg=at)

    def test_last_line_is_the_html_path(self):
        last = RUNS["full"].stdout.strip().splitlines()[-1]
        self.assertEqual(os.path.realpath(last), os.path.realpath(os.path.join(self.dir, "report.html")))

    def test_every_figure_as_png_and_svg(self):
        import matplotlib.image
        for name in FIGURES:
            png, svg = os.path.join(self.dir, name + ".png"), os.path.join(self.dir, name + ".svg")
            self.assertTrue(os.path.isfile(png), png)
            self.assertTrue(os.path.isfile(svg), svg)
            self.assertGreater(os.path.getsize(png), 20000, png)
            self.assertGreater(os.path.getsize(svg), 20000, svg)
            img = matplotlib.image.imread(png)
            self.assertGreaterEqual(min(img.shape[:2]), 400, png)
            grey = img[..., :3].mean(axis=2)
            self.assertGreater(float(np.mean(grey < 0.9)), 0.01, "%s is (nearly) blank" % png)
            rgb = (img[..., :3] * 255).astype(np.int64)
            colours = np.unique(rgb[..., 0] * 65536 + rgb[..., 1] * 256 + rgb[..., 2])
            self.assertGreater(colours.size, 50, png)
            text = read(svg)
            self.assertIn("<svg", text[:2000], svg)
            self.assertGreater(text.count("<path"), 20, svg)

    def test_every_figure_is_in_both_documents(self):
        made = sorted(f[:-4] for f in os.listdir(self.dir) if f.endswith(".png"))
        expected = set(FIGURES) | {ILC_FIGURE} | ({LEARNING_MAT_FIGURE} if POI_LEARN_USED else set())
        self.assertEqual(set(made), expected, "figures made")
        for name in made:
            self.assertTrue(os.path.isfile(os.path.join(self.dir, name + ".svg")), name)
        self.assertEqual(sorted(re.findall(r'<figure id="([^"]+)"><img alt="[^"]*" src="data:image/png;base64,',
                                           self.html)), made, "figures embedded in the HTML")
        self.assertEqual(sorted(re.findall(r"!\[[^\]]*\]\(([^)]+)\.png\)", self.md)), made, "figures in report.md")

    def test_html_is_self_contained(self):
        p = Links()
        p.feed(self.html)
        self.assertTrue(p.attrs, "no src/href at all")
        n_img = 0
        for tag, attr, value in p.attrs:
            if attr == "src":
                self.assertTrue(value.startswith("data:image/"), "%s %s=%s…" % (tag, attr, value[:60]))
                n_img += 1
            else:
                self.assertTrue(value.startswith("#"), "%s %s=%s is not an in-page anchor" % (tag, attr, value))
        self.assertGreaterEqual(n_img, len(FIGURES))
        self.assertNotIn("link", p.tags)
        self.assertNotIn("script", p.tags)
        self.assertNotRegex(self.html, r"url\(|@import")
        self.assertIn("<style>", self.html)
        for name in FIGURES:
            self.assertIn('id="%s"' % name, self.html)

    def test_html_has_the_dies_our_numbers_and_table1(self):
        self.check_per_die_tables(html_tables(self.html), "report.html")
        seed_cells = set(re.findall(r'<td class="seed">([^<]*)</td>', self.html))
        for key, prec in (("sse_um", 3), ("mae_um", 3), ("st_ms", 2)):
            for v in self.t1[key]:
                self.assertTrue(seed_formats(v, prec) & seed_cells, "Table I %s %r not in the HTML" % (key, v))
        # settings and versions
        self.assertIn("offsets_um", self.html)
        self.assertIn("libeigen3-dev", self.html)

    def test_versions_are_this_run_s(self):
        import matplotlib
        import scipy
        for doc, text in (("report.md", self.md), ("report.html", self.html)):
            self.assertIn("numpy / scipy / matplotlib", text, doc)
            self.assertIn("%s / %s / %s" % (np.__version__, scipy.__version__, matplotlib.__version__), text, doc)
        repo = os.path.dirname(os.path.abspath(REPORT))
        # git answers in ms; 30 s only stops a hung one.
        head = timed_run.run(["git", "-C", repo, "rev-parse", "HEAD"], timeout=30, check=False, capture_output=True)
        if head.returncode == 0:
            self.assertIn("| git commit | %s |" % head.stdout.strip(), self.md)
        else:
            self.assertIn("not a git checkout", self.md)

    def test_markdown_has_the_tables_and_links(self):
        self.assertIn("| die | Δ [µm] |", self.md)
        for d in range(1, 6):
            self.assertRegex(self.md, r"\n\| %d \| " % d)
        for v in self.t1["sse_um"]:
            self.assertTrue(any(("| %s |" % f) in self.md for f in seed_formats(v, 3)), v)
        self.check_per_die_tables(md_tables(self.md), "report.md")
        links = re.findall(r"\]\(([^)]+)\)", self.md)
        self.assertGreaterEqual(len(links), 2 * len(FIGURES))
        for link in links:
            self.assertFalse(re.match(r"^[a-z]+://", link), link)
            self.assertTrue(os.path.isfile(os.path.join(self.dir, link)), link)
        # the scenario file, verbatim, in a code block
        with open(SCENARIO) as f:
            scenario_text = f.read().rstrip("\n")
        self.assertIn(scenario_text, re.findall(r"```\n(.*?)\n```", self.md, re.S), "the scenario file is not in report.md")

    def test_mat_file_has_every_column(self):
        import scipy.io
        m = scipy.io.loadmat(os.path.join(self.dir, "series.mat"))
        with open(os.path.join(self.dir, "series_units.csv"), newline="") as f:
            units = {r["name"]: r for r in csv.DictReader(f)}
        for fname, prefix in (("series.csv", ""), ("series_full.csv", "full_")):
            path = os.path.join(RES, fname)
            with open(path) as f:
                rows = list(csv.reader(f))
            header, body = rows[0], rows[1:]
            self.assertIn("innovation_m", header)
            for k, col in enumerate(header):
                var = prefix + col
                self.assertIn(var, m, var)
                x = np.ravel(m[var])
                self.assertEqual(x.size, len(body), var)
                ref = np.array([float(r[k]) if r[k] != "" else np.nan for r in body])
                np.testing.assert_array_equal(np.isnan(x), np.isnan(ref), err_msg=var)
                np.testing.assert_allclose(x[~np.isnan(x)], ref[~np.isnan(ref)], rtol=0, atol=0, err_msg=var)
                self.assertIn(var, units)
                self.assertEqual(units[var]["unit"], expected_unit(var), var)
                self.assertTrue(units[var]["description"], var)
        self.assertEqual(sorted(k for k in m if not k.startswith("__")), sorted(units), "series.mat vs series_units.csv")
        self.assertEqual(units["t_s"]["unit"], "s")
        self.assertEqual(units["z_true_m"]["unit"], "m")
        self.assertEqual(units["full_u_n"]["unit"], "N")
        self.assertEqual(units["acc_poi_m_per_s2"]["unit"], "m/s^2")

    def test_series_metrics_are_poi_runs(self):
        spec = importlib.util.spec_from_file_location("poi_report", REPORT)
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        import yaml
        with open(SCENARIO) as f:
            scen = yaml.safe_load(f)
        with open(os.path.join(RES, "machines.json")) as f:
            machines = json.load(f)
        for fname, variant in (("series.csv", self.metrics["variants"][0]),
                               ("series_full.csv", machines["variants"][1])):
            s = mod.Series(os.path.join(RES, fname), "x", "y")
            for sc, tol in ((scen, 1e-3), (None, 5e-3)):  # exact Delta from the file / from the data
                geo = mod.Geometry(sc, [s], [])
                e = geo.end_errors(s)
                comp = {c["die"]: c for c in geo.series_metrics(s)["single"]}
                for x in variant["single"]:
                    where = "%s die %d (scenario %s)" % (fname, x["die"], sc is not None)
                    self.assertAlmostEqual(abs(e[x["die"]]) * 1e6, x["sse_um"], delta=tol, msg=where)
                    # the bare-folder report recomputes MAE and ST with poi_run's definitions
                    c = comp[x["die"]]
                    self.assertAlmostEqual(c["mae_um"], x["mae_um"], delta=1e-6, msg=where)
                    if x["st_ms"] is None:
                        self.assertIsNone(c["st_ms"], where)
                    else:
                        self.assertAlmostEqual(c["st_ms"], x["st_ms"], delta=1e-6, msg=where)


class PartialAndBadFolders(unittest.TestCase):
    def test_only_series_csv(self):
        r = RUNS["only"]
        self.assertEqual(r.returncode, 0, r.stderr)
        out = os.path.join(TMP, "only_out")  # --out DIR: the report goes into DIR itself
        self.assertEqual(os.path.realpath(r.stdout.strip().splitlines()[-1]),
                         os.path.realpath(os.path.join(out, "report.html")))
        self.assertFalse(os.path.exists(os.path.join(TMP, "only_series", "report")), "--out was ignored")
        for name in ONLY_FIGURES:
            self.assertGreater(os.path.getsize(os.path.join(out, name + ".png")), 20000, name)
            self.assertTrue(os.path.isfile(os.path.join(out, name + ".svg")), name)
        self.assertFalse(os.path.exists(os.path.join(out, "machines_compare.png")))
        md = read(os.path.join(out, "report.md"))
        self.assertIn("metrics.json not found", md)
        self.assertIn("series_full.csv not found", md)
        self.assertIn("No scenario file", md)
        self.assertIn("| die |", md)
        self.assertIn("series.csv single", md)
        with open(os.path.join(RES, "metrics.json")) as f:
            single = json.load(f)["variants"][0]["single"]
        sse_table = md[md.index("*SSE"):md.index("*MAE")]
        rows = {int(r[1]): r for r in (line.split("|") for line in sse_table.splitlines())
                if len(r) > 4 and r[1].strip().isdigit()}
        for x in single:  # recomputed from the series (Delta from the data, pitch inferred): poi_run's numbers
            self.assertAlmostEqual(float(rows[x["die"]][4]), x["sse_um"], delta=0.006, msg="die %d" % x["die"])
        self.assertIn("note: metrics.json not found", r.stderr)
        import scipy.io
        m = scipy.io.loadmat(os.path.join(out, "series.mat"))
        self.assertIn("z_true_m", m)
        self.assertFalse(any(k.startswith("full_") for k in m))

    def fails(self, args, *words):
        r = report(*args)
        self.assertEqual(r.returncode, 2, r.stdout + r.stderr)
        for w in words:
            self.assertIn(w, r.stderr)
        self.assertNotIn("Traceback", r.stderr)

    def test_missing_folder(self):
        missing = os.path.join(TMP, "no_such_results")
        self.fails([missing], missing, "does not exist")

    def test_folder_without_series_csv(self):
        empty = os.path.join(TMP, "empty_results")
        os.makedirs(empty, exist_ok=True)
        self.fails([empty], os.path.join(empty, "series.csv"), "not found")

    def test_bad_learning_folder(self):
        empty = os.path.join(TMP, "empty_learning")
        os.makedirs(empty, exist_ok=True)
        self.fails([RES, "--learning", empty, "--out", os.path.join(TMP, "x")],
                   os.path.join(empty, "learning_trials.csv"))

    def test_csv_lacking_columns(self):
        bad = os.path.join(TMP, "bad_csv")
        os.makedirs(bad, exist_ok=True)
        with open(os.path.join(bad, "series.csv"), "w") as f:
            f.write("t_s,die\n0,1\n")
        self.fails([bad], "series.csv", "z_true_m")


if __name__ == "__main__":
    summary_main.run()
