"""Independent check of `shockdic calibrate` with OpenCV on the same dot centres.

Development aid only (not a dependency of the crate):
    pip install opencv-python-headless numpy
    cargo run --release --example calib_synthetic -- study 20 /tmp/study.json
    python3 examples/opencv_compare.py /tmp/study.json k1
    python3 examples/opencv_compare.py /tmp/moderate.json k1,k2,p1,p2
Runs cv2.calibrateCamera per camera, then cv2.stereoCalibrate refining intrinsics and
extrinsics jointly (CALIB_USE_INTRINSIC_GUESS), and prints the same error measures as the
Rust example next to shockdic's.
"""
import json
import sys

import cv2
import numpy as np

d = json.load(open(sys.argv[1]))
free = sys.argv[2].split(",") if len(sys.argv) > 2 else ["k1", "k2", "p1", "p2"]
flags = 0
if "k1" not in free:
    flags |= cv2.CALIB_FIX_K1
if "k2" not in free:
    flags |= cv2.CALIB_FIX_K2
if "k3" not in free:
    flags |= cv2.CALIB_FIX_K3
if "p1" not in free or "p2" not in free:
    flags |= cv2.CALIB_ZERO_TANGENT_DIST
obj = np.array(d["object_points"], np.float32)
size = tuple(d["size"])
# CORRECTED=1: the centres with shockdic's perspective-bias correction (adjustment alone).
import os
key = "image_points_corrected" if os.environ.get("CORRECTED") else "image_points"
views = [v for v in d[key] if len(v) == 2 and all(len(c) == len(obj) for c in v)]
imgs = [[np.array(v[c], np.float32).reshape(-1, 1, 2) for v in views] for c in range(2)]
objs = [obj.reshape(-1, 1, 3)] * len(views)
crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 500, 1e-15)
Ks, Ds = [], []
for c in range(2):
    rms, K, D, _, _ = cv2.calibrateCamera(objs, imgs[c], size, None, None, flags=flags, criteria=crit)
    Ks.append(K)
    Ds.append(D)
    print(f"opencv calibrateCamera cam{c}: rms {rms:.4f}")
rms, K0, D0, K1, D1, R, T, _, _ = cv2.stereoCalibrate(
    objs, imgs[0], imgs[1], Ks[0], Ds[0], Ks[1], Ds[1], size,
    flags=flags | cv2.CALIB_USE_INTRINSIC_GUESS, criteria=crit)
truth = d["truth"]
Rt = np.array(truth["stereo"]["R"])
Tt = np.array(truth["stereo"]["T"])
sd = d["shockdic"]


def rot_err_deg(Ra, Rb):
    c = (np.trace(Ra @ Rb.T) - 1) / 2
    return np.degrees(np.arccos(np.clip(c, -1, 1)))


print(f"{'':10s} {'fx rel':>10s} {'fy rel':>10s} {'pp px':>8s} | {'fx rel':>10s} {'fy rel':>10s} {'pp px':>8s}")
for name, cams, R_, T_, r in [
    ("opencv", [(K0[0, 0], K0[1, 1], K0[0, 2], K0[1, 2]), (K1[0, 0], K1[1, 1], K1[0, 2], K1[1, 2])], R, T.ravel(), rms),
    ("shockdic", [(c["fx"], c["fy"], c["cx"], c["cy"]) for c in sd["cameras"]], np.array(sd["stereo"]["R"]),
     np.array(sd["stereo"]["T"]), sd["rms_px"]),
]:
    row = []
    for c in range(2):
        t = truth["cameras"][c]
        fx, fy, cx, cy = cams[c]
        row.append(f"{fx / t['fx'] - 1:+10.2e} {fy / t['fy'] - 1:+10.2e} {np.hypot(cx - t['cx'], cy - t['cy']):8.3f}")
    print(f"{name:10s} {' | '.join(row)} | |T| rel {np.linalg.norm(T_) / np.linalg.norm(Tt) - 1:+.2e}"
          f"  rot {rot_err_deg(R_, Rt):.2e} deg  rms {r:.4f} px")
