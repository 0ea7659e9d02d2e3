#!/usr/bin/python3
"""Plots docs/compose/flicker.csv: flicker and compose time against history length (run with /usr/bin/python3)."""
import csv, sys
import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt

rows = list(csv.DictReader(open(sys.argv[1])))
fig, ax = plt.subplots(1, 2, figsize=(10, 4))
for design, colour in (("I", "tab:blue"), ("mu*I", "tab:red")):
    on = sorted((int(r["history"]), float(r["flicker"]), float(r["compose_ms_per_frame"])) for r in rows if r["design"] == design and r["chain"] == "1")
    off = [float(r["flicker"]) for r in rows if r["design"] == design and r["chain"] == "0"][0]
    blend = [float(r["flicker"]) for r in rows if r["design"] == design and r["chain"] == "blend-no-motion"]
    ax[0].plot([n for n, _, _ in on], [f for _, f, _ in on], "o-", color=colour, label=f"{design}: chain on")
    ax[0].axhline(off, color=colour, ls="--", lw=1, label=f"{design}: chain off")
    if blend:
        ax[0].plot([4], blend, "x", color=colour, ms=9, label=f"{design}: blend without motion (n=4)")
    ax[1].plot([n for n, _, _ in on], [m for _, _, m in on], "o-", color=colour, label=design)
ax[0].set_xlabel("history length n")
ax[0].set_ylabel("flicker: mean |C(t) - warp(C(t-1))|")
ax[0].legend(fontsize=7)
ax[0].set_title("noisy phantom, whole cycle")
ax[1].set_xlabel("history length n")
ax[1].set_ylabel("compose ms per frame")
ax[1].legend(fontsize=8)
fig.tight_layout()
fig.savefig(sys.argv[2], dpi=110)
print("wrote", sys.argv[2])
