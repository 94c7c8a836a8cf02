#!/usr/bin/env python3
"""Table 1 of a photon_family.sh level from its eval files: the oracle-tuned SART + hull rows
(ASTRA's and ours, the best of each grid by Avg. Vol. PSNR) and every preset / baseline row.

Usage: python3 tools/bench/photon_table.py bench-out/p300 [ROW ...]
  ROW: a recon-ROW folder name's row (default: fast getreuer zang mart balanced best)
Prints a Markdown table: 5/15/25/35 deg, Avg. Proj., Avg. Vol. (PSNR dB / SSIM), CPU s/frame.
"""
import glob
import os
import sys

import yaml


def scores(d):
    """The eval average of recon folder d."""
    return yaml.safe_load(open(os.path.join(d, "eval.yaml")))["average"]


def cpu_per_frame(d, frames):
    """User + system seconds per frame from d.time (GNU time -v), or None without it."""
    t = d + ".time"
    if not os.path.exists(t):
        return None
    s = sum(float(l.split(":")[1]) for l in open(t) if "User time" in l or "System time" in l)
    return s / frames


def line(name, d, cpu_note="–"):
    a = scores(d)

    def fmt(m):
        return f"{m['psnr_db']:.2f}/{m['ssim']:.3f}"
    angles = " | ".join(fmt(p) for p in a["projections"])
    cpu = cpu_per_frame(d, a["frames"])
    cpu = f"{cpu:.2f}" if cpu is not None else cpu_note
    return f"| {name} | {angles} | {fmt(a['avg_proj'])} | {fmt(a['avg_vol'])} | {cpu} |"


def main():
    level = sys.argv[1]
    rows = sys.argv[2:] or ["fast", "getreuer", "zang", "mart", "balanced", "best"]
    out = ["| method | 5° | 15° | 25° | 35° | Avg. Proj. | Avg. Vol. | CPU s/frame |",
           "|---|---|---|---|---|---|---|---|"]
    astra = os.path.join(level, "recon-astra-tuned")
    if os.path.exists(os.path.join(astra, "eval.yaml")):
        out.append(line("ASTRA SART + hull, oracle-tuned", astra, "(ASTRA, 1 core)"))
    # Every grid point, the one that also dumped ASTRA's inputs (relaxation 0.5, 10 sweeps) too.
    sart = [d for d in glob.glob(os.path.join(level, "recon-sart_*"))
            if os.path.isdir(d) and os.path.exists(os.path.join(d, "eval.yaml"))]
    if sart:
        best = max(sart, key=lambda d: scores(d)["avg_vol"]["psnr_db"])
        tag = os.path.basename(best)[len("recon-sart_"):].replace("+output.inputs~true", "")
        tag = tag.replace("~", "=").replace("+", ", ")
        out.append(line(f"ours SART + hull, oracle-tuned ({tag})", best))
    for r in rows:
        d = os.path.join(level, "recon-" + r)
        if os.path.exists(os.path.join(d, "eval.yaml")):
            out.append(line(f"ours `{r}`", d))
    print("\n".join(out))


if __name__ == "__main__":
    main()
