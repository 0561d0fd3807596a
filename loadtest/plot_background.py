#!/usr/bin/env python3
"""Latency percentiles against background load, from `fitroom loadtest --json` reports.

Plots p50, p99, p99.9 and max of capture → per-frame result (and of the window's last
capture → parameters) against each report's `--background-load` thread count, and prints
the same figures as a Markdown table. Reports made with `--scheduling on` are drawn
dashed beside the solid lines of those without (the report's `settings.scheduling`; a
report from before it counts as "off"). Not part of the build or CI. Needs matplotlib.

    for n in 0 1 2 3; do
      target/release/fitroom loadtest --duration 120s --background-load $n --json lt_n$n.json
      target/release/fitroom loadtest --duration 120s --background-load $n --scheduling on \
        --json lt_n${n}_sched.json
    done
    python3 loadtest/plot_background.py lt_n*.json --out latency_vs_background.png
"""

import argparse
import json
import pathlib

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

HOPS = [
    ("capture_to_measured", "capture → per-frame result"),
    ("window_last_capture_to_parameters_emitted", "window's last capture → parameters"),
]
PERCENTILES = [("p50_us", "p50"), ("p99_us", "p99"), ("p999_us", "p99.9"), ("max_us", "max")]


def load(paths):
    runs = []
    for path in paths:
        report = json.loads(pathlib.Path(path).read_text())
        hops = {h["hop"]: h for h in report["latency"]}
        runs.append((report["settings"]["background"]["threads"], report, hops))
    runs.sort(key=lambda r: (scheduling(r[1]) != "off", r[0]))
    return runs


def scheduling(report) -> str:
    return report["settings"].get("scheduling", "off")


def dropped(frames) -> int:
    return sum(v for k, v in frames.items() if k.startswith("dropped_"))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("reports", nargs="+")
    parser.add_argument("--out", type=pathlib.Path, required=True)
    args = parser.parse_args()
    runs = load(args.reports)

    print("| background threads | scheduling | load average (start → end) | frames | dropped | "
          + " | ".join(f"{label} p50 / p99 / p99.9 / max" for _, label in HOPS) + " |")
    print("|---" * (5 + len(HOPS)) + "|")
    for threads, report, hops in runs:
        s = report["settings"]
        cells = []
        for key, _ in HOPS:
            h = hops.get(key)
            cells.append("–" if h is None else " / ".join(
                f"{h[p] / 1000:.2f}" for p, _ in PERCENTILES))
        print(f"| {threads} | {scheduling(report)} | {s['load_average_start']} → {s['load_average_end']} "
              f"| {report['frames']['offered']} | {dropped(report['frames'])} | "
              + " | ".join(cells) + " |")

    fig, axes = plt.subplots(1, len(HOPS), figsize=(6 * len(HOPS), 4.2), sharey=False)
    groups = sorted({scheduling(r) for _, r, _ in runs}, key=lambda g: g != "off")
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, (key, label) in zip(axes, HOPS):
        ticks = set()
        for g, group in enumerate(groups):
            chosen = [(t, hops) for t, r, hops in runs if scheduling(r) == group and key in hops]
            xs = [t for t, _ in chosen]
            ticks.update(xs)
            for i, (p, name) in enumerate(PERCENTILES):
                ys = [hops[key][p] / 1000 for _, hops in chosen]
                tag = "no scheduling" if group == "off" else "scheduling on"
                ax.plot(xs, ys, marker="o", color=colours[i % len(colours)],
                        linestyle="-" if g == 0 else "--", label=f"{name}, {tag}")
        ax.set_yscale("log")
        ax.set_xticks(sorted(ticks))
        ax.set_xlabel("background threads (--background-load)")
        ax.set_ylabel("latency, ms (log)")
        ax.set_title(label)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize="small")
    first = runs[0][1]["settings"]
    durations = " / ".join(sorted({f"{r['settings']['duration_s']:.0f}" for _, r, _ in runs},
                                  key=float))
    fig.suptitle(f"fitroom loadtest, {first['preset']} {first['target_rate']} fps "
                 f"{first['delivery']}, {durations} s per run, shared 2-core VM")
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)


if __name__ == "__main__":
    main()
