#!/usr/bin/env python3
"""What averaging neighbouring frames' volumes can gain (temporal.frame_average, issue 14).

  average  RECON OUT W [--truth TRUTH --fps F]
      OUT/density/frame_*.npy = (x_t + W x_t-1 + W x_t+1) / (1 + 2W) of RECON's volumes; with
      --truth, the neighbours are first warped into frame t by the truth's velocity (m/s, at
      F frames per second; trilinear, semi-Lagrangian): the bound of a motion-compensated
      average. Score OUT with `tomofluid eval --truth TRUTH --recon OUT`.
  noise    NOISY CLEAN TRUTH
      The part of NOISY's error that the noise adds (NOISY - CLEAN, two reconstructions of the
      same frames from noisy and noise-free views): its correlation from frame t to t + k, and
      how much of it a Gaussian blur of CLEAN explains (the prior's bias, which no average
      removes).

Needs NumPy and SciPy.
"""
import argparse
import glob
import os
import shutil

import numpy as np
from scipy.ndimage import gaussian_filter, map_coordinates


def frames(recon):
    paths = sorted(glob.glob(os.path.join(recon, "density", "frame_*.npy")))
    if not paths:
        raise SystemExit(f"{recon}: no density/frame_*.npy")
    return paths


def load(path):
    return np.load(path).astype(np.float64)


def warp(v, u, sign, voxels_per_frame):
    """v sampled at p - sign * u(p) (u: (nz, ny, nx, 3) as x, y, z in m/s)."""
    z, y, x = np.meshgrid(*[np.arange(n) for n in v.shape], indexing="ij")
    f = sign * voxels_per_frame
    return map_coordinates(v, [z - f * u[..., 2], y - f * u[..., 1], x - f * u[..., 0]],
                           order=1, mode="nearest")


def average(a):
    paths = frames(a.recon)
    os.makedirs(os.path.join(a.out, "density"), exist_ok=True)
    shutil.copy(os.path.join(a.recon, "volumes.yaml"), os.path.join(a.out, "volumes.yaml"))
    x = [load(p) for p in paths]
    u = None
    if a.truth:
        u = [load(p) for p in sorted(glob.glob(os.path.join(a.truth, "velocity", "frame_*.npy")))]
        step = 1.0 / (a.fps * a.voxel_m)  # voxels per frame per (m/s)
    for t, path in enumerate(paths):
        s, n = x[t].copy(), 1.0
        for k, sign in ((t - 1, 1.0), (t + 1, -1.0)):
            if 0 <= k < len(x):
                nb = x[k] if u is None else warp(x[k], u[min(t, k)], sign, step)
                s += a.weight * nb
                n += a.weight
        np.save(os.path.join(a.out, "density", os.path.basename(path)), (s / n).astype(np.float32))
    print(f"wrote {len(paths)} frames to {a.out}")


def corr(p, q):
    return float((p * q).mean() / np.sqrt((p * p).mean() * (q * q).mean()))


def noise(a):
    noisy, clean, truth = frames(a.noisy), frames(a.clean), frames(a.truth)
    d = [load(n) - load(c) for n, c in zip(noisy, clean)]
    mid = len(d) // 2 - 2 if len(d) > 4 else 0
    print("correlation of the noise's part, frame t to t + k (k = 0, 1, ...):",
          " ".join(f"{corr(d[mid], d[mid + k]):.3f}" for k in range(len(d) - mid)))
    c, t = load(clean[mid]), load(truth[mid])
    for sigma in (0.7, 1.0, 1.5, 2.0):
        b = gaussian_filter(c, sigma) - c
        k = float((d[mid] * b).sum() / (b * b).sum())
        explained = 1.0 - float(((d[mid] - k * b) ** 2).sum() / (d[mid] ** 2).sum())
        print(f"blur of CLEAN, sigma {sigma} voxels: explains {explained:.3f} of it (x {k:.2f})")
    print(f"rms error: noisy {np.sqrt(((load(noisy[mid]) - t) ** 2).mean()):.4f}, "
          f"clean {np.sqrt(((c - t) ** 2).mean()):.4f}, noise part {np.sqrt((d[mid] ** 2).mean()):.4f}")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("average")
    p.add_argument("recon")
    p.add_argument("out")
    p.add_argument("weight", type=float)
    p.add_argument("--truth", help="warp the neighbours by this truth's velocity")
    p.add_argument("--fps", type=float, default=100.0)
    p.add_argument("--voxel-m", type=float, default=0.001)
    p = sub.add_parser("noise")
    p.add_argument("noisy")
    p.add_argument("clean")
    p.add_argument("truth")
    a = ap.parse_args()
    average(a) if a.cmd == "average" else noise(a)


if __name__ == "__main__":
    main()
