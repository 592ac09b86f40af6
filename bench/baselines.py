"""OpenCV baselines beside our method on the same images.

- identification: Hu moments with cv2.matchShapes (CONTOURS_MATCH_I1) against every database
  silhouette, vs our moduli identification (8) + fine score;
- pose: cv2.ximgproc ContourFitting (opencv-contrib, run in its own venv) vs our FFT pose
  search (9)-(11), on the same (database view, scene contour) pairs.
"""

from __future__ import annotations

import subprocess
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
from common import CAMERA, table

from fd_active_recog.paths import cache_dir
from fd_active_recog.silhouette.match import pose_search
from fd_active_recog.silhouette.recognizer import SingleViewRecognizer, scene_contour

CONTRIB_PIN = "opencv-contrib-python-headless==4.12.0.88"


def contrib_python() -> Path | None:
    venv = cache_dir() / "contrib-venv"
    py = venv / "bin" / "python"
    if not py.exists():
        try:
            subprocess.run(["python3", "-m", "venv", str(venv)], check=True)
            subprocess.run([str(py), "-m", "pip", "install", "-q", "numpy==2.2.6", CONTRIB_PIN], check=True)
        except (subprocess.CalledProcessError, OSError) as exc:
            print(f"ContourFitting baseline unavailable: cannot install {CONTRIB_PIN}: {exc}")
            return None
    return py


def db_contours(db) -> np.ndarray:
    """Database contours rebuilt from the kept coefficients, in normalised coordinates (T, N, 2)."""
    n = db.n_samples
    full = np.zeros((len(db.S), n), complex)
    full[:, db.k_index] = db.S
    z = np.fft.ifft(full, axis=1)
    return np.stack([z.real, z.imag], axis=2)


def hu_signature(contours: np.ndarray) -> np.ndarray:
    """m_i = sign(h_i) log10 |h_i| of the seven Hu moments, as cv2.matchShapes computes them."""
    out = np.zeros((len(contours), 7))
    for i, c in enumerate(contours):
        h = cv2.HuMoments(cv2.moments(c.astype(np.float32))).ravel()
        with np.errstate(divide="ignore"):
            out[i] = np.sign(h) * np.log10(np.abs(h))
    return out


def twist_deg(M: np.ndarray) -> float:
    return float(np.degrees(np.arctan2(M[1, 0] - M[0, 1], M[0, 0] + M[1, 1])))


def angle_diff_deg(a: float, b: float) -> float:
    return abs((a - b + 180.0) % 360.0 - 180.0)


def compare_baselines(db, images, symmetric) -> dict:
    rec = SingleViewRecognizer(db)
    contours = db_contours(db) * 1000.0  # any common scale: Hu moments are scale-invariant
    t = time.perf_counter()
    db_hu = hu_signature(contours)
    hu_build = time.perf_counter() - t
    valid = np.isfinite(db_hu).all(axis=1)
    ours_top1 = hu_top1 = 0
    ours_ms, hu_vec_ms, hu_loop_ms = [], [], []
    pairs_src, pairs_dst, truth_phi, our_phi, our_pose_s, weights = [], [], [], [], [], []
    for idx, ti in enumerate(images):
        scene, m = ti.scene, ti.model
        r = rec.recognize(scene.image, CAMERA)
        ours_ms.append(r.timings_ms["total"])
        ours_top1 += bool(r.candidates) and r.candidates[0].object == m.name
        if r.contour is None or r.contour.points is None:
            continue
        # Hu moments: vectorised I1 against the whole database (what matchShapes computes)
        sc = scene_contour(r.contour.polygon, CAMERA, db.n_samples)
        z = np.fft.ifft(sc.Z)
        pts = np.stack([z.real, z.imag], axis=1) * 1000.0
        t = time.perf_counter()
        h = hu_signature(pts[None])[0]
        with np.errstate(divide="ignore", invalid="ignore"):
            I1 = np.nansum(np.abs(1.0 / db_hu - 1.0 / h), axis=1)
        I1[~valid] = np.inf
        hu_vec_ms.append((time.perf_counter() - t) * 1e3)
        hu_top1 += db.object_names[db.view_object[int(np.argmin(I1))]] == m.name
        if idx < 5:  # the real cv2.matchShapes, timed over the whole database
            t = time.perf_counter()
            p32 = pts.astype(np.float32)
            for c in contours:
                cv2.matchShapes(p32, c.astype(np.float32), cv2.CONTOURS_MATCH_I1, 0)
            hu_loop_ms.append((time.perf_counter() - t) * 1e3)
        # Pose pairs: the best database view of the true object, for both estimators.
        if m.name in symmetric:
            continue
        cand = [c for c in r.candidates if c.object == m.name]
        if not cand:
            continue
        row = int(db.lookup[db.object_names.index(m.name), cand[0].view])
        R_vcam_obj_true = sc.R_cam_vcam.T @ scene.T_cam_obj[:3, :3]
        truth_phi.append(twist_deg(R_vcam_obj_true @ rec.R_dbcam_obj[cand[0].view].T))
        t = time.perf_counter()
        _, q, _ = pose_search(sc.Z[db.k_index], db.S[row : row + 1], db.k_index, db.n_samples)
        our_pose_s.append(time.perf_counter() - t)
        our_phi.append(float(np.degrees(np.angle(q[0]))))
        pairs_src.append(contours[row])
        pairs_dst.append(pts - pts.mean(axis=0))
        weights.append(1)
    n = len(images)
    print(f"\n## Baselines ({n} images, {len(db.view_object)} database silhouettes)")
    rows = [
        {"identifier": "ours (8)+(10)", "top1": ours_top1 / n, "ms_per_image_med": float(np.median(ours_ms))},
        {"identifier": "Hu moments, vectorised I1", "top1": hu_top1 / n,
         "ms_per_image_med": float(np.median(hu_vec_ms))},
        {"identifier": "cv2.matchShapes loop", "top1": hu_top1 / n, "ms_per_image_med": float(np.median(hu_loop_ms))},
    ]
    print(table(rows, ["identifier", "top1", "ms_per_image_med"]))
    out = {"ours_top1": ours_top1 / n, "hu_top1": hu_top1 / n, "hu_db_seconds": hu_build,
           "ours_ms_med": float(np.median(ours_ms)), "hu_vectorised_ms_med": float(np.median(hu_vec_ms)),
           "matchshapes_loop_ms_med": float(np.median(hu_loop_ms))}
    our_err = [angle_diff_deg(a, b) for a, b in zip(our_phi, truth_phi, strict=False)]
    py = contrib_python()
    if py is not None and pairs_src:
        with tempfile.TemporaryDirectory() as tmp:
            src = Path(tmp) / "in.npz"
            dst = Path(tmp) / "out.npz"
            fd = np.int64(min(db.K, db.n_samples // 2 - 1))  # ContourFitting allows at most N/2 - 1
            np.savez(src, src=np.array(pairs_src), dst=np.array(pairs_dst), fd=fd)
            worker = Path(__file__).with_name("contour_fitting_worker.py")
            subprocess.run([str(py), str(worker), str(src), str(dst)], check=True)
            res = np.load(dst)
            cf_phi, cf_s = res["phi"], res["seconds"]
        # ContourFitting reports the angle with the opposite sense to ours: take the better sign.
        errs = {
            sgn: [angle_diff_deg(sgn * np.degrees(p), t) for p, t in zip(cf_phi, truth_phi, strict=False)]
            for sgn in (1, -1)
        }
        sgn = min(errs, key=lambda s: np.median(errs[s]))
        cf_err = errs[sgn]
        rows = [
            {"pose estimator": "ours (9)-(11) FFT", "inplane_err_med_deg": float(np.median(our_err)),
             "inplane_err_p90_deg": float(np.percentile(our_err, 90)),
             "ms_per_candidate_med": 1e3 * float(np.median(our_pose_s))},
            {"pose estimator": "ContourFitting", "inplane_err_med_deg": float(np.median(cf_err)),
             "inplane_err_p90_deg": float(np.percentile(cf_err, 90)),
             "ms_per_candidate_med": 1e3 * float(np.median(cf_s))},
        ]
        print(table(rows, ["pose estimator", "inplane_err_med_deg", "inplane_err_p90_deg",
                           "ms_per_candidate_med"]))
        ratio = float(np.median(cf_s) / np.median(our_pose_s))
        print(f"pose step speed-up vs ContourFitting: {ratio:.1f}x on {len(our_err)} pairs "
              f"(ContourFitting angle sign {sgn:+d})")
        out.update(ours_pose_err_med=float(np.median(our_err)), cf_pose_err_med=float(np.median(cf_err)),
                   pose_speedup=ratio)
    return out
