"""Runs in a separate venv with opencv-contrib: cv2.ximgproc ContourFitting on contour pairs.

Input npz: src (m, N, 2), dst (m, N, 2). Output npz: phi, scale, seconds (per pair).
Kept apart because opencv-contrib-python and opencv-python-headless cannot share a venv.
"""

import sys
import time

import cv2
import numpy as np

data = np.load(sys.argv[1])
src, dst = data["src"], data["dst"]
n = src.shape[1]
fit = cv2.ximgproc.createContourFitting(n, int(data["fd"]))
phi, scale, secs = [], [], []
for a, b in zip(src, dst, strict=False):
    a32 = a.reshape(-1, 1, 2).astype(np.float32)
    b32 = b.reshape(-1, 1, 2).astype(np.float32)
    t = time.perf_counter()
    alpha_phi_st, _dist = fit.estimateTransformation(a32, b32, fdContour=False)
    secs.append(time.perf_counter() - t)
    v = np.asarray(alpha_phi_st).ravel()
    phi.append(v[1])
    scale.append(v[2])
np.savez(sys.argv[2], phi=np.array(phi), scale=np.array(scale), seconds=np.array(secs))
