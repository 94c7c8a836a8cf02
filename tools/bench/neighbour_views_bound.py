#!/usr/bin/env python3
"""How much can the neighbouring frames' views tell frame t, at best? An upper bound for the
temporal coupling on a truth folder with velocity (tools/bench/phiflow_smoke.py's output).

Frame t is reconstructed by SIRT + visual hull (non-negative) from its own views, and again with
the views of frames t-K..t+K added through the warp that carries frame t onto them: the rows
sqrt(beta) P W x_t = sqrt(beta) b_(t+k), W composed from the truth's own velocity (trilinear,
semi-Lagrangian). This is what a 4-D solve could gain from perfect motion; an estimated flow
can only do worse. Before that, the script measures how well the warp carries frame t onto
t+1 in the truth (PSNR of W x_t against x_t+1, and of x_t itself) at several scales of the
written velocity, and uses the scale that fits best (--flow-scale 0: that one).

The views are orthographic about the vertical (y) axis, slice by slice through ASTRA's 2-D
parallel-beam matrices: the data from its `strip` projector, the reconstruction with its `line`
projector, so the two operators differ (not our renderer's 3x3 sub-rays: a mild inverse crime,
the same for every row; read the gains, not the absolute PSNR).

Usage: tools/bench/neighbour_views_bound.py TRUTH_DIR [--angles 0,45,90] [--frames 3 5]
       [--neighbours 1 2] [--beta 1.0] [--iterations 300] [--flow-scale 0]
Needs: pip install astra-toolbox scipy.
"""
import argparse
import os

import astra
import numpy as np
import scipy.sparse as sp
import yaml


def load(folder, t, what):
    return np.load(os.path.join(folder, what, f'frame_{t:06d}.npy')).astype(np.float64)


def warp_matrix(u, sign):
    """(W x)(p) = x(p + sign * u(p)), trilinear, clamped at the box; u (nz, ny, nx, 3) in
    voxels (x, y, z components), the volume flattened in (z, y, x) order."""
    nz, ny, nx = u.shape[:3]
    zz, yy, xx = np.meshgrid(np.arange(nz), np.arange(ny), np.arange(nx), indexing='ij')
    q = [np.clip(c + sign * u[..., k], 0, n - 1)
         for c, k, n in ((xx, 0, nx), (yy, 1, ny), (zz, 2, nz))]
    lo = [np.minimum(np.floor(c).astype(np.int64), n - 2) for c, n in zip(q, (nx, ny, nz))]
    f = [c - l for c, l in zip(q, lo)]
    rows, cols, vals = [], [], []
    n_vox = nz * ny * nx
    for dz in (0, 1):
        for dy in (0, 1):
            for dx in (0, 1):
                w = ((f[0] if dx else 1 - f[0]) * (f[1] if dy else 1 - f[1])
                     * (f[2] if dz else 1 - f[2]))
                col = ((lo[2] + dz) * ny + (lo[1] + dy)) * nx + (lo[0] + dx)
                rows.append(np.arange(n_vox))
                cols.append(col.ravel())
                vals.append(w.ravel())
    return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                         shape=(n_vox, n_vox))


def projection_matrix(shape, angles_deg, kind):
    """Orthographic views about y: ASTRA's 2-D matrix per (z, x) slice, one block per y row."""
    nz, ny, nx = shape
    vol = astra.create_vol_geom(nz, nx)
    det = int(np.ceil(np.hypot(nz, nx))) + 2
    proj = astra.create_proj_geom('parallel', 1.0, det, np.deg2rad(angles_deg))
    pid = astra.create_projector(kind, proj, vol)
    mid = astra.projector.matrix(pid)
    slice_matrix = sp.csr_matrix(astra.matrix.get(mid))
    astra.matrix.delete(mid)
    astra.projector.delete(pid)
    n_vox = nz * ny * nx
    to_y_major = np.arange(n_vox).reshape(nz, ny, nx).transpose(1, 0, 2).ravel()
    perm = sp.csr_matrix((np.ones(n_vox), (np.arange(n_vox), to_y_major)), shape=(n_vox, n_vox))
    return (sp.kron(sp.identity(ny), slice_matrix, format='csr') @ perm).tocsr()


def psnr(x, truth):
    return 10 * np.log10(truth.max() ** 2 / np.mean((x - truth) ** 2))


def sirt(a, b, mask, iterations):
    row = np.asarray(a.sum(axis=1)).ravel()
    col = np.asarray(a.sum(axis=0)).ravel()
    r = np.where(row > 0, 1 / np.maximum(row, 1e-12), 0.0)
    c = np.where(col > 0, 1 / np.maximum(col, 1e-12), 0.0)
    at = a.T.tocsr()
    x = np.zeros(a.shape[1])
    for _ in range(iterations):
        x = np.maximum(x + c * (at @ (r * (b - a @ x))), 0.0) * mask
    return x


def main():
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('truth')
    p.add_argument('--angles', default='0,45,90')
    p.add_argument('--frames', type=int, nargs='+', default=[3, 5])
    p.add_argument('--neighbours', type=int, nargs='+', default=[1, 2])
    p.add_argument('--beta', type=float, default=1.0)
    p.add_argument('--iterations', type=int, default=300)
    p.add_argument('--flow-scale', type=float, default=0.0)
    p.add_argument('--frame-dt', type=float, default=0.01,
                   help='s between frames (phiflow_smoke.py --frame-dt)')
    a = p.parse_args()
    with open(os.path.join(a.truth, 'volumes.yaml')) as f:
        meta = yaml.safe_load(f)
    g = meta['grid']
    shape = (g['nz'], g['ny'], g['nx'])
    frames = meta['frames']
    x = {t: load(a.truth, t, 'density') for t in frames}
    to_voxels = a.frame_dt / g['voxel_size_m']  # m/s -> voxels per frame
    u = {t: load(a.truth, t, 'velocity') * to_voxels for t in frames}
    print('the truth carried one frame by its own velocity (PSNR dB of W x_t against x_t+1, '
          'mean over the pairs; scale 0: x_t itself):')
    fit = {}
    for scale in (0.0, 0.25, 0.4, 0.5, 0.75, 1.0):
        vals = [psnr((warp_matrix(u[t] * scale, -1) @ x[t].ravel()).reshape(shape), x[t + 1])
                for t in frames[:-1]]
        fit[scale] = float(np.mean(vals))
        print(f'  scale {scale:<5g} {fit[scale]:.2f}')
    scale = a.flow_scale if a.flow_scale > 0 else max(fit, key=fit.get)
    print(f'warps at {scale:g} x the written velocity')
    angles = [float(s) for s in a.angles.split(',')]
    line = projection_matrix(shape, angles, 'line')
    strip = projection_matrix(shape, angles, 'strip')
    b = {t: strip @ x[t].ravel() for t in frames}
    n_vox = int(np.prod(shape))
    for t in a.frames:
        background = (b[t] <= 0.02 * b[t].max()).astype(np.float64)
        hull = ((line.T @ background) == 0).astype(np.float64)  # no view sees it as background
        own = sirt(line, b[t], hull, a.iterations)
        print(f'frame {t}, views {a.angles}: own views {psnr(own.reshape(shape), x[t]):.2f} dB',
              flush=True)
        for k_max in a.neighbours:
            if t - k_max < frames[0] or t + k_max > frames[-1]:
                continue
            rows, data = [line], [b[t]]
            ahead = sp.identity(n_vox, format='csr')
            behind = sp.identity(n_vox, format='csr')
            for k in range(1, k_max + 1):
                ahead = warp_matrix(u[t + k - 1] * scale, -1) @ ahead  # x_t+k(p) = x_t+k-1(p - u)
                behind = warp_matrix(u[t - k] * scale, +1) @ behind   # x_t-k(p) = x_t-k+1(p + u)
                s = np.sqrt(a.beta)
                rows += [s * (line @ ahead), s * (line @ behind)]
                data += [s * b[t + k], s * b[t - k]]
            est = sirt(sp.vstack(rows).tocsr(), np.concatenate(data), hull, a.iterations)
            print(f'  + frames t-{k_max}..t+{k_max} through the warp (beta {a.beta:g}): '
                  f'{psnr(est.reshape(shape), x[t]):.2f} dB', flush=True)


if __name__ == '__main__':
    main()
