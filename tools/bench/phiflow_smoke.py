#!/usr/bin/env python3
"""Dense turbulent smoke from a simulator none of us wrote: PhiFlow (PyPI `phiflow`, TU Munich),
written as a ground-truth folder that `tomofluid synth --truth-from DIR` renders for any rig.

Several buoyant inflows at the floor and the walls, a divergence-free random initial velocity,
PhiFlow's MacCormack advection and its pressure projection; the frames start after --skip steps,
when the smoke fills much of the box (issue 14, the dense regime). The simulation runs at
grid / --sim-scale and is resampled (cubic) onto the grid, so the renderer's truth is finer than
nothing the simulator resolved; say so in any table made from it.

Writes DIR/volumes.yaml (grid, frames, velocity: true), DIR/density/frame_NNNNNN.npy (float32
(nz, ny, nx), extinction per metre, scaled so that the peak line integral along z of the first
frame written is --peak-tau) and DIR/velocity/frame_NNNNNN.npy (float32 (nz, ny, nx, 3), m/s).

Usage: tools/bench/phiflow_smoke.py DIR [--size 100 150 100] [--sim-scale 2] [--frames 10]
       [--skip 60] [--sources 5] [--seed 1] [--voxel-size 0.001] [--frame-dt 0.01]
       [--peak-tau 2.0] [--source-y 0.05 0.35] [--radius 0.06 0.11] [--stagger 0]
       [--noise 0.5] [--noise-scale 3] [--buoyancy 0.05] [--inflow 0.2] [--hold] [--vorticity 0]
--stagger N switches source i on at step i*N (inflows at different times); --vorticity EPS adds
vorticity confinement (Fedkiw et al. 2001, force EPS * (N x omega), N the unit gradient of
|omega|, in cells and steps), which keeps the small eddies that the coarse grid would damp.
tools/bench/dense_family.sh runs it for the dense regime of issue 14.
Needs: pip install phiflow (3.4.0 tested) scipy.
"""
import argparse
import os
import sys
import time

import numpy as np
from scipy import ndimage

from phi.flow import (Box, CenteredGrid, StaggeredGrid, Noise, Sphere, Solve, ZERO_GRADIENT,
                      advect, fluid, resample)
from phiml import math
from phiml.math import channel, spatial
from phiml.backend._numpy_backend import NumPyBackend
from phiml.math import NotConverged

# PhiFlow 3.4 / phiml 1.16 build the pressure matrix with int32 flat indices
# (rows x columns), which overflow past ~46k cells on the NumPy backend; widen them to int64.
_ravel = NumPyBackend.ravel_multi_index


def _ravel_int64(self, multi_index, shape, mode='undefined'):
    return _ravel(self, np.asarray(multi_index).astype(np.int64), shape, mode)


NumPyBackend.ravel_multi_index = _ravel_int64


# The pressure solve. SciPy's CG stalls near 1e-3 on some steps once the plume is strong (the closed
# walls make the Laplacian singular by one); such a step keeps the best iterate, reported below.
PRESSURE = Solve('scipy-CG', 1e-3, 1e-3, max_iterations=2000, suppress=(NotConverged,))


def confinement(velocity, eps, box):
    """Vorticity confinement force eps * (N x omega) on cell centres, central differences."""
    u = velocity.at_centers().values.numpy('x,y,z,vector').astype(np.float64)
    d = [[np.gradient(u[..., c], axis=k) for k in range(3)] for c in range(3)]  # d[c][k] = du_c/dx_k
    w = np.stack([d[2][1] - d[1][2], d[0][2] - d[2][0], d[1][0] - d[0][1]], axis=-1)
    g = np.stack(np.gradient(np.linalg.norm(w, axis=-1)), axis=-1)
    n = g / (np.linalg.norm(g, axis=-1, keepdims=True) + 1e-12)
    f = eps * np.cross(n, w)
    return CenteredGrid(math.tensor(f, spatial('x,y,z'), channel(vector='x,y,z')), 0, box)


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('out')
    p.add_argument('--size', type=int, nargs=3, default=[100, 150, 100], metavar=('NX', 'NY', 'NZ'))
    p.add_argument('--sim-scale', type=int, default=2)
    p.add_argument('--frames', type=int, default=10)
    p.add_argument('--skip', type=int, default=60)
    p.add_argument('--sources', type=int, default=5)
    p.add_argument('--seed', type=int, default=1)
    p.add_argument('--voxel-size', type=float, default=1e-3)
    p.add_argument('--frame-dt', type=float, default=0.01)
    p.add_argument('--peak-tau', type=float, default=2.0)
    p.add_argument('--source-y', type=float, nargs=2, default=[0.05, 0.35], metavar=('LO', 'HI'),
                   help='source heights, fractions of the box height')
    p.add_argument('--radius', type=float, nargs=2, default=[0.06, 0.11], metavar=('LO', 'HI'),
                   help='source radii, fractions of the box width')
    p.add_argument('--stagger', type=int, default=0, help='source i starts at step i * STAGGER')
    p.add_argument('--noise', type=float, default=0.5, help='initial random velocity, cells/step')
    p.add_argument('--noise-scale', type=float, default=3.0, help='its feature size: box width / this')
    p.add_argument('--buoyancy', type=float, default=0.05)
    p.add_argument('--inflow', type=float, default=0.2, help='density added per step at rate 1')
    p.add_argument('--hold', action='store_true',
                   help='hold each source at its concentration instead of adding INFLOW per step '
                        '(the peak stays bounded, so the smoke spreads instead of piling up)')
    p.add_argument('--vorticity', type=float, default=0.0, help='vorticity confinement epsilon')
    a = p.parse_args()
    nx, ny, nz = a.size
    s = a.sim_scale
    if min(nx, ny, nz) // s < 8:
        sys.exit(f'--size {nx} {ny} {nz} / --sim-scale {s}: fewer than 8 cells on an axis')
    sx, sy, sz = nx // s, ny // s, nz // s
    rng = np.random.default_rng(a.seed)
    math.seed(a.seed)  # the initial random velocity (Noise) draws from phiml's generator
    box = Box(x=sx, y=sy, z=sz)  # lengths in simulation cells, time in steps
    smoke = CenteredGrid(0, ZERO_GRADIENT, box, x=sx, y=sy, z=sz)
    # A random initial velocity (made divergence-free by the first step's projection).
    velocity = StaggeredGrid(Noise(scale=sx / a.noise_scale, smoothness=1.0), 0, box, x=sx, y=sy, z=sz) * a.noise
    # Inflows: on the floor and low on the walls, of different sizes and rates.
    spheres, rates = [], []
    for i in range(a.sources):
        r = rng.uniform(*a.radius) * sx
        cx, cz = rng.uniform(0.2, 0.8) * sx, rng.uniform(0.2, 0.8) * sz
        cy = rng.uniform(*a.source_y) * sy
        spheres.append(Sphere(x=cx, y=cy, z=cz, radius=r))
        rates.append(rng.uniform(0.3, 1.0))
    masks = [resample(sp, to=smoke, soft=True) for sp in spheres]
    inflows = [m * rt for m, rt in zip(masks, rates)]
    frames, scale = [], None
    os.makedirs(os.path.join(a.out, 'density'), exist_ok=True)
    os.makedirs(os.path.join(a.out, 'velocity'), exist_ok=True)
    t0 = time.time()
    for step in range(a.skip + a.frames):
        on = [f for i, f in enumerate(inflows) if step >= i * a.stagger]
        smoke = advect.mac_cormack(smoke, velocity, 1)
        if a.hold:  # sources held at their concentration (rate), not accumulating
            for i, (sp, rt) in enumerate(zip(masks, rates)):
                if step >= i * a.stagger:
                    smoke = smoke * (1 - sp) + sp * rt
        else:
            smoke = smoke + sum(on) * a.inflow
        buoyancy = resample(smoke * (0, a.buoyancy, 0), to=velocity)
        velocity = advect.semi_lagrangian(velocity, velocity, 1) + buoyancy
        if a.vorticity > 0:
            velocity = velocity + resample(confinement(velocity, a.vorticity, box), to=velocity)
        velocity, _ = fluid.make_incompressible(velocity, (), PRESSURE)
        d = smoke.values.numpy('z,y,x')
        print(f'step {step + 1}/{a.skip + a.frames}: {time.time() - t0:.0f} s, '
              f'{100 * (d > 0.05 * d.max()).mean():.0f} % filled (simulation grid)', file=sys.stderr, flush=True)
        if step < a.skip:
            continue
        index = step - a.skip
        d = smoke.values.numpy('z,y,x').astype(np.float64)
        d = ndimage.zoom(d, (nz / sz, ny / sy, nx / sx), order=3)[:nz, :ny, :nx]
        d = np.clip(d, 0.0, None)
        if scale is None:  # extinction per metre: the first frame's peak z line integral
            peak = d.sum(axis=0).max() * a.voxel_size
            scale = a.peak_tau / peak if peak > 0 else 1.0
        np.save(os.path.join(a.out, 'density', f'frame_{index:06d}.npy'), (d * scale).astype(np.float32))
        v = velocity.at_centers().values.numpy('z,y,x,vector').astype(np.float64)
        v = np.stack([ndimage.zoom(v[..., k], (nz / sz, ny / sy, nx / sx), order=1)[:nz, :ny, :nx]
                      for k in range(3)], axis=-1)
        v *= s * a.voxel_size / a.frame_dt  # cells per step -> m/s
        np.save(os.path.join(a.out, 'velocity', f'frame_{index:06d}.npy'), v.astype(np.float32))
        frames.append(index)
        fill = (d > 0.05 * d.max()).mean()
        print(f'frame {index}: {100 * fill:.0f} % of the box above 5 % of the peak density', file=sys.stderr)
    h = a.voxel_size
    with open(os.path.join(a.out, 'volumes.yaml'), 'w') as f:
        f.write('# Ground truth from PhiFlow (tools/bench/phiflow_smoke.py ' + ' '.join(sys.argv[1:]) + ')\n')
        f.write(f'grid:\n  nx: {nx}\n  ny: {ny}\n  nz: {nz}\n  voxel_size_m: {h!r}\n')
        f.write(f'  origin_m: [{-nx * h / 2!r}, {-ny * h / 2!r}, {-nz * h / 2!r}]\n')
        f.write('frames: [' + ', '.join(str(i) for i in frames) + ']\nvelocity: true\n')


if __name__ == '__main__':
    main()
