#!/usr/bin/env python3
"""Would a stronger spatial prior than TV close issue 14's margins? Each frame solved to
convergence with one prior at a given weight, scored by `tomofluid eval` as a Table-1 row:

  tv:W          weighted least squares + W TV(x)                  (our TV energy, converged)
  tgv:W1:W0     weighted least squares + TGV2 with weights W1 (first order), W0 (second order):
                min over v of W1 |grad x - v|_1 + W0 |E v|_1 (E the symmetrised gradient), which
                does not penalise smooth ramps as TV does (no staircasing)
  l2:W          weighted least squares + W/2 |grad x|^2 / d (a quadratic smoothness, Tikhonov:
                smooth fields without TV's piecewise-constant bias; d as for W below)
  huber:W:D     weighted least squares + W Huber_{D d}(|grad x|): quadratic below a gradient of
                D d per voxel, TV above
  sart:L        no prior: cyclic SART, view by view, relaxation L, x >= 0 (the baseline's
                iteration, on this operator; noise-free views: no noise weights)
  mart:L[:W]    multiplicative ART, view by view (block-iterative SMART: each voxel times
                exp(L * the column-weighted mean of log(b / A x) over its rays)), from a uniform
                start inside the hull. Its limit on consistent views is the volume of least
                cross-entropy to that start, which is the product of the views' profiles where
                those are two. W > 0: a TV-denoising step of weight W d before each sweep (10
                projected dual steps, warm). Noise-free views: no noise weights.
  spline:W      x a cubic B-spline field with knots 2 voxels apart in each axis (a band limit:
                an eighth of the unknowns), + W TV(x)

The data term is our energy's (docs/reconstruction.md, "The energy the TV solvers minimise"):
1/2 sum_i m_i (A x - b)_i^2 with m_i SART's row weight 1/(A 1)_i times the pixel's noise
weight, and W means what `solver.tv_weight` means (alpha = W d c: d the largest mean density
along a ray that meets the hull, c the mean column sum in the hull). x >= 0, x = 0 outside the
visual hull. The solver is Chambolle-Pock (primal-dual) with diagonal preconditioning
(Pock & Chambolle 2011), --iterations steps. The projector is ASTRA's 2-D `line` matrix, slice
by slice (orthographic rings about y: astra_compare.py), so the data come from our renderer and
the solve from another operator, as in the tables.

Noise-free recordings (optical depth): unit noise weights, and the hull of astra_table.py (2 %
of each view's peak, dilated 1 px). Photon-limited recordings: --inputs RECON_DIR, a recon run
with `--set output.inputs=true`, gives the optical depth and hull our solvers used; the noise
weight is that of the input's model up to the read noise, (F - D) exp(-tau) from the recording's
flat_field/ and dark_frame/ and the 3x3-smoothed tau (shot noise only).

It is a bound: the weights are swept by hand against the truth (oracle) and the solves run to
convergence on one core; no preset does this.

Usage: tools/bench/prior_bound.py SYNTH_DIR OUT --frames 3 5 [--inputs RECON_DIR]
         [--iterations 300] [--tomofluid build/tools/tomofluid] PRIOR [PRIOR ...]
Writes OUT/PRIOR/ (volumes in the truth layout) and prints `tomofluid eval`'s line per prior.
Needs: pip install astra-toolbox numpy scipy pyyaml pillow
"""
import argparse
import os
import subprocess
import sys
import time

import astra
import numpy as np
import scipy.sparse as sp
import yaml
from PIL import Image
from scipy import ndimage

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from astra_compare import view_angles  # noqa: E402
from astra_table import load_frames, load_inputs, orientation  # noqa: E402


def y_major(shape):
    """The permutation matrix from the (z, y, x) flattening to y-major (one (z, x) slice after
    another), in which the slice matrices stack."""
    nz, ny, nx = shape
    n = nz * ny * nx
    to_y = np.arange(n).reshape(nz, ny, nx).transpose(1, 0, 2).ravel()
    return sp.csr_matrix((np.ones(n), (np.arange(n), to_y)), shape=(n, n))


def system_matrix(pid, shape):
    mid = astra.projector.matrix(pid)
    slice_matrix = sp.csr_matrix(astra.matrix.get(mid))
    astra.matrix.delete(mid)
    return (sp.kron(sp.identity(shape[1]), slice_matrix, format="csr") @ y_major(shape)).tocsr()


def rays(views, ny):
    """The views' pixels in the system matrix's row order: per y slice, the views' rows."""
    return np.concatenate([np.concatenate([v[ny - 1 - iy] for v in views]) for iy in range(ny)])


def bspline_matrix(n, spacing):
    """n samples of a cubic B-spline series with knots `spacing` samples apart (clamped ends)."""
    m = int(np.ceil((n - 1) / spacing)) + 1
    rows, cols, vals = [], [], []
    for i in range(n):
        p = i / spacing
        for j in range(int(np.floor(p)) - 1, int(np.floor(p)) + 3):
            t = abs(p - j)
            wt = 2 / 3 - t * t + t ** 3 / 2 if t < 1 else ((2 - t) ** 3 / 6 if t < 2 else 0.0)
            if wt > 0:
                rows.append(i)
                cols.append(min(max(j, 0), m - 1))
                vals.append(wt)
    return sp.csr_matrix((vals, (rows, cols)), shape=(n, m))


def grad(x):
    g = np.zeros((3,) + x.shape)
    g[0, :, :, :-1] = x[:, :, 1:] - x[:, :, :-1]
    g[1, :, :-1, :] = x[:, 1:, :] - x[:, :-1, :]
    g[2, :-1, :, :] = x[1:, :, :] - x[:-1, :, :]
    return g


def grad_t(g):
    """The adjoint of grad (minus the divergence)."""
    d = np.zeros(g.shape[1:])
    d[:, :, :-1] -= g[0, :, :, :-1]
    d[:, :, 1:] += g[0, :, :, :-1]
    d[:, :-1, :] -= g[1, :, :-1, :]
    d[:, 1:, :] += g[1, :, :-1, :]
    d[:-1, :, :] -= g[2, :-1, :, :]
    d[1:, :, :] += g[2, :-1, :, :]
    return d


def shifted(axis):
    """Index tuples (from 1, to n - 1) along `axis` (0: x, the last array axis)."""
    hi, lo = [slice(None)] * 3, [slice(None)] * 3
    hi[2 - axis], lo[2 - axis] = slice(1, None), slice(None, -1)
    return tuple(hi), tuple(lo)


def back_diff(f, axis):
    hi, lo = shifted(axis)
    o = np.zeros_like(f)
    o[hi] = f[hi] - f[lo]
    return o


def back_diff_t(f, axis):
    """The adjoint of back_diff."""
    hi, lo = shifted(axis)
    o = np.zeros_like(f)
    o[hi] += f[hi]
    o[lo] -= f[hi]
    return o


# The symmetrised gradient's six components: xx, yy, zz, then xy, xz, yz (each counted twice in
# the Frobenius norm, which the dual ball's norm below accounts for).
PAIRS = ((0, 1), (0, 2), (1, 2))


def sym_grad(v):
    e = np.zeros((6,) + v.shape[1:])
    for a in range(3):
        e[a] = back_diff(v[a], a)
    for k, (a, c) in enumerate(PAIRS):
        e[3 + k] = 0.5 * (back_diff(v[a], c) + back_diff(v[c], a))
    return e


def sym_grad_t(e):
    v = np.zeros((3,) + e.shape[1:])
    for a in range(3):
        v[a] = back_diff_t(e[a], a)
    for k, (a, c) in enumerate(PAIRS):
        v[a] += 0.5 * back_diff_t(e[3 + k], c)
        v[c] += 0.5 * back_diff_t(e[3 + k], a)
    return v


def project_ball(p, radius, off_diagonal_from=None):
    """p onto {|p_voxel| <= radius}; with off_diagonal_from, the components from there on count
    half (the dual norm of the Frobenius norm that counts them twice)."""
    if radius <= 0:
        return np.zeros_like(p)
    sq = p ** 2
    if off_diagonal_from is not None:
        sq[off_diagonal_from:] *= 0.5
    return p / np.maximum(1.0, np.sqrt(sq.sum(0)) / radius)


def solve_art(a, b, hull, prior, iterations, nviews, width):
    """Cyclic SART (additive) or MART (multiplicative) sweeps, view by view, inside the hull."""
    kind, lam = prior[0], prior[1]
    view = (np.arange(a.shape[0]) % (nviews * width)) // width
    inside = hull.ravel().astype(np.float64)
    blocks = []
    for v in range(nviews):
        av = a[view == v].tocsr()
        row = np.asarray(av.sum(axis=1)).ravel()
        col = np.asarray(av.sum(axis=0)).ravel() * inside
        blocks.append((av, av.T.tocsr(), b[view == v],
                       np.where(row > 0, 1 / np.maximum(row, 1e-30), 0),
                       np.where(col > 0, 1 / np.maximum(col, 1e-30), 0), row > 0))
    if kind == "sart":
        x = np.zeros(a.shape[1])
    else:  # uniform inside the hull, with the views' total: sum A x = sum b
        x = inside * (b.sum() / max((a @ inside).sum(), 1e-30))
    floor = 1e-6 * max(b.max(), 1e-30)
    tv = prior[2] if len(prior) > 2 else 0.0
    if tv > 0:
        length = np.asarray(a.sum(axis=1)).ravel()
        d_scale = np.max(b[length > 0] / length[length > 0])  # as solve()'s
        shape = hull.shape
        pdual = np.zeros((3,) + shape)
    for _ in range(iterations):
        if tv > 0:  # x <- argmin_y 1/2 |y - x|^2 + tv d TV(y): projected dual steps, warm
            xs = x.reshape(shape)
            lam_tv = tv * d_scale
            for _k in range(10):
                step = grad(xs / lam_tv - grad_t(pdual))
                pdual = project_ball(pdual + step / 12.0, 1.0)
            x = (np.maximum(xs - lam_tv * grad_t(pdual), 1e-6 * d_scale) * hull).ravel()
        for av, av_t, bv, inv_row, inv_col, meets in blocks:
            ax = av @ x
            if kind == "sart":
                x = np.maximum(x + lam * inv_col * (av_t @ (inv_row * (bv - ax))), 0.0)
            else:
                ratio = np.where(meets, np.log(np.maximum(bv, floor) / np.maximum(ax, floor)), 0.0)
                x = x * np.exp(np.clip(lam * inv_col * (av_t @ ratio), -30, 30)) * inside
    return x


def solve(a, b, m, hull, prior, iterations, shape):
    """Chambolle-Pock on 1/2 |A x - b|^2_m + prior, x = S z >= 0 inside the hull."""
    kind, weights = prior[0], prior[1:]
    nz, ny, nx = shape
    mask = hull.ravel().astype(np.float64)
    if kind == "spline":
        s = sp.kron(sp.kron(bspline_matrix(nz, 2), bspline_matrix(ny, 2)), bspline_matrix(nx, 2))
    else:
        s = sp.identity(mask.size, format="csr")
    s = (sp.diags(mask) @ s).tocsr()
    s = s[:, np.asarray(abs(s).sum(axis=0)).ravel() > 0].tocsr()  # the unknowns the hull meets
    row = np.asarray(abs(a).sum(axis=1)).ravel()
    col = np.asarray(abs(a).sum(axis=0)).ravel()
    meets = row > 0
    d_scale = np.max(b[meets] / row[meets])
    c_scale = col[mask > 0].mean()
    alphas = [w * d_scale * c_scale for w in weights]
    sqrt_m = np.sqrt(m)
    bs = (sp.diags(sqrt_m) @ a @ s).tocsr()  # the data rows, weighted, on the unknowns z
    bs_t = bs.T.tocsr()
    s_t = s.T.tocsr()
    cb = sqrt_m * b
    b_row = np.asarray(abs(bs).sum(axis=1)).ravel()
    b_col = np.asarray(abs(bs).sum(axis=0)).ravel()
    s_col = np.asarray(abs(s).sum(axis=0)).ravel()
    # The regularisers' rows are scaled by gam, which balances their step sizes against the data
    # rows' (the weights 1/(A 1) make those small); the dual balls shrink by the same factor.
    gam = float(b_col.mean()) / 6.0
    tgv = kind == "tgv"
    sig_b = np.where(b_row > 0, 1.0 / np.maximum(b_row, 1e-30), 0.0)
    tau_z = 1.0 / (b_col + 6.0 * gam * s_col)  # |grad S| column sums <= 6 |S| column sums
    sig_p = 1.0 / (gam * (3.0 if tgv else 2.0))  # |S| row sums <= 1 (B-spline partition of unity)
    tau_v, sig_q = 1.0 / (gam * 5.0), 1.0 / (gam * 2.0)
    z = np.zeros(s.shape[1])
    zb = z.copy()
    y = np.zeros_like(b)
    p = np.zeros((3,) + shape)
    v = np.zeros((3,) + shape) if tgv else 0.0
    vb = v
    q = np.zeros((6,) + shape) if tgv else None
    for _ in range(iterations):
        y = (y + sig_b * (bs @ zb - cb)) / (1.0 + sig_b)
        xb = (s @ zb).reshape(shape)
        p = p + sig_p * gam * (grad(xb) - vb)
        if kind == "l2":  # prox of the conjugate of (a / 2 g^2) |w|^2: p / (1 + sigma g^2 / a)
            p = p / (1.0 + sig_p * gam * gam / max(alphas[0] / d_scale, 1e-300))
        elif kind == "huber":  # conjugate of (a / g) H_{g delta}: shrink, then the ball
            p = project_ball(p / (1.0 + sig_p * gam * gam * weights[1] * d_scale / alphas[0]),
                             alphas[0] / gam)
        else:
            p = project_ball(p, alphas[0] / gam)
        if tgv:
            q = project_ball(q + sig_q * gam * sym_grad(vb), alphas[1] / gam, off_diagonal_from=3)
        z_old, v_old = z, v
        z = np.maximum(z - tau_z * (bs_t @ y + gam * (s_t @ grad_t(p).ravel())), 0.0)
        zb = 2 * z - z_old
        if tgv:
            v = v - tau_v * gam * (sym_grad_t(q) - p)
            vb = 2 * v - v_old
    return (s @ z).reshape(shape)


def main():
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("synth")
    ap.add_argument("out")
    ap.add_argument("priors", nargs="+",
                    help="tv:W | tgv:W1:W0 | l2:W | huber:W:D | sart:L | mart:L[:W] | spline:W")
    ap.add_argument("--frames", type=int, nargs="+", required=True)
    ap.add_argument("--inputs", default="")
    ap.add_argument("--iterations", type=int, default=300)
    ap.add_argument("--tomofluid", default="build/tools/tomofluid")
    a = ap.parse_args()
    rig = yaml.safe_load(open(os.path.join(a.synth, "rig.yaml")))
    truth_meta = yaml.safe_load(open(os.path.join(a.synth, "truth", "volumes.yaml")))
    first = truth_meta["frames"][0]  # the geometry check's frame (astra_table.py's)
    truth0 = np.load(os.path.join(a.synth, "truth", "density", f"frame_{first:06d}.npy"))
    shape = truth0.shape
    h = rig["volume"]["voxel_size_m"]
    angles = view_angles(rig)
    if a.inputs:
        images, hulls = load_inputs(a.inputs, rig, a.frames)
        if any(hv is None for hv in hulls):
            sys.exit(f"{a.inputs}/inputs/hull: missing (that run had no visual hull)")
        rec = os.path.join(a.synth, "recording")
        flats = [np.array(Image.open(os.path.join(rec, sub, c["name"] + ".tiff")), dtype=np.float64)
                 for sub in ("flat_field", "dark_frame") for c in rig["cameras"]]
        ncam = len(rig["cameras"])
        light = [f - d for f, d in zip(flats[:ncam], flats[ncam:])]
    else:
        images, hulls = load_frames(a.synth, rig, a.frames), [None] * len(a.frames)
    vol_geom = astra.create_vol_geom(shape[0], shape[2])
    views0 = (load_inputs(a.inputs, rig, [first])[0] if a.inputs
              else load_frames(a.synth, rig, [first]))[0]
    _, _, pid = orientation(truth0, views0, angles, h, vol_geom, "line", bool(a.inputs))
    sysm = system_matrix(pid, shape)
    row = np.asarray(sysm.sum(axis=1)).ravel()
    inv_row = np.where(row > 0, 1.0 / np.maximum(row, 1e-30), 0.0)
    problems = []
    for views, hull in zip(images, hulls):
        b = rays([v / h for v in views], shape[1])
        if a.inputs:
            # (a dead pixel's F - D may be < 0)
            noise = rays([np.maximum(lt, 0.0)
                          * np.exp(-np.maximum(ndimage.uniform_filter(v, 3), 0.0))
                          for lt, v in zip(light, views)], shape[1])
            noise /= noise.max()
        else:
            noise = np.ones_like(b)
            sil = [ndimage.binary_dilation(v > 0.02 * v.max(), iterations=1) for v in views]
            background = rays([(~s).astype(np.float64) for s in sil], shape[1])
            hull = ((sysm.T @ background) <= 1e-6).reshape(shape)
        problems.append((b, noise * inv_row, hull))
    for spec in a.priors:
        parts = spec.split(":")
        prior = (parts[0],) + tuple(float(w) for w in parts[1:])
        if (parts[0] not in ("tv", "tgv", "spline", "l2", "huber", "sart", "mart")
                or len(prior) != (3 if parts[0] in ("tgv", "huber") else 2)
                and not (parts[0] == "mart" and len(prior) == 3)):
            sys.exit(f"{spec}: a prior is tv:W, tgv:W1:W0, l2:W, huber:W:D, sart:L, mart:L[:W] "
                     "or spline:W")
        name = spec.replace(":", "_")
        out = os.path.join(a.out, name)
        os.makedirs(os.path.join(out, "density"), exist_ok=True)
        t0 = time.process_time()
        for f, (b, m, hull) in zip(a.frames, problems):
            if prior[0] in ("sart", "mart"):
                width = len(b) // (len(angles) * shape[1])  # pixels per view row
                x = solve_art(sysm, b, hull, prior, a.iterations, len(angles), width).reshape(shape)
            else:
                x = solve(sysm, b, m, hull, prior, a.iterations, shape)
            np.save(os.path.join(out, "density", f"frame_{f:06d}.npy"), x.astype(np.float32))
        cpu = (time.process_time() - t0) / len(a.frames)
        with open(os.path.join(out, "volumes.yaml"), "w") as fo:
            fo.write(f"# tools/bench/prior_bound.py {spec}, {a.iterations} iterations, "
                     f"{cpu:.1f} CPU s/frame\n")
            meta = {"grid": truth_meta["grid"], "frames": a.frames, "velocity": False}
            fo.write(yaml.safe_dump(meta, default_flow_style=None))
        ev = subprocess.run([a.tomofluid, "-q", "eval", "--truth", os.path.join(a.synth, "truth"),
                             "--recon", out, "--name", name],
                            check=True, capture_output=True, text=True).stdout
        print(ev.splitlines()[1], f"  {cpu:.1f} CPU s/frame", flush=True)


if __name__ == "__main__":
    main()
