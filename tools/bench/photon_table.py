#!/usr/bin/env python3
"""Table 1 of a photon_family.sh level from its eval files: the oracle-tuned SART + hull rows
(ASTRA's and ours, the best of each grid by Avg. Vol. PSNR) and every preset / baseline row.

Usage: python3 tools/bench/photon_table.py bench-out/p300 [ROW ...]
  ROW: a recon-ROW folder name's row (default: fast getreuer zang balanced best)
Prints a Markdown table: 5/15/25/35 deg, Avg. Proj., Avg. Vol. (PSNR dB / SSIM), CPU s/frame.
"""
import glob
import os
import sys

import yaml


def line(name, d):
    y = yaml.safe_load(open(os.path.join(d, "eval.yaml")))
    a = y["average"]
    def fmt(m):
        return f"{m['psnr_db']:.2f}/{m['ssim']:.3f}"
    angles = " | ".join(fmt(p) for p in a["projections"])
    cpu = "–"
    t = d + ".time"
    if os.path.exists(t):
        s = 0.0
        for l in open(t):
            if "User time" in l or "System time" in l:
                s += float(l.split(":")[1])
        cpu = f"{s / a['frames']:.2f}"
    return f"| {name} | {angles} | {fmt(a['avg_proj'])} | {fmt(a['avg_vol'])} | {cpu} |", a["avg_vol"]["psnr_db"]


def main():
    level = sys.argv[1]
    rows = sys.argv[2:] or ["fast", "getreuer", "zang", "balanced", "best"]
    out = ["| method | 5° | 15° | 25° | 35° | Avg. Proj. | Avg. Vol. | CPU s/frame |",
           "|---|---|---|---|---|---|---|---|"]
    astra = os.path.join(level, "recon-astra-tuned")
    if os.path.exists(os.path.join(astra, "eval.yaml")):
        out.append(line("ASTRA SART + hull, oracle-tuned", astra)[0].replace("| – |", "| (ASTRA, 1 core) |"))
    best = None
    for d in glob.glob(os.path.join(level, "recon-sart_*")):
        if d.endswith((".eval", ".time")) or "output.inputs" in d or not os.path.exists(os.path.join(d, "eval.yaml")):
            continue
        l, v = line("", d)
        if best is None or v > best[0]:
            best = (v, d, l)
    if best:
        tag = os.path.basename(best[1])[len("recon-sart_"):].replace("~", "=").replace("+", ", ")
        out.append(best[2].replace("|  |", f"| ours SART + hull, oracle-tuned ({tag}) |", 1))
    for r in rows:
        d = os.path.join(level, "recon-" + r)
        if os.path.exists(os.path.join(d, "eval.yaml")):
            out.append(line(f"ours `{r}`", d)[0])
    print("\n".join(out))


if __name__ == "__main__":
    main()
