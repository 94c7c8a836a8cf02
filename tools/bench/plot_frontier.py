#!/usr/bin/env python3
"""Speed against accuracy: seconds per frame (log scale; CPU seconds, or with --wall the recon's
own wall seconds per frame from report.yaml, which tables without the CPU column always use)
against Avg. Vol. PSNR for the rows of one or more tables printed by
tools/bench/recon_protocol.sh, with the Pareto frontier (the rows that no other row beats on
both) drawn and listed.

Usage: /usr/bin/python3 tools/bench/plot_frontier.py [--wall] OUT.png TABLE.txt [TABLE.txt ...]
       /usr/bin/python3 tools/bench/plot_frontier.py [--wall] --panels OUT.png LABEL=TABLE.txt ...
With --panels each table is a case of its own (one panel, one frontier each: the family of
docs/BENCHMARKS.md); without it the tables' rows are pooled into one frontier.
(needs matplotlib: Debian's python3-matplotlib, installed by tools/setup.sh)
"""
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def rows(path, wall):
    """(name, avg_vol_psnr, seconds_per_frame) of each data row of a protocol table."""
    out = []
    with open(path) as f:
        for line in f:
            cols = line.split()
            # name, 4 angle columns, avg_proj, avg_vol, vol_supp, epe, s/frame, peak_MB[, cpu]
            if len(cols) not in (11, 12) or cols[0] == "preset" or "/" not in cols[6]:
                continue
            seconds = float(cols[11] if len(cols) == 12 and not wall else cols[9])
            out.append((cols[0], float(cols[6].split("/")[0]), seconds))
    return out


def short(name):
    """A compact label: the row's overrides without their section names."""
    for long, brief in (("temporal.enabled=false", "no 4-D solve"),
                        ("novel_views.enabled=true,", ""), ("novel_views.", "novel "),
                        (",solver.min_relative_change=0", ""),
                        ("projector.", ""), ("temporal.", ""), ("solver.", ""),
                        ("velocity.levels", "flow levels"), ("volume.voxel_size_m", "voxel"),
                        ("outer_iterations", "rounds"), ("supersample", "ss"),
                        ("step_voxels", "step")):
        name = name.replace(long, brief)
    return name


def frontier(points):
    """The points not beaten on both time (lower) and PSNR (higher), fastest first."""
    best = []
    for p in sorted(points, key=lambda r: (r[2], -r[1])):
        if not best or p[1] > best[-1][1]:
            best.append(p)
    return best


def draw(ax, points, wall, title):
    """One case: its rows in grey, its frontier in red; returns the frontier."""
    front = frontier(points)
    ax.scatter([p[2] for p in points], [p[1] for p in points], s=18, color="0.55", zorder=2)
    ax.plot([p[2] for p in front], [p[1] for p in front], "-o", color="tab:red", ms=5,
            zorder=3, label="frontier")
    for name, psnr, spf in points:
        ax.annotate(short(name), (spf, psnr), fontsize=6, xytext=(3, 2), textcoords="offset points",
                    annotation_clip=True)
    ax.set_xscale("log")
    ax.set_xlabel(("wall" if wall else "CPU") + " seconds per frame (log scale)")
    ax.set_ylabel("Avg. Vol. PSNR (dB)")
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="lower right")
    return front


def report(title, front, wall):
    print(f"{title} (fastest first):")
    for name, psnr, spf in front:
        print(f"  {name:<48} {spf:9.3f} s/frame ({'wall' if wall else 'CPU'})  {psnr:.2f} dB")


def main():
    args = sys.argv[1:]
    wall = "--wall" in args
    panels = "--panels" in args
    args = [a for a in args if a not in ("--wall", "--panels")]
    if len(args) < 2:
        sys.exit(__doc__)
    if panels:
        cases = []
        for spec in args[1:]:
            label, sep, path = spec.partition("=")
            if not sep:
                sys.exit(f"{spec}: with --panels each table is LABEL=TABLE.txt")
            cases.append((label, rows(path, wall)))
            if not cases[-1][1]:
                sys.exit(f"{path}: no table rows found")
        cols = 2 if len(cases) > 1 else 1
        nrows = (len(cases) + cols - 1) // cols
        fig, axes = plt.subplots(nrows, cols, figsize=(7 * cols, 4.8 * nrows), dpi=110,
                                 squeeze=False)
        for ax in axes.ravel()[len(cases):]:
            ax.set_visible(False)
        fronts = [(label, draw(ax, points, wall, label))
                  for ax, (label, points) in zip(axes.ravel(), cases)]
        fig.tight_layout()
        fig.savefig(args[0])
        print(f"wrote {args[0]}")
        for label, front in fronts:
            report(label, front, wall)
        return
    points = [r for path in args[1:] for r in rows(path, wall)]
    if not points:
        sys.exit(f"{args[1]}: no table rows found")
    fig, ax = plt.subplots(figsize=(10, 6.5), dpi=120)
    front = draw(ax, points, wall, "TomoFluid reconstruction: speed against accuracy")
    fig.tight_layout()
    fig.savefig(args[0])
    print(f"wrote {args[0]}")
    report("frontier", front, wall)


if __name__ == "__main__":
    main()
