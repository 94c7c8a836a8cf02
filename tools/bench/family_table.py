#!/usr/bin/env python3
"""Issue 14's family Table 1 from the per-case tables of family_table.sh, in Markdown.

    /usr/bin/python3 tools/bench/family_table.py [--seconds] OUT

Reads OUT/CASE/frontier.txt (recon_protocol.sh's table) for every case of family_table.sh that
has one, and prints:
- every case's Avg. Proj. / Avg. Vol. PSNR (dB) per method, and best's and balanced's margins over
  the oracle-tuned SART + hull;
- the done-when's checks: where the oracle-tuned SART, Getreuer or Zang-style beats best (or
  balanced) on a column of Table 1 (each angle and average, PSNR and SSIM), where MART does, and
  where best >= balanced >= fast fails on either average.
With --seconds each cell of the first table has the row's wall seconds per frame too.
"""
import os
import sys

# (case, folder under OUT, label), in family_table.sh's order
CASES = [
    ("dense3", "dense/views3", "dense smoke, seed 1, 3 views"),
    ("dense2", "dense/views2", "dense smoke, seed 1, 2 views"),
    ("dense3s2", "dense-s2/views3", "dense smoke, seed 2, 3 views"),
    ("dense2s2", "dense-s2/views2", "dense smoke, seed 2, 2 views"),
    ("dense3s3", "dense-s3/views3", "dense smoke, seed 3, 3 views"),
    ("dense2s3", "dense-s3/views2", "dense smoke, seed 3, 2 views"),
    ("dense3p", "dense-persp/views3", "dense smoke, perspective, 3 views"),
    ("dense2p", "dense-persp/views2", "dense smoke, perspective, 2 views"),
    ("densep1000", "dense-p1000", "dense smoke at 10^3 e-, 3 views"),
    ("c10", "c10", "plume, noise-free, 3 views"),
    ("p10000", "p10000", "plume, 10^4 e-, 3 views"),
    ("p1000", "p1000", "plume, 10^3 e-, 3 views"),
    ("p300", "p300", "plume, 300 e-, 3 views"),
    ("two1000", "two1000", "plume, 10^3 e-, 2 views"),
    ("persp1000", "persp/p1000", "plume, perspective, 10^3 e-, 3 views"),
    ("persp300", "persp/p300", "plume, perspective, 300 e-, 3 views"),
]
METHODS = [("sart", "SART + hull, tuned"), ("fast", "`fast`"), ("getreuer", "Getreuer"),
           ("zang", "Zang-style"), ("mart", "MART"), ("balanced", "`balanced`"),
           ("best", "`best`")]
COLUMNS = ["5°", "15°", "25°", "35°", "Avg. Proj.", "Avg. Vol."]
NAMES = {"sart": "SART", "getreuer": "Getreuer", "zang": "Zang-style", "mart": "MART"}
BASELINES = ["sart", "getreuer", "zang"]  # the done-when's: "against SART, Getreuer and Zang-style"


def read_table(path):
    """{method: [(psnr, ssim) per column]} and {method: wall s/frame} from recon_protocol.sh's
    table."""
    rows, seconds = {}, {}
    with open(path) as f:
        for line in f:
            parts = line.split()
            if len(parts) < 7 or parts[0] == "preset" or "/" not in parts[1]:
                continue
            name = "sart" if parts[0].startswith("sart:") else parts[0]
            try:
                rows[name] = [tuple(float(v) for v in p.split("/")) for p in parts[1:7]]
                seconds[name] = float(parts[9]) if len(parts) > 9 else None
            except ValueError:
                continue
    return rows, seconds


def main():
    args = sys.argv[1:]
    with_seconds = "--seconds" in args
    args = [a for a in args if a != "--seconds"]
    if len(args) != 1:
        sys.exit(__doc__)
    out = args[0]
    tables = []
    for case, folder, label in CASES:
        path = os.path.join(out, folder, "frontier.txt")
        if os.path.exists(path):
            tables.append((case, folder, label) + read_table(path))
    if not tables:
        sys.exit(f"{out}: no CASE/frontier.txt found (run tools/bench/family_table.sh first)")

    print("Avg. Proj. / Avg. Vol. PSNR dB, 10 frames; the margins are over the tuned SART + hull.\n")
    print("| case | " + " | ".join(m[1] for m in METHODS) + " | `best` − SART | `balanced` − SART |")
    print("|---|" + "---|" * (len(METHODS) + 2))
    for case, folder, label, rows, seconds in tables:
        cells = []
        lead = {k: max((rows[m][k][0] for m, _ in METHODS if m in rows), default=None)
                for k in (4, 5)}
        for m, _ in METHODS:
            if m not in rows:
                cells.append("–")
                continue
            parts = []
            for k in (4, 5):
                v = f"{rows[m][k][0]:.2f}"
                parts.append(f"**{v}**" if rows[m][k][0] == lead[k] else v)
            if with_seconds and seconds.get(m) is not None:
                parts[-1] += f", {seconds[m]:.3g} s"
            cells.append(" / ".join(parts))
        margins = []
        for p in ("best", "balanced"):
            if p in rows and "sart" in rows:
                margins.append(" / ".join(f"{rows[p][k][0] - rows['sart'][k][0]:+.2f}"
                                          .replace("-", "−") for k in (4, 5)))
            else:
                margins.append("–")
        print(f"| {label} (`{folder}`) | " + " | ".join(cells + margins) + " |")

    print("\nThe done-when's checks, case by case: the columns a preset loses, and by how much "
          "(PSNR dB, SSIM):\n")
    for case, folder, label, rows, _ in tables:
        notes = []
        for p in ("best", "balanced"):
            if p not in rows:
                continue
            against = []
            for b in BASELINES + ["mart"]:
                if b not in rows:
                    continue
                lost = []
                for k, col in enumerate(COLUMNS):
                    dp = rows[b][k][0] - rows[p][k][0]
                    ds = rows[b][k][1] - rows[p][k][1]
                    parts = ([f"{dp:.2f} dB"] if dp > 0 else []) + ([f"{ds:.3f}"] if ds > 0 else [])
                    if parts:
                        lost.append(f"{col} ({', '.join(parts)})")
                if lost:
                    against.append(f"to {NAMES[b]} on " + ", ".join(lost))
            baselines = [a for a in against if not a.startswith("to MART")]
            notes.append(f"`{p}` loses " + ("; ".join(against) if against else "no column") +
                         ("" if baselines else
                          " (no column to SART, Getreuer or Zang-style)" if against else ""))
        order = []
        for hi, lo in (("best", "balanced"), ("balanced", "fast")):
            if hi in rows and lo in rows:
                for k in (4, 5):
                    d = rows[hi][k][0] - rows[lo][k][0]
                    if d < 0:
                        order.append(f"`{hi}` below `{lo}` on {COLUMNS[k]} by {-d:.2f}")
        if all(p in rows for p in ("best", "balanced", "fast")):
            notes.append("order: " + ("; ".join(order) if order else
                                      "`best` ≥ `balanced` ≥ `fast` on both averages"))
        else:
            notes.append("order: not every preset's row")
        print(f"- **{label}**: " + ". ".join(notes) + ".")


if __name__ == "__main__":
    main()
