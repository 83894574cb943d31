#!/usr/bin/env python3
"""Reference normalised fibre lengths of gait2392 over a range of motion, for the muscle-tendon
calibration of Modenese et al. (2016, J Biomech 49:141-148): data/model/calibration_gait2392.csv.

Run by a developer with ../shared beside the project (numpy needed):
    python3 tools/make_gait2392_calibration.py

gait2392 (Delp et al. 1990, CC BY 3.0) is evaluated with its own kinematics: pelvis fixed,
hip_r a Z-X-Y rotation at its offset, knee_r a rotation about Z with the tibia translated by
the two SimmSplines of knee_angle_r, ankle_r and subtalar_r about their oblique axes (subtalar
and mtp held at 0), conditional and moving path points as in the model. For each muscle the
coordinates it spans are sampled on a grid (the others at 0) and the rigid-tendon normalised
fibre length L_m/L0 (constant-thickness pennation) is written per posture; postures where the
path is not longer than the tendon are left out. Coordinates are in gait2392's convention
(knee_angle_r negative in flexion), which equals the first Cardan angle of the thesis model's
joints; ankle_angle_r is mapped to the thesis ankle's dorsiflexion.

The same script writes tests/fixtures/gait2392_moment_arms.csv: moment arms -dL/dq (central
differences, m) at those postures for the muscles the moment-arm test checks.
"""
import csv
import itertools
import math
import os

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
G = os.path.join(HERE, "..", "..", "shared", "reference", "gait2392")


def simm_spline(x, y):
    """Forsythe-Malcolm-Moler cubic spline (OpenSim SimmSpline), linear extrapolation."""
    n = len(x)
    b, c, d = [0.0] * n, [0.0] * n, [0.0] * n
    if n == 2:
        s = (y[1] - y[0]) / (x[1] - x[0])
        b = [s, s]
    else:
        nm1 = n - 1
        d[0] = x[1] - x[0]
        c[1] = (y[1] - y[0]) / d[0]
        for i in range(1, nm1):
            d[i] = x[i + 1] - x[i]
            b[i] = 2.0 * (d[i - 1] + d[i])
            c[i + 1] = (y[i + 1] - y[i]) / d[i]
            c[i] = c[i + 1] - c[i]
        b[0] = -d[0]
        b[nm1] = -d[n - 2]
        c[0] = c[nm1] = 0.0
        if n > 3:
            c[0] = c[2] / (x[3] - x[1]) - c[1] / (x[2] - x[0])
            c[nm1] = c[n - 2] / (x[nm1] - x[n - 3]) - c[n - 3] / (x[n - 2] - x[n - 4])
            c[0] = c[0] * d[0] ** 2 / (x[3] - x[0])
            c[nm1] = -c[nm1] * d[n - 2] ** 2 / (x[nm1] - x[n - 4])
        for i in range(1, n):
            t = d[i - 1] / b[i - 1]
            b[i] -= t * d[i - 1]
            c[i] -= t * c[i - 1]
        c[nm1] /= b[nm1]
        for i in range(nm1 - 1, -1, -1):
            c[i] = (c[i] - d[i] * c[i + 1]) / b[i]
        b[nm1] = (y[nm1] - y[n - 2]) / d[n - 2] + d[n - 2] * (c[n - 2] + 2 * c[nm1])
        for i in range(nm1):
            b[i] = (y[i + 1] - y[i]) / d[i] - d[i] * (c[i + 1] + 2 * c[i])
            d[i] = (c[i + 1] - c[i]) / d[i]
            c[i] *= 3
        c[nm1] *= 3
        d[nm1] = d[n - 2]

    def f(u):
        if u < x[0]:
            return y[0] + (u - x[0]) * b[0]
        if u > x[-1]:
            return y[-1] + (u - x[-1]) * b[-1]
        i = max(0, min(n - 2, sum(1 for k in x if k <= u) - 1))
        dx = u - x[i]
        return y[i] + dx * (b[i] + dx * (c[i] + dx * d[i]))

    return f


def rot(axis, angle):
    a = np.asarray(axis, float)
    a = a / np.linalg.norm(a)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * k @ k


def load():
    rows = list(csv.DictReader(open(os.path.join(G, "knee_translation_splines.csv"))))
    knee = {}
    for axis in ("translation1", "translation2"):
        r = sorted([r for r in rows if r["transform_axis"] == axis], key=lambda r: int(r["knot_index"]))
        knee[axis] = simm_spline([float(r["knot_coordinate_rad"]) for r in r], [float(r["value_m"]) for r in r])
    muscles = {r["muscle"]: r for r in csv.DictReader(open(os.path.join(G, "muscles.csv")))}
    points = list(csv.DictReader(open(os.path.join(G, "path_points.csv"))))
    spl = list(csv.DictReader(open(os.path.join(G, "moving_point_splines.csv"))))
    moving = {}
    for p in {s["point_name"] for s in spl}:
        fs = []
        for axis in "xyz":
            r = sorted([s for s in spl if s["point_name"] == p and s["axis"] == axis], key=lambda s: int(s["knot_index"]))
            fs.append(simm_spline([float(s["knot_coordinate_rad"]) for s in r], [float(s["value_m"]) for s in r]))
        moving[p] = fs
    return knee, muscles, points, moving


ANKLE_AXIS = (-0.10501355, -0.17402245, 0.97912632)


def poses(q, knee):
    """Body rotations and origins in the pelvis frame at coordinates q (dict)."""
    P = {"pelvis": (np.eye(3), np.zeros(3))}
    rf = rot((0, 0, 1), q["hip_flexion"]) @ rot((1, 0, 0), q["hip_adduction"]) @ rot((0, 1, 0), q["hip_rotation"])
    P["femur_r"] = (rf, np.array([-0.0707, -0.0661, 0.0835]))
    k = q["knee_angle"]
    rt = rf @ rot((0, 0, 1), k)
    ot = P["femur_r"][1] + rf @ np.array([knee["translation1"](k), knee["translation2"](k), 0.0])
    P["tibia_r"] = (rt, ot)
    ra = rt @ rot(ANKLE_AXIS, q["ankle_angle"])
    oa = ot + rt @ np.array([0.0, -0.43, 0.0])
    P["talus_r"] = (ra, oa)
    oc = oa + ra @ np.array([-0.04877, -0.04195, 0.00792])
    P["calcn_r"] = (ra, oc)
    P["toes_r"] = (ra, oc + ra @ np.array([0.1788, -0.002, 0.00108]))
    return P


def length(muscle, q, knee, points, moving):
    P = poses(q, knee)
    at = []
    for p in [p for p in points if p["muscle"] == muscle]:
        coord = {"knee_angle_r": q["knee_angle"], "hip_flexion_r": q["hip_flexion"]}
        if p["type"] == "ConditionalPathPoint":
            v = coord[p["cond_coordinate"]]
            if not (float(p["range_min_rad"]) <= v <= float(p["range_max_rad"])):
                continue
        if p["type"] == "MovingPathPoint":
            local = np.array([f(q["knee_angle"]) for f in moving[p["point_name"]]])
        else:
            local = np.array([float(p["x_m"]), float(p["y_m"]), float(p["z_m"])])
        r, o = P[p["body"]]
        at.append(o + r @ local)
    return sum(np.linalg.norm(b - a) for a, b in zip(at, at[1:]))


GRID = {
    "hip_flexion": [math.radians(v) for v in (-20, 0, 20, 40, 60)],
    "hip_adduction": [math.radians(v) for v in (-15, 0, 15)],
    "hip_rotation": [math.radians(v) for v in (-20, 0, 20)],
    "knee_angle": [math.radians(v) for v in (0, -20, -40, -60, -80, -100)],
    "ankle_angle": [math.radians(v) for v in (-30, -15, 0, 15, 25)],
}
SPANS = {"pelvis": 0, "femur_r": 1, "tibia_r": 2, "calcn_r": 3, "toes_r": 3, "talus_r": 3}


def spanned(muscle, points):
    bodies = [SPANS[p["body"]] for p in points if p["muscle"] == muscle]
    lo, hi = min(bodies), max(bodies)
    out = []
    if lo <= 0 < hi:
        out += ["hip_flexion", "hip_adduction", "hip_rotation"]
    if lo <= 1 < hi:
        out += ["knee_angle"]
    if lo <= 2 < hi:
        out += ["ankle_angle"]
    return out


def main():
    knee, muscles, points, moving = load()
    params = list(csv.DictReader(open(os.path.join(HERE, "..", "..", "shared", "reference", "thesis-tables",
                                                   "crosscheck_gait2392_params.csv"))))
    ours = {}
    for r in csv.DictReader(open(os.path.join(HERE, "..", "data", "model", "muscles.csv"))):
        ours.setdefault(r["name"], r["key"])
    key_of = {r["osim_muscle"]: ours[r["muscle"] + (f" ({r['part']})" if r["part"] else "")] for r in params}
    out, arms = [], []
    for osim, key in key_of.items():
        m = muscles[osim]
        l0, lt = float(m["optimal_fiber_length_m"]), float(m["tendon_slack_length_m"])
        a0 = float(m["pennation_angle_rad"])
        dofs = spanned(osim, points)
        for n, values in enumerate(itertools.product(*[GRID[d] for d in dofs])):
            q = {d: 0.0 for d in GRID}
            q.update(dict(zip(dofs, values)))
            lmt = length(osim, q, knee, points, moving)
            along = lmt - lt
            if along <= 0:
                continue
            lm = math.hypot(along, l0 * math.sin(a0))
            row = {"key": key, "posture": n}
            row.update({d: f"{q[d]:.6f}" for d in GRID})
            row["lmt_m"] = f"{lmt:.6f}"
            row["fibre_length_norm"] = f"{lm / l0:.6f}"
            out.append(row)
            for d in dofs:
                h = 1e-5
                qp, qm = dict(q), dict(q)
                qp[d] += h
                qm[d] -= h
                arm = -(length(osim, qp, knee, points, moving) - length(osim, qm, knee, points, moving)) / (2 * h)
                arms.append({"key": key, "posture": n, **{c: f"{q[c]:.6f}" for c in GRID}, "dof": d,
                             "moment_arm_m": f"{arm:.6f}"})
    cols = ["key", "posture", *GRID, "lmt_m", "fibre_length_norm"]
    with open(os.path.join(HERE, "..", "data", "model", "calibration_gait2392.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, cols)
        w.writeheader()
        w.writerows(out)
    os.makedirs(os.path.join(HERE, "..", "tests", "fixtures"), exist_ok=True)
    with open(os.path.join(HERE, "..", "tests", "fixtures", "gait2392_moment_arms.csv"), "w", newline="") as f:
        f.write("# made by tools/make_gait2392_calibration.py from ../shared/reference/gait2392 (gait2392, Delp et al. 1990, CC BY 3.0)\n")
        w = csv.DictWriter(f, ["key", "posture", *GRID, "dof", "moment_arm_m"])
        w.writeheader()
        w.writerows(arms)
    print(len(out), "postures,", len(arms), "moment arms")


if __name__ == "__main__":
    main()
