#!/usr/bin/env python3
"""The ASTRA Toolbox's 2-D CPU SART with a visual hull, as a Table-1 row on a whole recording:
every frame reconstructed slice by slice (astra_compare.py explains why an orthographic ring about
y splits into 2-D problems, and checks the geometry), written in the truth/ layout so that
`tomofluid eval` scores it exactly as it scores `tomofluid recon`.

The hull is ours (configs/recon/balanced.yaml visual_hull): a pixel is silhouette when it is above
--hull-threshold of its view's maximum, silhouettes grow by --hull-dilate pixels, and a voxel that
some view sees as background is carved. It is passed to ASTRA as the reconstruction mask (carved
voxels stay 0) and applied to the result.

Photon-limited (intensity) recordings: --inputs RECON_DIR reads the optical depth that a
`tomofluid recon` run with `--set output.inputs=true` solved on (inputs/CAMERA/frame_*.npy: the
per-pixel flat and dark applied, bad pixels filled, τ clamped as the config says) instead of the
recording's frames, and that run's visual hull (inputs/hull/frame_*.npy, carved from the
noise-gated views) instead of thresholding the images here, so that ASTRA and our solvers see
identical input. (Without it an intensity recording is refused: its frames are counts, not τ.)

Oracle tuning (--tune): every (sweeps, relaxation) pair of --grid-sweeps x --grid-relax is run on
all frames and scored by the volume PSNR against the truth (as `tomofluid eval` computes it: the
peak of the whole truth sequence over the rms error, the mean over frames); the best pair is
written to OUT and evaluated. The tuning sees the truth, so it is an upper bound of what ASTRA's
SART reaches on the recording.

Usage: python3 tools/bench/astra_table.py SYNTH_DIR OUT [--frames N] [--sweeps 40] [--relax 1.0]
         [--no-hull] [--projector line|strip|linear] [--inputs RECON_DIR]
         [--tune --grid-sweeps 10 20 40 80 --grid-relax 0.5 1.0 1.5 1.9]
         [--tomofluid build/tools/tomofluid]
Prints one line per run (sweeps, relaxation, mean vol PSNR, CPU s/frame) and, for the row
written, `tomofluid eval`'s table line.
Needs: python3 -m pip install astra-toolbox numpy pillow pyyaml scipy
"""
import argparse
import os
import subprocess
import sys
import time

import astra
import numpy as np
import yaml
from PIL import Image
from scipy import ndimage

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from astra_compare import view_angles, vectors  # noqa: E402


def load_inputs(recon_dir, rig, frames):
    """The optical depth and hull of a recon run with output.inputs (see the module's doc)."""
    images, hulls = [], []
    for f in frames:
        images.append([np.load(os.path.join(recon_dir, "inputs", c["name"], f"frame_{f:06d}.npy")).astype(np.float32)
                       for c in rig["cameras"]])
        hp = os.path.join(recon_dir, "inputs", "hull", f"frame_{f:06d}.npy")
        hulls.append(np.load(hp) > 0.5 if os.path.exists(hp) else None)
    return images, hulls


def load_frames(synth, rig, frames):
    meta = yaml.safe_load(open(os.path.join(synth, "recording", "recording.yaml")))
    if meta.get("quantity", "optical_depth") != "optical_depth":
        sys.exit(f"{synth}/recording holds {meta.get('quantity')}, not optical depth: run recon with "
                 "--set output.inputs=true and pass its folder as --inputs")
    images = []
    for f in frames:
        images.append([np.array(Image.open(os.path.join(synth, "recording", c["name"], f"frame_{f:06d}.tiff")),
                                dtype=np.float32) for c in rig["cameras"]])
    return images


def hull_masks(views, ny, pg, vol_geom, pid, threshold, dilate):
    """Per y slice, the 2-D mask (nz, nx) of voxels that no view sees as background."""
    sil = []
    for im in views:
        s = im > threshold * im.max()
        if dilate > 0:
            s = ndimage.binary_dilation(s, iterations=dilate)
        sil.append(s)
    masks = []
    for iy in range(ny):
        background = np.stack([~s[ny - 1 - iy] for s in sil]).astype(np.float32)
        bid, bp = astra.create_backprojection(background, pid)
        astra.data2d.delete(bid)
        masks.append(bp <= 1e-6)
    return masks


def sart_frame(views, shape, h, pg, vol_geom, pid, sweeps, relax, masks):
    nz, ny, nx = shape
    rec = np.zeros(shape, np.float32)
    for iy in range(ny):
        sino = np.stack([im[ny - 1 - iy] for im in views]) / h
        if masks is not None and not masks[iy].any():
            continue
        sid = astra.data2d.create("-sino", pg, sino)
        rid = astra.data2d.create("-vol", vol_geom, 0.0)
        cfg = astra.astra_dict("SART")
        cfg["ProjectorId"] = pid
        cfg["ProjectionDataId"] = sid
        cfg["ReconstructionDataId"] = rid
        cfg["option"] = {"MinConstraint": 0.0, "ProjectionOrder": "sequential", "Relaxation": relax}
        mid = None
        if masks is not None:
            mid = astra.data2d.create("-vol", vol_geom, masks[iy].astype(np.float32))
            cfg["option"]["ReconstructionMaskId"] = mid
        aid = astra.algorithm.create(cfg)
        astra.algorithm.run(aid, sweeps * len(views))
        r = astra.data2d.get(rid)
        if masks is not None:
            r = r * masks[iy]
        rec[:, iy, :] = r
        astra.algorithm.delete(aid)
        astra.data2d.delete([sid, rid] + ([mid] if mid is not None else []))
    return rec


def psnr(est, truth, peak):
    mse = np.mean((est - truth) ** 2)
    return 10 * np.log10(peak ** 2 / max(mse, 1e-300))


def orientation(truth, views, angles, h, vol_geom, projector, noisy):
    """(offset px, proj_geom, projector id) of the ray orientation whose projection of the truth
    puts each view's centre of mass where the recording has it (astra_compare.py's check, on the
    truth's slice of most mass: the middle slice may be empty, and then the check compares noise).
    Exits when even the better orientation is off by more than 0.25 px (1 px for noisy views)."""
    ny = truth.shape[1]
    width = views[0].shape[1]
    iy = int(np.argmax(truth.sum(axis=(0, 2))))
    # (clipped at 0: noisy optical depth has negative pixels, which would move the centre of mass)
    row = np.maximum(np.stack([im[ny - 1 - iy] for im in views]) / h, 0.0)
    x = np.arange(width)
    best = None
    for flip in (False, True):
        pg = astra.create_proj_geom("parallel_vec", width, vectors(angles, flip))
        pid = astra.create_projector(projector, pg, vol_geom)
        sid, sino = astra.create_sino(truth[:, iy, :], pid)
        astra.data2d.delete(sid)
        # Pixels above a tenth of their view's peak only: the noise floor of a photon-limited
        # view would pull the centre toward the middle.
        c = lambda r: ((r := np.where(r > 0.1 * r.max(-1, keepdims=True), r, 0.0)) * x).sum(-1) \
            / np.maximum(r.sum(-1), 1e-30)  # noqa: E731
        shift = np.abs(c(sino) - c(row)).max()
        print(f"geometry check (flip {flip}): centre-of-mass offset {shift:.3f} px", flush=True)
        if best is None or shift < best[0]:
            best = (shift, pg, pid)
    # Noisy views (photon-limited) move a centre of mass by a fraction of a pixel; the wrong
    # orientation is several pixels off.
    if best[0] > (1.0 if noisy else 0.25):
        sys.exit(f"geometry check failed: centre-of-mass offset {best[0]:.3f} px")
    return best


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("synth")
    ap.add_argument("out")
    ap.add_argument("--frames", type=int, default=0, help="first N frames (0: all)")
    ap.add_argument("--sweeps", type=int, default=40)
    ap.add_argument("--relax", type=float, default=1.0)
    ap.add_argument("--no-hull", action="store_true")
    ap.add_argument("--projector", default="line", help="ASTRA 2-D CPU projector: line | strip | linear")
    ap.add_argument("--hull-threshold", type=float, default=0.02)
    ap.add_argument("--hull-dilate", type=int, default=1)
    ap.add_argument("--inputs", default="", help="a recon output folder with inputs/ (output.inputs): its "
                    "optical depth and hull")
    ap.add_argument("--tune", action="store_true")
    ap.add_argument("--grid-sweeps", type=int, nargs="+", default=[10, 20, 40, 80])
    ap.add_argument("--grid-relax", type=float, nargs="+", default=[0.5, 1.0, 1.5, 1.9])
    ap.add_argument("--name", default="astra-sart")
    ap.add_argument("--tomofluid", default="build/tools/tomofluid")
    a = ap.parse_args()

    rig = yaml.safe_load(open(os.path.join(a.synth, "rig.yaml")))
    truth_meta = yaml.safe_load(open(os.path.join(a.synth, "truth", "volumes.yaml")))
    frames = truth_meta["frames"][: a.frames or None]
    truths = [np.load(os.path.join(a.synth, "truth", "density", f"frame_{f:06d}.npy")) for f in frames]
    nz, ny, nx = truths[0].shape
    peak = max(float(t.max()) for t in truths)
    h = rig["volume"]["voxel_size_m"]
    angles = view_angles(rig)
    hulls = None
    if a.inputs:
        images, hulls = load_inputs(a.inputs, rig, frames)
    else:
        images = load_frames(a.synth, rig, frames)
    vol_geom = astra.create_vol_geom(nz, nx)

    _, pg, pid = orientation(truths[0], images[0], angles, h, vol_geom, a.projector, bool(a.inputs))

    if a.no_hull:
        masks = [None] * len(images)
    elif hulls is not None:
        if any(hv is None for hv in hulls):
            sys.exit(f"{a.inputs}/inputs/hull: missing (that run had no visual hull); pass --no-hull")
        masks = [[hv[:, iy, :] for iy in range(ny)] for hv in hulls]
    else:
        masks = [hull_masks(v, ny, pg, vol_geom, pid, a.hull_threshold, a.hull_dilate) for v in images]
    pairs = [(s, r) for s in a.grid_sweeps for r in a.grid_relax] if a.tune else [(a.sweeps, a.relax)]
    scored = []
    for sweeps, relax in pairs:
        c0 = time.process_time()
        recs = [sart_frame(v, (nz, ny, nx), h, pg, vol_geom, pid, sweeps, relax, m) for v, m in zip(images, masks)]
        cpu = (time.process_time() - c0) / len(frames)
        p = float(np.mean([psnr(r, t, peak) for r, t in zip(recs, truths)]))
        print(f"{a.name} sweeps {sweeps} relaxation {relax}: vol PSNR {p:.2f} dB, {cpu:.3f} CPU s/frame", flush=True)
        scored.append((p, sweeps, relax, cpu, recs))
    p, sweeps, relax, cpu, recs = max(scored, key=lambda s: s[0])
    os.makedirs(os.path.join(a.out, "density"), exist_ok=True)
    for f, r in zip(frames, recs):
        np.save(os.path.join(a.out, "density", f"frame_{f:06d}.npy"), r.astype(np.float32))
    with open(os.path.join(a.out, "volumes.yaml"), "w") as fo:
        g = truth_meta["grid"]
        fo.write(f"# ASTRA 2-D CPU SART (tools/bench/astra_table.py), {sweeps} sweeps, relaxation {relax}, "
                 f"hull {'off' if a.no_hull else 'on'}, {cpu:.3f} CPU s/frame\n")
        fo.write(yaml.safe_dump({"grid": g, "frames": frames, "velocity": False}, default_flow_style=None))
    print(f"{a.name}: best sweeps {sweeps} relaxation {relax} ({p:.2f} dB), {cpu:.3f} CPU s/frame")
    ev = subprocess.run([a.tomofluid, "-q", "eval", "--truth", os.path.join(a.synth, "truth"), "--recon", a.out,
                         "--name", a.name], check=True, capture_output=True, text=True).stdout
    print(ev, end="")


if __name__ == "__main__":
    main()
