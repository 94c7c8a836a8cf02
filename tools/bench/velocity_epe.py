#!/usr/bin/env python3
"""Velocity endpoint error of a reconstruction against the simulator's truth, over all voxels and
over the plume (truth density > 10 % of its maximum), beside the zero-motion error.

Usage: python3 tools/bench/velocity_epe.py TRUTH_DIR RECON_DIR     (needs numpy and pyyaml)
"""
import os
import sys

import numpy as np
import yaml


def main():
    truth_dir, recon_dir = sys.argv[1], sys.argv[2]
    with open(os.path.join(recon_dir, "volumes.yaml")) as f:
        frames = yaml.safe_load(f)["frames"]
    rows = []
    for frame in frames:
        name = f"frame_{frame:06d}.npy"
        truth = np.load(os.path.join(truth_dir, "velocity", name))
        est = np.load(os.path.join(recon_dir, "velocity", name))
        density = np.load(os.path.join(truth_dir, "density", name))
        plume = density > 0.1 * density.max()
        err = np.linalg.norm(est - truth, axis=-1)
        still = np.linalg.norm(truth, axis=-1)
        rows.append((err.mean(), err[plume].mean(), still.mean(), still[plume].mean()))
    all_epe, plume_epe, all_still, plume_still = np.mean(rows, axis=0)
    print(f"{len(rows)} frames  EPE all voxels {all_epe:.6f}  in the plume {plume_epe:.6f}  |  "
          f"zero motion: all {all_still:.6f}  plume {plume_still:.6f}  (m/s)")


if __name__ == "__main__":
    main()
