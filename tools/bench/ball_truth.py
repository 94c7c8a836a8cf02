#!/usr/bin/env python3
"""A ball on the ring axis, rising one voxel a frame: a truth folder for `tomofluid synth
--truth-from` (volumes.yaml and density/frame_N.npy, extinction per metre). Every view of a
0/45/90 ring sees the same image, so views interpolated between them are exact: the scene where
the novel-view term helps (docs/reconstruction.md, "Novel views: not chosen by the data").

Usage: tools/bench/ball_truth.py OUT [--size 32] [--frames 4] [--radius 9]
"""
import argparse
import os

import numpy as np


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('out')
    p.add_argument('--size', type=int, default=32)
    p.add_argument('--frames', type=int, default=4)
    p.add_argument('--radius', type=float, default=9.0, help='voxels')
    p.add_argument('--extinction', type=float, default=50.0, help='per metre, inside the ball')
    p.add_argument('--voxel-size', type=float, default=0.001)
    a = p.parse_args()
    n, h = a.size, a.voxel_size
    os.makedirs(os.path.join(a.out, 'density'), exist_ok=True)
    z, y, x = np.meshgrid(*(np.arange(n) + 0.5,) * 3, indexing='ij')
    for f in range(a.frames):
        cy = n / 2 + f - (a.frames - 1) / 2
        r = np.sqrt((x - n / 2) ** 2 + (y - cy) ** 2 + (z - n / 2) ** 2)
        d = np.clip(a.radius + 0.5 - r, 0.0, 1.0).astype(np.float32) * a.extinction
        np.save(os.path.join(a.out, 'density', f'frame_{f:06d}.npy'), d)
    with open(os.path.join(a.out, 'volumes.yaml'), 'w') as out:
        out.write(f'# tools/bench/ball_truth.py {a.out} --size {n} --frames {a.frames} --radius {a.radius}\n'
                  f'grid:\n  nx: {n}\n  ny: {n}\n  nz: {n}\n  voxel_size_m: {h}\n'
                  f'  origin_m: [{-n * h / 2}, {-n * h / 2}, {-n * h / 2}]\n'
                  f'frames: [{", ".join(str(f) for f in range(a.frames))}]\nvelocity: false\n')


if __name__ == '__main__':
    main()
