#!/usr/bin/env python3
"""The real chessboard photographs of tests/data/chessboard-photos (issue 13): copy them from the
upstream repository, and write the corners of an independent detector (OpenCV's
findChessboardCornersSB) next to them.

    pip install opencv-python-headless numpy
    # once, from a checkout of github.com/PhotonVision/photonvision (see the README there):
    python3 tools/bench/chessboard_reference.py prepare PHOTONVISION_DIR tests/data/chessboard-photos
    # the reference corners (re-run whenever an image changes):
    python3 tools/bench/chessboard_reference.py reference tests/data/chessboard-photos

`prepare` copies the images of SOURCES (already 8-bit gray upstream) pixel for pixel: the PNGs
re-encoded losslessly (PNG compression 9), the JPEGs copied byte for byte.

`reference` runs cv2.findChessboardCornersSB (flags NORMALIZE_IMAGE | EXHAUSTIVE | ACCURACY) on
every image with the board's N x N inner corners and writes IMAGE.opencv.txt: one row per inner
corner, `index x_px y_px`, or only the header where OpenCV finds no board. The index is our
Board's (tomofluid::calib, board.hpp): ix + N iy with ix along the board's rows from the left and
iy up the print, labelled as DetectChessboard labels mrgingham's corners (the grid corner nearest
the image's top-left is ix = 0, iy = N - 1, with the grid's first row running left to right, its
more horizontal direction). Pixels: the centre of the top-left pixel is (0, 0), as OpenCV and
mrcal have it.
"""
import os
import shutil
import sys

import cv2
import numpy as np

# vendored name (camera directory / file) -> (upstream path, inner corners per side)
_PV = "test-resources/calibrationSquaresImg/"
SOURCES = {}
for _i in (0, 2, 4, 6, 8, 10, 12):
    SOURCES[f"lifecam-1280/img{_i}.png"] = (_PV + f"lifecam/2024-01-02_lifecam_1280/img{_i}.png", 10)
for _i in range(1, 26, 2):
    SOURCES[f"picam-640/img{_i}.jpg"] = (_PV + f"piCam/640_480_1/img{_i}.jpg", 7)


def prepare(src_dir, out_dir):
    for name, (source, _) in SOURCES.items():
        path = os.path.join(out_dir, name)
        os.makedirs(os.path.dirname(path), exist_ok=True)
        src = os.path.join(src_dir, source)
        if name.endswith(".png"):
            image = cv2.imread(src, cv2.IMREAD_UNCHANGED)
            if image is None or image.ndim != 2 or image.dtype != np.uint8:
                sys.exit(f"{src}: not an 8-bit gray image")
            cv2.imwrite(path, image, [cv2.IMWRITE_PNG_COMPRESSION, 9])
            if not np.array_equal(cv2.imread(path, cv2.IMREAD_UNCHANGED), image):
                sys.exit(f"{path}: not the same pixels")
        else:
            shutil.copyfile(src, path)
        print(f"{name}: from {source}")


def labelled(corners, n):
    """OpenCV's corners (any of the grid's 8 symmetries) in our Board's index order."""
    grid = corners.reshape(n, n, 2)
    best = None
    for k in range(4):
        for transpose in (False, True):
            g = np.rot90(grid, k)
            if transpose:
                g = g.transpose(1, 0, 2)
            step = g[0, 1] - g[0, 0]
            # Row 0 is the image's top row, running left to right and more horizontal than not.
            if step[0] > 0 and abs(step[0]) >= abs(step[1]):
                if best is None or g[0, 0].sum() < best[0, 0].sum():
                    best = g
    out = np.empty((n * n, 2))
    for r in range(n):  # image row r from the top -> iy = n - 1 - r
        for c in range(n):
            out[(n - 1 - r) * n + c] = best[r, c]
    return out


def reference(out_dir):
    flags = cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY
    for name, (_, n) in sorted(SOURCES.items()):
        image = cv2.imread(os.path.join(out_dir, name), cv2.IMREAD_GRAYSCALE)
        if image is None:
            sys.exit(f"{name}: cannot read")
        found, corners = cv2.findChessboardCornersSB(image, (n, n), flags=flags)
        path = os.path.join(out_dir, name + ".opencv.txt")
        with open(path, "w") as f:
            f.write(f"# {name}: {n}x{n} inner corners {'found' if found else 'not found'} by "
                    f"cv2.findChessboardCornersSB (NORMALIZE_IMAGE | EXHAUSTIVE | ACCURACY), "
                    f"opencv-python {cv2.__version__}, numpy {np.__version__}\n")
            f.write("# index x_px y_px (index = ix + N iy, iy up the print; the centre of the "
                    "top-left pixel is (0, 0))\n")
            if found:
                for index, (x, y) in enumerate(labelled(corners.reshape(-1, 2).astype(np.float64), n)):
                    f.write(f"{index} {x:.4f} {y:.4f}\n")
        print(f"{path}: {'found' if found else 'not found'}")


if __name__ == "__main__":
    if len(sys.argv) == 4 and sys.argv[1] == "prepare":
        prepare(sys.argv[2], sys.argv[3])
    elif len(sys.argv) == 3 and sys.argv[1] == "reference":
        reference(sys.argv[2])
    else:
        sys.exit(__doc__)
