"""Reports of the analyses: Markdown tables, CSV files and PNG plots.

Plots use matplotlib's Agg backend (no display needed). Nothing here
overwrites a file silently: writers go through ``prepare_output_dir``, which
refuses a non-empty folder unless ``force`` is given.
"""
from __future__ import annotations

import csv
import json
import math
import os

import numpy as np

from ..core.files import atomic_write
from ..core.jsonutil import to_jsonable
from ..core.text import csv_cell
from .maps import agg_pyplot

# The paper's results (the paper's tables) printed beside ours.
PAPER_SIM_TABLE = {
    # method name in the bench: (time mean, time sd, error mean, error sd)
    "rssi_ideal": (222.0, 48.0, 13.5, 8.1),
    "gyrocopter_continuous": (297.0, 54.0, 16.0, 11.8),
    "dual_antenna": (304.0, 54.0, 12.8, 9.0),
    "rotation_for_bearing": (695.0, 114.0, 52.3, 37.0),
}
PAPER_ROTATION_TABLE = {40.0: (248.0, 17.0, 10.2, 6.8), 75.0: (238.0, 11.0, 11.3, 7.5)}
PAPER_CRLB = {"optimum_deg_per_sample": 75.0, "dual_crossing_deg_per_sample": 20.0}


def prepare_output_dir(path, force=False, allow="force=True"):
    """Create `path`; refuse a folder that already holds files unless force.

    ``allow`` is the caller's own way to permit it, quoted in the error
    (the CLIs pass their ``--force``)."""
    if os.path.exists(path) and not os.path.isdir(path):
        raise ValueError(f"output folder {path} is an existing file")
    if os.path.isdir(path) and os.listdir(path) and not force:
        raise ValueError(f"output folder {path} is not empty; refusing to overwrite its files "
                         f"(use {allow} or another folder)")
    os.makedirs(path, exist_ok=True)
    return path


def write_json(path, obj):
    with atomic_write(path, "w") as f:
        json.dump(to_jsonable(obj), f, indent=1)
    return path


def write_csv(path, header, rows):
    with atomic_write(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        for r in rows:
            w.writerow(["" if (isinstance(v, float) and not math.isfinite(v)) or v is None
                        else csv_cell(v) for v in r])
    return path


def markdown_table(header, rows):
    """A GitHub-flavoured Markdown table."""
    def cell(v):
        return "" if v is None else str(v)
    lines = ["| " + " | ".join(header) + " |",
             "| " + " | ".join("---" for _ in header) + " |"]
    lines += ["| " + " | ".join(cell(v) for v in r) + " |" for r in rows]
    return "\n".join(lines)


def parse_markdown_table(text):
    """Rows (dicts by header) of the first Markdown table in `text`."""
    lines = [ln.strip() for ln in text.splitlines()]
    start = next(i for i, ln in enumerate(lines) if ln.startswith("|"))
    header = [c.strip() for c in lines[start].strip("|").split("|")]
    rows = []
    for ln in lines[start + 2:]:
        if not ln.startswith("|"):
            break
        cells = [c.strip() for c in ln.strip("|").split("|")]
        if len(cells) != len(header):
            raise ValueError(f"malformed Markdown table row: {ln}")
        rows.append(dict(zip(header, cells)))
    return rows


def mean_sd(mean, sd, digits=1):
    if mean is None or not np.isfinite(mean):
        return "-"
    if sd is None or not np.isfinite(sd):
        return f"{mean:.{digits}f}"
    return f"{mean:.{digits}f} +- {sd:.{digits}f}"


def _quiet_plot(fn):
    """Cells without data are NaN; matplotlib warns about all-NaN series,
    which is expected here (e.g. a method that never completed)."""
    import functools
    import warnings

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            warnings.simplefilter("ignore", RuntimeWarning)
            return fn(*args, **kwargs)
    return wrapper


# --- CRLB ----------------------------------------------------------------

@_quiet_plot
def plot_crlb_steady(study, path):
    """Steady-state det(CRLB) against rotation per sample, with the
    dual-antenna level (paper Fig. CRLB_result (b))."""
    plt = agg_pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.2))
    deg, val = np.array(study["curve"], dtype=float).T
    ax.semilogy(deg, val, label=f"GyroCopter, {study['setup']['differencing']} differencing")
    for key in ("curve_paper", "curve_exact", "curve_offset_walk"):
        if key in study:
            d2, v2 = np.array(study[key], dtype=float).T
            ax.semilogy(d2, v2, ":", label=f"GyroCopter, {key[6:]} differencing")
    ax.axhline(study["dual_det_crlb"], color="k", ls="--", label="dual antenna (PAOA)")
    ax.axvline(study["optimum_deg_per_sample"], color="g", lw=0.8,
               label=f"optimum {study['optimum_deg_per_sample']:.1f} deg/sample")
    if study.get("dual_crossing_deg_per_sample") is not None:
        ax.axvline(study["dual_crossing_deg_per_sample"], color="r", lw=0.8,
                   label=f"beats dual above {study['dual_crossing_deg_per_sample']:.1f} deg")
    ax.set_xlabel("rotation per sample (deg)")
    ax.set_ylabel(f"det(CRLB) after {study['n_steady_samples']} samples (m^4)")
    ax.set_xlim(0, 360)
    ax.set_title(f"CRLB vs rotation, {os.path.basename(study['pattern'])}, null {study['null_handling']['mode']}"
                 f" at -{study['null_handling']['floor_db_below_peak']:g} dB")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


@_quiet_plot
def plot_crlb_time(study, path):
    """det(CRLB) over time for the chosen rotation speeds (paper Fig.
    CRLB_result (a))."""
    plt = agg_pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.2))
    dt = study["setup"]["sample_period_s"]
    for speed, values in study["time_curves"].items():
        v = np.array([np.inf if x is None else x for x in values], dtype=float)
        t = np.arange(v.size) * dt
        finite = np.isfinite(v)
        label = f"{float(speed):g} deg/s"
        if not finite.any():
            label += " (no finite bound)"
        ax.semilogy(t[finite], v[finite], label=label)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("det(CRLB) (m^4)")
    ax.set_title(f"CRLB over time, {os.path.basename(study['pattern'])}")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def crlb_markdown(study):
    """Summary of a CRLB study with the paper's figures beside it."""
    nh = study["null_handling"]
    cross = study["dual_crossing_deg_per_sample"]
    rows = [
        ["optimum rotation (deg per sample)", f"{study['optimum_deg_per_sample']:.1f}",
         f"{PAPER_CRLB['optimum_deg_per_sample']:g}"],
        ["gyration beats dual antenna above (deg per sample)",
         "never" if cross is None else f"{cross:.1f}",
         f"{PAPER_CRLB['dual_crossing_deg_per_sample']:g}"],
        ["det(CRLB) at the optimum (m^4)", f"{study['optimum_det_crlb']:.3g}", ""],
        ["det(CRLB) dual antenna (m^4)", f"{study['dual_det_crlb']:.3g}", ""],
    ]
    text = [f"# CRLB rotation-speed study: {study['pattern']}", "",
            markdown_table(["quantity", "this run", "paper"], rows), "",
            f"Null handling: {nh['mode']}, floor {nh['floor_db_below_peak']:g} dB below "
            f"the peak; the pattern's deepest null is {nh['pattern_min_db_below_peak']:.1f} dB "
            f"below the peak and {100 * nh['fraction_of_bearings_below_floor']:.1f}% of "
            "bearings are below the floor.", "",
            "Setup: " + ", ".join(f"{k} = {v}" for k, v in study["setup"].items()), ""]
    return "\n".join(text)


def write_crlb_report(study, out_dir, plots=True):
    """crlb.json, crlb_curve.csv, crlb_time.csv, crlb.md and the PNG plots."""
    files = {"json": write_json(os.path.join(out_dir, "crlb.json"), study)}
    others = [k for k in ("curve_paper", "curve_exact", "curve_offset_walk") if k in study]
    rows = [[d, c] + [study[k][i][1] for k in others]
            for i, (d, c) in enumerate(study["curve"])]
    files["curve_csv"] = write_csv(os.path.join(out_dir, "crlb_curve.csv"),
                                   ["deg_per_sample", "det_crlb"]
                                   + ["det_crlb_" + k[6:] for k in others], rows)
    speeds = list(study["time_curves"])
    n = len(study["time_curves"][speeds[0]]) if speeds else 0
    dt = study["setup"]["sample_period_s"]
    trows = [[i * dt] + [study["time_curves"][s][i] for s in speeds] for i in range(n)]
    files["time_csv"] = write_csv(os.path.join(out_dir, "crlb_time.csv"),
                                  ["time_s"] + [f"det_crlb_{float(s):g}deg_s" for s in speeds], trows)
    md = os.path.join(out_dir, "crlb.md")
    with open(md, "w") as f:
        f.write(crlb_markdown(study))
    files["markdown"] = md
    if plots:
        files["steady_png"] = plot_crlb_steady(study, os.path.join(out_dir, "crlb_steady.png"))
        files["time_png"] = plot_crlb_time(study, os.path.join(out_dir, "crlb_time.png"))
    return files


# --- Monte Carlo bench -------------------------------------------------------

TABLE_HEADER = ["method", "runs", "time (s)", "error (m)", "completion", "NEES mean",
                "NEES < 5.99", "detection", "paper time (s)", "paper error (m)",
                "error p95 (m)", "error at end (m)", "NEES > 13.8"]
PARETO_HEADER = ["method", "N_th (m^4)", "runs", "time (s)", "error (m)", "completion",
                 "error p95 (m)", "error at end (m)", "NEES mean", "NEES > 13.8"]


def _pct(v):
    return "-" if v is None else f"{100.0 * v:.0f}%"


def _num(v, fmt="{:.2f}"):
    return "-" if v is None else fmt.format(v)


def bench_table_rows(summary):
    rows = []
    for name, s in summary["methods"].items():
        paper = PAPER_SIM_TABLE.get(name)
        rows.append([name, s["runs"], mean_sd(s["time_mean_s"], s["time_sd_s"], 0),
                     mean_sd(s["error_mean_m"], s["error_sd_m"], 1), _pct(s["completion_rate"]),
                     _num(s["nees_mean"]), _pct(s["nees_within_95"]), _pct(s["detection_rate"]),
                     "" if paper is None else mean_sd(paper[0], paper[1], 0),
                     "" if paper is None else mean_sd(paper[2], paper[3], 1),
                     _num(s.get("error_p95_m"), "{:.1f}"), _num(s.get("error_end_mean_m"), "{:.1f}"),
                     _pct1(s.get("frac_nees_gt_13_8"))])
    return rows


def _pct1(v):
    return "-" if v is None else f"{100.0 * v:.1f}%"


def pareto_rows(summary):
    return [[p["method"], f"{p['localized_det_m4']:g}", p["runs"],
             mean_sd(p["time_mean_s"], p.get("time_sd_s"), 0),
             mean_sd(p["error_mean_m"], p.get("error_sd_m"), 1), _pct(p["completion_rate"]),
             _num(p.get("error_p95_m"), "{:.1f}"), _num(p.get("error_end_mean_m"), "{:.1f}"),
             _num(p.get("nees_mean")), _pct1(p.get("frac_nees_gt_13_8"))]
            for p in summary.get("pareto", [])]


def bench_markdown(summary):
    cfg = summary["config"]
    lines = ["# Monte Carlo bench", "",
             f"{cfg['sets']} ground-truth sets x {cfg['runs']} runs per method "
             f"(paired seeds, base seed {cfg['seed']}), scenario `{cfg['scenario']}`, "
             f"max {cfg['max_time_s']:g} s per mission; {summary['n_tasks']} missions in "
             f"{summary['wall_s']:.0f} s wall.", "",
             "## Methods (paper table: time to localize all tags, error at localization)", "",
             markdown_table(TABLE_HEADER, bench_table_rows(summary)), "",
             "Time: mean +- sd over the runs that localized every tag (completion); "
             "error: every localized tag, pooled. NEES: 2 degrees of freedom, 2 when the "
             "covariance is consistent; `NEES < 5.99` the fraction inside the 95% bound.", ""]
    if summary.get("pareto"):
        lines += ["## Pareto view (localization threshold sweep)", "",
                  markdown_table(PARETO_HEADER, pareto_rows(summary)), "",
                  "The paper's GyroCopter row (N_th = 2e4 m^4): 297 +- 54 s, 16.0 +- 11.8 m.", ""]
    if summary.get("targets"):
        lines += ["## Targets (issue 15)", "",
                  markdown_table(["target", "measured", "wanted", "met"],
                                 [[k, json.dumps(to_jsonable(v["value"])), v["target"],
                                   "yes" if v["met"] else "no"]
                                  for k, v in summary["targets"].items()]), ""]
    if summary.get("mobility"):
        lines += ["## Mobility sweep (sigma_Q per second)", "",
                  markdown_table(["sigma_Q (m)", "method", "runs", "time (s)", "error (m)",
                                  "completion"],
                                 [[f"{r['sigma_q_m']:g}", r["method"], r["runs"],
                                   mean_sd(r["time_mean_s"], r["time_sd_s"], 0),
                                   mean_sd(r["error_mean_m"], r["error_sd_m"], 1),
                                   _pct(r["completion_rate"])] for r in summary["mobility"]]), ""]
    if summary.get("rotation"):
        rows = []
        for r in summary["rotation"]:
            paper = PAPER_ROTATION_TABLE.get(float(r["yaw_rate_deg_s"]))
            rows.append([f"{r['yaw_rate_deg_s']:g}", r["runs"],
                         mean_sd(r["time_mean_s"], r["time_sd_s"], 0),
                         mean_sd(r["error_mean_m"], r["error_sd_m"], 1),
                         _pct(r["completion_rate"]),
                         "" if paper is None else mean_sd(paper[0], paper[1], 0),
                         "" if paper is None else mean_sd(paper[2], paper[3], 1)])
        scen = cfg.get("rotation_scenario") or cfg["scenario"]
        lines += [f"## Rotation speed ({cfg['rotation_method']}, scenario `{scen}`)", "",
                  markdown_table(["yaw rate (deg/s)", "runs", "time (s)", "error (m)",
                                  "completion", "paper time (s)", "paper error (m)"], rows), "",
                  "The paper's rotation table used 4 sources, 100 runs per speed.", ""]
    return "\n".join(lines)


def bench_csv_rows(summary):
    keys = ["time_mean_s", "time_sd_s", "error_mean_m", "error_sd_m", "completion_rate",
            "nees_mean", "nees_median", "nees_within_95", "detection_rate",
            "tags_localized_rate", "time_censored_mean_s"]
    mob = [[r["sigma_q_m"], r["method"], r["runs"]] + [r[k] for k in keys]
           for r in summary.get("mobility", [])]
    rot = [[r["yaw_rate_deg_s"], r["method"], r["runs"]] + [r[k] for k in keys]
           + list(PAPER_ROTATION_TABLE.get(float(r["yaw_rate_deg_s"]), (None,) * 4))
           for r in summary.get("rotation", [])]
    table_keys = keys + ["error_p95_m", "error_end_mean_m", "frac_nees_gt_13_8",
                         "decision_ms_p95"]
    table = [[name, s["runs"]] + [s.get(k) for k in table_keys]
             + list(PAPER_SIM_TABLE.get(name, (None,) * 4))
             for name, s in summary["methods"].items()]
    paper_cols = ["paper_time_mean_s", "paper_time_sd_s", "paper_error_mean_m",
                  "paper_error_sd_m"]
    return (["method", "runs"] + table_keys + paper_cols, table,
            ["sigma_q_m", "method", "runs"] + keys, mob,
            ["yaw_rate_deg_s", "method", "runs"] + keys + paper_cols, rot)


@_quiet_plot
def plot_bench_table(summary, path):
    """Time and error per method, ours beside the paper's."""
    plt = agg_pyplot()
    names = list(summary["methods"])
    x = np.arange(len(names))
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for ax, (mk, sk, pi, label) in zip(axes, [("time_mean_s", "time_sd_s", 0, "time to localize all (s)"),
                                              ("error_mean_m", "error_sd_m", 2, "error (m)")]):
        ours = [summary["methods"][n][mk] or np.nan for n in names]
        sd = [summary["methods"][n][sk] or 0.0 for n in names]
        paper = [PAPER_SIM_TABLE[n][pi] if n in PAPER_SIM_TABLE else np.nan for n in names]
        psd = [PAPER_SIM_TABLE[n][pi + 1] if n in PAPER_SIM_TABLE else 0.0 for n in names]
        ax.bar(x - 0.2, ours, 0.4, yerr=sd, label="this project", capsize=3)
        ax.bar(x + 0.2, paper, 0.4, yerr=psd, label="paper", capsize=3, alpha=0.6)
        ax.set_xticks(x)
        ax.set_xticklabels(names, rotation=35, ha="right", fontsize=8)
        ax.set_ylabel(label)
        if mk == "error_mean_m":
            ax.set_yscale("log")          # failed methods' errors are 10-100x the rest
        ax.grid(True, axis="y", alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(f"{summary['runs_per_method']} paired runs per method")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


@_quiet_plot
def plot_bench_mobility(summary, path):
    """Time and error against sigma_Q per method (paper Fig. var_WD_result)."""
    plt = agg_pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    methods = sorted({r["method"] for r in summary["mobility"]})
    for m in methods:
        rows = sorted((r for r in summary["mobility"] if r["method"] == m),
                      key=lambda r: r["sigma_q_m"])
        s = [r["sigma_q_m"] for r in rows]
        for ax, mk, sk in ((axes[0], "time_mean_s", "time_sd_s"),
                           (axes[1], "error_mean_m", "error_sd_m")):
            y = np.array([np.nan if r[mk] is None else r[mk] for r in rows])
            e = np.array([0.0 if r[sk] is None else r[sk] for r in rows])
            ax.errorbar(s, y, yerr=e, marker="o", capsize=3, label=m)
    axes[0].set_ylabel("time to localize all (s)")
    axes[1].set_ylabel("error (m)")
    axes[1].set_yscale("log")
    for ax in axes:
        ax.set_xlabel("sigma_Q (m per s)")
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


@_quiet_plot
def plot_bench_rotation(summary, path):
    """Time and error against the gyration rate."""
    plt = agg_pyplot()
    rows = sorted(summary["rotation"], key=lambda r: r["yaw_rate_deg_s"])
    s = [r["yaw_rate_deg_s"] for r in rows]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for ax, mk, sk, pi, label in ((axes[0], "time_mean_s", "time_sd_s", 0, "time to localize all (s)"),
                                  (axes[1], "error_mean_m", "error_sd_m", 2, "error (m)")):
        y = [np.nan if r[mk] is None else r[mk] for r in rows]
        e = [0.0 if r[sk] is None else r[sk] for r in rows]
        ax.errorbar(s, y, yerr=e, marker="o", capsize=3, label="this project")
        ps = sorted(PAPER_ROTATION_TABLE)
        ax.errorbar(ps, [PAPER_ROTATION_TABLE[p][pi] for p in ps],
                    yerr=[PAPER_ROTATION_TABLE[p][pi + 1] for p in ps], fmt="s", capsize=3,
                    label="paper (4 sources)")
        ax.set_xlabel("yaw rate (deg/s)")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def pareto_csv_rows(summary):
    keys = ["time_mean_s", "time_sd_s", "error_mean_m", "error_sd_m", "completion_rate",
            "error_p95_m", "error_end_mean_m", "nees_mean", "frac_nees_gt_13_8"]
    return (["method", "localized_det_m4", "runs"] + keys,
            [[p["method"], p["localized_det_m4"], p["runs"]] + [p.get(k) for k in keys]
             for p in summary.get("pareto", [])])


@_quiet_plot
def plot_bench_pareto(summary, path):
    """Time to localize all tags against the error at localization, one line per method
    through its localization thresholds, the paper's GyroCopter row marked."""
    plt = agg_pyplot()
    fig, ax = plt.subplots(figsize=(7, 5))
    for i, m in enumerate(sorted({p["method"] for p in summary["pareto"]})):
        pts = sorted((p for p in summary["pareto"] if p["method"] == m),
                     key=lambda p: -p["localized_det_m4"])
        x = [np.nan if p["time_mean_s"] is None else p["time_mean_s"] for p in pts]
        y = [np.nan if p["error_mean_m"] is None else p["error_mean_m"] for p in pts]
        ax.plot(x, y, "o-", color=f"C{i}", label=m)
        for p, xi, yi in zip(pts, x, y):
            done = "" if p["completion_rate"] == 1.0 else f", {100 * (p['completion_rate'] or 0):.0f}% done"
            ax.annotate(f"{p['localized_det_m4']:g}{done}", (xi, yi), fontsize=7,
                        textcoords="offset points", xytext=(4, 4))
    t, _, e, _ = PAPER_SIM_TABLE["gyrocopter_continuous"]
    ax.plot([t], [e], "k*", ms=14, label=f"paper GyroCopter ({t:g} s, {e:g} m)")
    ax.axvline(t, color="k", lw=0.5, ls=":")
    ax.axhline(e, color="k", lw=0.5, ls=":")
    ax.set_xlabel("time to localize all tags (s, mean of completed runs)")
    ax.set_ylabel("error at localization (m, mean)")
    ax.set_title("Pareto view: the localization threshold N_th (m^4) swept")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_bench_report(summary, results, out_dir, plots=True):
    """bench.md, bench.json, bench_*.csv, runs.jsonl and the PNG plots."""
    files = {"json": write_json(os.path.join(out_dir, "bench.json"), summary)}
    md = os.path.join(out_dir, "bench.md")
    with open(md, "w") as f:
        f.write(bench_markdown(summary))
    files["markdown"] = md
    th, tr, mh, mr, rh, rr = bench_csv_rows(summary)
    files["table_csv"] = write_csv(os.path.join(out_dir, "bench_table.csv"), th, tr)
    if mr:
        files["mobility_csv"] = write_csv(os.path.join(out_dir, "bench_mobility.csv"), mh, mr)
    if rr:
        files["rotation_csv"] = write_csv(os.path.join(out_dir, "bench_rotation.csv"), rh, rr)
    if summary.get("pareto"):
        files["pareto_csv"] = write_csv(os.path.join(out_dir, "bench_pareto.csv"),
                                        *pareto_csv_rows(summary))
    runs = os.path.join(out_dir, "runs.jsonl")
    with open(runs, "w") as f:
        for r in results:
            f.write(json.dumps(to_jsonable(r)) + "\n")
    files["runs"] = runs
    if plots:
        files["table_png"] = plot_bench_table(summary, os.path.join(out_dir, "bench_table.png"))
        if mr:
            files["mobility_png"] = plot_bench_mobility(summary, os.path.join(out_dir, "bench_mobility.png"))
        if rr:
            files["rotation_png"] = plot_bench_rotation(summary, os.path.join(out_dir, "bench_rotation.png"))
        if summary.get("pareto"):
            files["pareto_png"] = plot_bench_pareto(summary, os.path.join(out_dir, "bench_pareto.png"))
    return files


# --- the scenario suite (gyrocopter bench --suite) ----------------------------------

SUITE_HEADER = ["scenario", "method", "runs", "completion", "time (s)", "error loc (m)",
                "error end (m)", "max error (m)", "NEES", "NEES > 13.8", "cov95 loc",
                "cov95 end", "suspect", "detection"]


def suite_rows(summary):
    """One row per scenario and method of a suite summary (montecarlo.run_suite)."""
    rows = []
    for scenario, methods in summary["suite"].items():
        for method, s in methods.items():
            rows.append([scenario, method, s["runs"], _pct(s["completion_rate"]),
                         mean_sd(s["time_mean_s"], s["time_se_s"], 0),
                         mean_sd(s["error_mean_m"], s["error_se_m"], 1),
                         mean_sd(s["error_end_mean_m"], s["error_end_se_m"], 1),
                         _num(s["error_max_m"], "{:.0f}"), _num(s["nees_mean"]),
                         _pct1(s["frac_nees_gt_13_8"]), _pct(s["coverage95_at_localization"]),
                         _pct(s["coverage95_at_end"]), _pct(s["suspect_rate"]),
                         _pct(s["detection_rate"])])
    return rows


def suite_markdown(summary):
    cfg = summary["config"]
    return "\n".join([
        "# Scenario suite", "",
        f"{len(cfg['scenarios'])} scenarios x {cfg['sets']} paired pulse-level seeds of "
        f"{', '.join(cfg['methods'])}, {cfg['iq_sets']} IQ-level seed(s) of "
        f"{', '.join(cfg['iq_methods']) or '-'} (base seed {cfg['seed']}); "
        f"{summary['n_tasks']} missions in {summary['wall_s']:.0f} s wall.", "",
        markdown_table(SUITE_HEADER, suite_rows(summary)), "",
        "Completion: runs whose every tag is LOCALIZED at the end (suspect is not). Time: "
        "mean +- standard error over complete runs. Error loc, NEES, NEES > 13.8, cov95 loc: "
        "every tag localized during the mission, at its localization; error end, cov95 end: "
        "tags LOCALIZED at the end against the truth at the end, the covariance grown by the "
        "tracker's random walk to that time. cov95: fraction inside the 95 % ellipse.", ""])


def suite_csv_rows(summary):
    from .montecarlo import SUITE_METRICS
    keys = list(SUITE_METRICS) + ["time_se_s", "error_se_m", "error_end_se_m", "error_max_m",
                                  "detection_rate", "tags", "tags_localized", "runs"]
    rows = [[scenario, method] + [s.get(k) for k in keys]
            for scenario, methods in summary["suite"].items() for method, s in methods.items()]
    return ["scenario", "method"] + keys, rows


def write_suite_report(summary, results, out_dir, plots=True):
    """suite.md, suite.json, suite_table.csv, suite_runs.jsonl and one map panel per
    scenario (mission.suite.write_suite_panels, passed in by the caller as
    ``plots``: a callable (results, out_dir) -> paths, or False)."""
    files = {"json": write_json(os.path.join(out_dir, "suite.json"), summary)}
    md = os.path.join(out_dir, "suite.md")
    with open(md, "w") as f:
        f.write(suite_markdown(summary))
    files["markdown"] = md
    files["table_csv"] = write_csv(os.path.join(out_dir, "suite_table.csv"),
                                   *suite_csv_rows(summary))
    runs = os.path.join(out_dir, "suite_runs.jsonl")
    with open(runs, "w") as f:
        for r in results:
            f.write(json.dumps(to_jsonable({k: v for k, v in r.items() if k != "panel"})) + "\n")
    files["runs"] = runs
    if plots:
        files["panels"] = plots(results, out_dir)
    return files
