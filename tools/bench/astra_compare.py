#!/usr/bin/env python3
"""Peer comparison: the ASTRA Toolbox's 2-D CPU SART, slice by slice, against `tomofluid recon`
on the same orthographic recording (one frame of `tomofluid synth`, views about the y axis).

Each image row of an orthographic ring rig about y sees one horizontal slice of the volume, so
the 3-D problem splits into ny independent 2-D parallel-beam problems that ASTRA's CPU code
solves (its 3-D code needs a GPU). The script first checks the geometry: ASTRA's forward
projection of the true slice must reproduce our recorded image row.

Usage: python3 tools/bench/astra_compare.py SYNTH_DIR [--frame 0] [--sweeps 40] [--tomofluid PATH]
Needs: python3 -m pip install astra-toolbox numpy pillow pyyaml
"""
import argparse
import os
import subprocess
import sys
import tempfile
import time

import astra
import numpy as np
import yaml
from PIL import Image


def load_rig(path):
    with open(path) as f:
        return yaml.safe_load(f)


def view_angles(rig):
    """Angle phi of each camera from its rotation vector (rotation about world y)."""
    angles = []
    for cam in rig["cameras"]:
        if cam["model"] != "orthographic":
            sys.exit(f"{cam['name']}: model {cam['model']}, this comparison needs orthographic views")
        r = np.array(cam["rt_cam_from_world"][:3])
        theta = np.linalg.norm(r)
        # R_cam_from_world row 2 is the viewing direction (sin phi, 0, cos phi) in world.
        k = r / theta if theta > 0 else np.array([0, 1, 0])
        K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
        R = np.eye(3) + np.sin(theta) * K + (1 - np.cos(theta)) * K @ K
        z = R[2]
        angles.append(np.arctan2(z[0], z[2]))
    return np.array(angles)


def vectors(angles, flip):
    """ASTRA parallel_vec rows (ray, detector centre, pixel step) in voxel units.
    ASTRA's 2-D volume is (rows, cols) = (z, x); flip says whether ASTRA's Y is -z or +z."""
    s = -1.0 if flip else 1.0
    rows = []
    for phi in angles:
        d = (np.sin(phi), s * np.cos(phi))          # ray direction (x, z)
        u = (-np.cos(phi), s * np.sin(phi))         # camera x axis: one pixel = one voxel
        rows.append([d[0], d[1], 0.0, 0.0, u[0], u[1]])
    return np.array(rows)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("synth")
    ap.add_argument("--frame", type=int, default=0)
    ap.add_argument("--sweeps", type=int, default=40)
    ap.add_argument("--tomofluid", default="build/tools/tomofluid")
    args = ap.parse_args()

    rig = load_rig(os.path.join(args.synth, "rig.yaml"))
    truth = np.load(os.path.join(args.synth, "truth", "density", f"frame_{args.frame:06d}.npy"))
    nz, ny, nx = truth.shape
    h = rig["volume"]["voxel_size_m"]
    angles = view_angles(rig)
    images = [np.array(Image.open(os.path.join(args.synth, "recording", c["name"], f"frame_{args.frame:06d}.tiff")),
                       dtype=np.float32) for c in rig["cameras"]]
    width = images[0].shape[1]
    # Our image pixel values are line integrals in optical depth (density 1/m times metres);
    # ASTRA integrates in voxel units, so divide by h.
    sinos = [np.stack([im[ny - 1 - iy] for im in images]) / h for iy in range(ny)]

    vol_geom = astra.create_vol_geom(nz, nx)
    # Our images are rendered with 3x3 sub-rays per pixel (a box blur across the pixel) and
    # ASTRA projects one line per pixel, so values differ by a few percent on sharp plumes; the
    # geometry check is therefore the position of each view's centre of mass on the detector,
    # which any flip, mirror or half-pixel shift would move.
    def centroid(rows):
        x = np.arange(rows.shape[-1])
        return (rows * x).sum(-1) / np.maximum(rows.sum(-1), 1e-30)

    iy = ny // 3
    best = None
    for flip in (False, True):
        pg = astra.create_proj_geom("parallel_vec", width, vectors(angles, flip))
        pid = astra.create_projector("line", pg, vol_geom)
        sid, sino = astra.create_sino(truth[:, iy, :], pid)
        astra.data2d.delete(sid)
        shift = np.abs(centroid(sino) - centroid(sinos[iy])).max()
        err = np.linalg.norm(sino - sinos[iy]) / max(np.linalg.norm(sinos[iy]), 1e-30)
        if best is None or shift < best[0]:
            best = (shift, err, flip, pg, pid)
    shift, err, flip, pg, pid = best
    print(f"geometry check (row {iy}): centre-of-mass offset {shift:.3f} px, relative difference "
          f"{100 * err:.1f} % (ASTRA line projector vs our supersampled render)")
    if shift > 0.25:
        sys.exit("geometry check failed: the two tools do not see the same rays")

    # ASTRA SART: one iteration = one projection; sweeps * views iterations, in view order.
    rec = np.zeros_like(truth)
    t0 = time.perf_counter()
    for iy in range(ny):
        sid = astra.data2d.create("-sino", pg, sinos[iy])
        rid = astra.data2d.create("-vol", vol_geom, 0.0)
        cfg = astra.astra_dict("SART")
        cfg["ProjectorId"] = pid
        cfg["ProjectionDataId"] = sid
        cfg["ReconstructionDataId"] = rid
        cfg["option"] = {"MinConstraint": 0.0, "ProjectionOrder": "sequential"}
        aid = astra.algorithm.create(cfg)
        astra.algorithm.run(aid, args.sweeps * len(angles))
        rec[:, iy, :] = astra.data2d.get(rid)
        astra.algorithm.delete(aid)
        astra.data2d.delete([sid, rid])
    astra_seconds = time.perf_counter() - t0

    def psnr(est):
        rng = truth.max()
        mse = np.mean(((est - truth) / rng) ** 2)
        return 10 * np.log10(1.0 / mse)

    results = [("ASTRA 2-D CPU SART (1 core)", astra_seconds, psnr(rec))]
    with tempfile.TemporaryDirectory() as tmp:
        # plane: the default plane-by-plane sweeps; False forces one pass over the volume per
        # view (the same arithmetic, for the ratio between the two schedules).
        for label, relax, hull, plane in (("tomofluid SART relax 1.0", 1.0, False, True),
                                          ("tomofluid SART relax 1.0 whole-volume", 1.0, False, False),
                                          ("tomofluid SART relax 0.5", 0.5, False, True),
                                          ("tomofluid SART 0.5 + hull", 0.5, True, True)):
            cfg = os.path.join(tmp, "cfg.yaml")
            with open(cfg, "w") as f:
                # Every key that makes this SART: a config inherits the built-in balanced preset's
                # keys it leaves out, and balanced solves by split Bregman, then the 4-D solve.
                f.write(f"solver: {{method: sart, iterations: {args.sweeps}, relaxation: {relax}, "
                        f"min_relative_change: 0.0, plane_by_plane: {str(plane).lower()}}}\n"
                        f"temporal: {{enabled: false}}\nvelocity: {{enabled: false}}\n"
                        f"novel_views: {{enabled: false}}\n"
                        f"visual_hull: {{enabled: {str(hull).lower()}}}\noutput: {{vdb: false, png: false}}\n")
            out = os.path.join(tmp, "out")
            subprocess.run([args.tomofluid, "-q", "recon", "--overwrite", "--rig", os.path.join(args.synth, "rig.yaml"),
                            "--recording", os.path.join(args.synth, "recording"), "--config", cfg,
                            "--first", str(args.frame), "--frames", "1", "--out", out], check=True)
            with open(os.path.join(out, "report.yaml")) as f:
                # The solve alone, as ASTRA's time covers its solve alone (no file I/O).
                seconds = yaml.safe_load(f)["frames"][0]["solve_s"]
            est = np.load(os.path.join(out, "density", f"frame_{args.frame:06d}.npy"))
            results.append((label + f" ({os.environ.get('OMP_NUM_THREADS', 'all')} threads)", seconds, psnr(est)))

    print(f"{nx}x{ny}x{nz} voxels, {len(angles)} views, {args.sweeps} sweeps, frame {args.frame}")
    print(f"{'solver':<52} {'seconds':>8} {'vol PSNR dB':>12} {'time / ASTRA':>13}")
    for label, seconds, p in results:
        print(f"{label:<52} {seconds:8.3f} {p:12.2f} {seconds / astra_seconds:13.3f}")


if __name__ == "__main__":
    main()
