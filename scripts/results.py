#!/usr/bin/env python3
"""Reproduces the paper's experiments (Figs. 6, 7, 8) on the simulator, and the Intel log when
../shared/data is present, and writes docs/results.md with its figures in docs/results/.

    python3 scripts/results.py            # builds fsg-cli in release mode first

Every number on the page is read from the summary.json files the runs write; nothing is typed in.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "out" / "results"
DOCS = ROOT / "docs"
FIGS = DOCS / "results"
CLI = ROOT / "target" / "release" / "fsg-cli"
SCENARIOS = ["corridor-people", "poor-odometry-loop", "office-loops"]
MODES = ["paper", "baseline"]


def run(args):
    subprocess.run([str(CLI), *args], check=True, stdout=subprocess.DEVNULL)


def load(path):
    with open(path) as f:
        return json.load(f)


def svg_plot(series, title, ylabel, path):
    """A small line plot: series is [(label, colour, [(x, y)])]."""
    w, h, m = 640, 260, 45
    xs = [x for _, _, pts in series for x, _ in pts] or [0, 1]
    ys = [y for _, _, pts in series for _, y in pts] or [0, 1]
    x0, x1 = min(xs), max(xs) or 1
    y0, y1 = 0.0, max(max(ys), 1e-9) * 1.05
    sx = lambda x: m + (x - x0) / ((x1 - x0) or 1) * (w - 2 * m)
    sy = lambda y: h - m - (y - y0) / ((y1 - y0) or 1) * (h - 2 * m)
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}">',
           '<rect width="100%" height="100%" fill="white"/>',
           f'<text x="{m}" y="20" font-family="sans-serif" font-size="14">{title}</text>',
           f'<line x1="{m}" y1="{h-m}" x2="{w-m}" y2="{h-m}" stroke="black"/>',
           f'<line x1="{m}" y1="{m}" x2="{m}" y2="{h-m}" stroke="black"/>',
           f'<text x="{m}" y="{h-m+30}" font-family="sans-serif" font-size="11">EKF step (scan index {x0:.0f} to {x1:.0f})</text>',
           f'<text x="5" y="{m-8}" font-family="sans-serif" font-size="11">{ylabel} (max {y1:.3g})</text>']
    for i, (label, colour, pts) in enumerate(series):
        d = " ".join(f"{sx(x):.1f},{sy(y):.1f}" for x, y in pts)
        out.append(f'<polyline points="{d}" fill="none" stroke="{colour}" stroke-width="1.2"/>')
        out.append(f'<text x="{w-m-150}" y="{m+15*i}" fill="{colour}" font-family="sans-serif" font-size="12">{label}</text>')
    out.append("</svg>")
    path.write_text("\n".join(out))


def main():
    subprocess.run(["cargo", "build", "--release", "-q", "-p", "fsg-cli"], check=True, cwd=ROOT)
    FIGS.mkdir(parents=True, exist_ok=True)
    rows = []
    for sc in SCENARIOS:
        for mode in MODES:
            d = OUT / f"{sc}-{mode}"
            run(["demo", "--scenario", sc, "--mode", mode, "--out", str(d)])
            (FIGS / f"{sc}-{mode}.svg").write_text((d / "map.svg").read_text())
            s = load(d / "summary.json")
            steps = load(d / "ekf_steps.json")
            times = load(d / "timing.json")["estimation_time_s"]
            rows.append((sc, mode, s, steps, times))
        series_ratio, series_time = [], []
        for (s_name, mode, s, steps, times) in rows[-2:]:
            colour = "green" if mode == "paper" else "red"
            series_ratio.append((mode, colour, [(e["scan"], e["matching_ratio"]) for e in steps]))
            series_time.append((mode, colour, [(e["scan"], t * 1e3) for e, t in zip(steps, times)]))
        svg_plot(series_ratio, f"{sc}: matching ratio per EKF step (Fig. 8A)", "matched/observed", FIGS / f"{sc}-matching.svg")
        svg_plot(series_time, f"{sc}: estimation time per EKF step (Fig. 8B)", "ms", FIGS / f"{sc}-time.svg")

    lines = ["# Results", "",
             "Written by `python3 scripts/results.py` from the runs' `summary.json` files. "
             "The simulator knows the truth; \"off walls\" counts final map segments whose centre is more "
             "than 0.25 m from every true wall or not parallel to it (10°), i.e. spurious or multiplied "
             "segments; \"dyn. obs.\" counts observed segments made mostly of points on people or mixed pixels.", "",
             "| scenario | system | scans | map segments | off walls | dyn. obs. / observed | matching ratio | traj. RMS (m) | odometry RMS (m) | heading RMS (deg) |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for sc, mode, s, _, _ in rows:
        t = s["truth"]
        lines.append(
            f"| {sc} | {mode} | {s['scans']} | {s['map_segments']} | {t['map_segments_off_walls']} | "
            f"{t['observed_segments_mostly_dynamic_or_mixed']} / {t['observed_segments']} | {s['mean_matching_ratio']:.3f} | "
            f"{t['trajectory_error']['rms_translation_m']:.3f} | {t['odometry_error']['rms_translation_m']:.3f} | "
            f"{t['trajectory_error']['rms_rotation_deg']:.2f} |")
    lines += [""]
    for sc in SCENARIOS:
        lines += [f"## {sc}", "",
                  f"Paper's system (FSG + WLSM): ![{sc} paper](results/{sc}-paper.svg)", "",
                  f"Baseline (split-and-merge + wheel odometry): ![{sc} baseline](results/{sc}-baseline.svg)", "",
                  f"![matching ratio](results/{sc}-matching.svg)", "",
                  f"![estimation time](results/{sc}-time.svg)", ""]

    lines += ["## The hierarchical system on the simulator", "",
              "fsg-cli's default system (`PipelineConfig::hierarchical`): the paper's system in local maps of 2 m under a "
              "pose graph with loop closing. Final (smoothed) trajectory against the truth, seed 1.", "",
              "| scenario | local maps | loop edges | RMS translation (m) | paper, one map (m) |", "|---|---|---|---|---|"]
    for sc in SCENARIOS:
        d = OUT / f"{sc}-hierarchical"
        run(["demo", "--scenario", sc, "--mode", "hierarchical", "--out", str(d)])
        s = load(d / "summary.json")
        single = load(OUT / f"{sc}-paper" / "summary.json")
        lines.append(f"| {sc} | {s['local_maps']['maps']} | {s['local_maps']['loop_edges']} | "
                     f"{s['truth']['trajectory_error']['rms_translation_m']:.3f} | "
                     f"{single['truth']['trajectory_error']['rms_translation_m']:.3f} |")
    lines.append("")

    intel = ROOT.parent / "shared" / "data" / "intel" / "intel.clf.bz2"
    if intel.exists():
        lines += ["## Intel Research Lab (real data)", "",
                  "Relation errors of Kümmerle et al. 2009 over all 2,984 relations (mean ± std).", "",
                  "| run | translation (m) | rotation (deg) |", "|---|---|---|"]
        for name, extra in [("hierarchical (default), with odometry", []),
                            ("hierarchical, lidar-only", ["--lidar-only"]),
                            ("paper (one EKF map), with odometry", ["--mode", "paper"]),
                            ("paper (one EKF map), lidar-only", ["--mode", "paper", "--lidar-only"]),
                            ("baseline", ["--mode", "baseline"])]:
            d = OUT / ("intel-" + "".join(c if c.isalnum() else "-" for c in name))
            run(["replay", str(intel), "--out", str(d), "--quiet", *extra])
            s = load(d / "summary.json")
            r = s["relations"]["estimate"]
            lines.append(f"| {name} | {r['translation_m']['mean']:.3f} ± {r['translation_m']['std']:.3f} | "
                         f"{r['rotation_deg']['mean']:.2f} ± {r['rotation_deg']['std']:.2f} |")
            odo = s["relations"]["odometry"]
        if odo["relations"]:
            lines.append(f"| raw odometry | {odo['translation_m']['mean']:.3f} ± {odo['translation_m']['std']:.3f} | "
                         f"{odo['rotation_deg']['mean']:.2f} ± {odo['rotation_deg']['std']:.2f} |")
        lines += ["| published: graph mapping | 0.031 ± 0.026 | 1.3 ± 4.7 |",
                  "| published: Cartographer | 0.0229 ± 0.0239 | 0.453 ± 1.335 |",
                  "| published: RBPF | about 0.070 | |",
                  "| published: scan matching | about 0.220 | |", ""]
    else:
        lines += ["The Intel log was not found beside the repository (../shared/data/intel): skipped.", ""]
    lines += ["## Reading these results", "",
              "* The paper's Fig. 6 claim holds when \"dyn. obs.\" is 0 for the paper's system and not for the baseline: "
              "with the FSG no observed (hence no map) segment comes from people or mixed pixels.",
              "* Figs. 7–8 (poor odometry): compare matching ratio, map segments and trajectory error of the two systems on "
              "`poor-odometry-loop`; `tests/tests/pipeline_paper_claims.rs` asserts them.",
              "* Where the wheel odometry is good (`corridor-people`), both systems stay within centimetres. Single "
              "scan-matching jumps would freeze into the map as duplicated walls along the corridor; the keyframe "
              "alternative odometry's jump gate ([wlsm.md](wlsm.md)) and the EKF's prediction-fault test "
              "([ekf.md](ekf.md)) keep them out.",
              "* The Monte Carlo NEES of the pose over whole `poor-odometry-loop` runs is asserted by "
              "`tests/tests/pipeline_nees.rs`: inside its 95 % bounds for the paper's system, far outside for the baseline "
              "(figures in [ekf.md](ekf.md)).",
              "* The baseline keeps the paper's EKF (no prediction-fault test): with the test, the baseline also re-localises "
              "on `poor-odometry-loop`, and the paper's Figs. 7–8 comparison of front ends would no longer be the paper's.",
              "* Intel: one EKF map of the whole lab is not consistent (bent walls, rotated duplicates; [ekf.md](ekf.md)) and is "
              "worse than its own scan-matching odometry ([wlsm.md](wlsm.md)). The hierarchical system (fsg-cli's default: the "
              "paper's EKF in local maps of 2 m under a pose graph, loops found by matching the maps' clouds and confirmed "
              "pairwise) is better than the published RBPF figure and near graph mapping's. Lidar-only it is an order "
              "of magnitude worse: the scan matcher's recoveries without a wheel guess ([wlsm.md](wlsm.md), "
              "\"Lidar-only: the guess and the recovery\") still leave errors that some loops cannot reconcile.", ""]
    (DOCS / "results.md").write_text("\n".join(lines))
    print(f"wrote {DOCS / 'results.md'}")


if __name__ == "__main__":
    sys.exit(main())
