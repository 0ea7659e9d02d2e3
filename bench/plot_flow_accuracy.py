#!/usr/bin/python3
"""Plots docs/flow/flow_accuracy.csv: myocardium end-point error vs ms per phase pair,
one panel per phantom scene, our settings grid, the default, the reference and the peers.
Run with Debian's python3 (numpy/matplotlib): /usr/bin/python3 bench/plot_flow_accuracy.py CSV PNG"""
import csv, sys
import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt

src = sys.argv[1] if len(sys.argv) > 1 else "docs/flow/flow_accuracy.csv"
dst = sys.argv[2] if len(sys.argv) > 2 else "docs/flow/flow_accuracy.png"
rows = list(csv.DictReader(open(src)))
scenes = list(dict.fromkeys(r["scene"] for r in rows))
fig, axes = plt.subplots(1, len(scenes), figsize=(5 * len(scenes), 4.2), squeeze=False)
for ax, scene in zip(axes[0], scenes):
    rs = [r for r in rows if r["scene"] == scene]
    ours = [r for r in rs if r["method"].startswith("motiontf LK3D (OpenCL)")]
    ax.scatter([float(r["ms_per_pair"]) for r in ours], [float(r["myo_epe_median_mm"]) for r in ours], s=14, c="tab:blue", label="motiontf settings grid")
    for r in rs:
        x, y = float(r["ms_per_pair"]), float(r["myo_epe_median_mm"])
        if r["default"] == "1":
            ax.scatter([x], [y], s=80, marker="*", c="tab:red", label="motiontf default", zorder=5)
        elif not r["method"].startswith("motiontf LK3D (OpenCL)"):
            ax.scatter([x], [y], s=40, marker="s", label=r["method"])
    ax.set_xscale("log")
    ax.set_xlabel("ms per phase pair (2-core CPU, PoCL)")
    ax.set_ylabel("myocardium end-point error, median (mm)")
    ax.set_title(scene)
    ax.grid(True, alpha=0.3)
axes[0][0].legend(fontsize=7, loc="upper right")
fig.tight_layout()
fig.savefig(dst, dpi=110)
print("wrote", dst)

# Is the default on the accuracy-vs-time Pareto front of our settings (per scene)?
for scene in scenes:
    ours = [r for r in rows if r["scene"] == scene and r["method"].startswith("motiontf LK3D (OpenCL)")]
    d = [r for r in ours if r["default"] == "1"][0]
    dominated = [r["settings"] for r in ours if float(r["ms_per_pair"]) < float(d["ms_per_pair"]) and float(r["myo_epe_median_mm"]) < float(d["myo_epe_median_mm"])]
    print(f"{scene}: default {d['settings']} {'is on the Pareto front' if not dominated else 'is dominated by ' + '; '.join(dominated)}")

# Over all scenes together: mean myocardium error and mean time per setting.
agg = {}
for r in rows:
    if not r["method"].startswith("motiontf LK3D (OpenCL)"):
        continue
    a = agg.setdefault(r["settings"], [0.0, 0.0, 0, r["default"] == "1"])
    a[0] += float(r["myo_epe_median_mm"]); a[1] += float(r["ms_per_pair"]); a[2] += 1
front = []
for s, (e, ms, n, d) in agg.items():
    e, ms = e / n, ms / n
    dominated = any(e2 / n2 < e and ms2 / n2 < ms for s2, (e2, ms2, n2, _) in agg.items() if s2 != s)
    if not dominated or d:
        front.append((ms, e, s, d, dominated))
print("Settings on the all-scenes Pareto front (mean ms, mean myocardium EPE):")
for ms, e, s, d, dom in sorted(front):
    print(f"  {ms:7.0f} ms  {e:.3f} mm  {s}{'  <- default' if d else ''}{'  (dominated)' if dom else ''}")
