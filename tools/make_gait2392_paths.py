#!/usr/bin/env python3
"""Write data/model/muscles_gait2392.csv and data/model/moving_points_gait2392.csv: the
gait2392 (Delp 1990; Delp S.L., Loan J.P., Hoy M.G., Zajac F.E., Topp E.L., Rosen J.M.,
Thelen D.G., Anderson F.C., Seth A.; CC BY 3.0) right-leg muscle paths and parameters,
expressed in the thesis model's segment frames.

Run by a developer with ../shared beside the project:  python3 tools/make_gait2392_paths.py

Frames: the thesis' Table 5.1 frames are gait2392's bodies scaled and shifted, no rotation
(../shared/reference/thesis-tables/crosscheck_gait2392_fit.txt, "as corrected"):
  thesis = s * gait2392 + c   per body (pelvis, femur_r -> r_thigh, tibia_r -> r_shank,
  calcn_r -> r_foot with s = 1; toes_r points moved into calcn_r at the neutral MTP joint).
Conditional points keep their coordinate range (rad): `knee` is gait2392's knee_angle_r and
`hip` its hip_flexion_r, which are the first Cardan angles (about the proximal z axis) of
the thesis' knee and hip joints. Moving points (the quadriceps insertions on the tibia) are
SimmSplines of knee_angle_r; their knot values are mapped by the same affine transform
(a spline is linear in its values, so this equals transforming the spline).
"""
import csv
import math
import os

HERE = os.path.dirname(os.path.abspath(__file__))
SHARED = os.path.join(HERE, "..", "..", "shared", "reference")
G = os.path.join(SHARED, "gait2392")
OUT = os.path.join(HERE, "..", "data", "model")

FRAMES = {
    "pelvis": ("pelvis", 0.9880, (0.0628, 0.0091, 0.0)),
    "femur_r": ("r_thigh", 1.0806, (0.0, 0.2136, 0.0)),
    "tibia_r": ("r_shank", 1.0309, (0.0, 0.1524, 0.0001)),
    "calcn_r": ("r_foot", 1.0, (-0.0491, -0.0067, 0.0078)),
}
MTP_IN_CALCN = (0.1788, -0.002, 0.00108)
COORD = {"knee_angle_r": "knee", "hip_flexion_r": "hip"}


# The thesis (and every marker protocol) takes the thigh's long axis through the hip and knee
# centres; gait2392's femur y axis misses its knee (the tibia origin at knee_angle 0) by
# tx(0) = -4.5 mm. Femur points are turned about the hip (the femur origin) by that angle so
# that they sit where gait2392 has them relative to the hip-knee line.
TX0, TY0 = -0.004499856517536013, -0.39582069644835033  # gait2392 knee translations at 0
PHI = math.atan2(-TX0, -TY0)  # rotation about z taking (TX0, TY0) onto the -y axis


def femur_turn(p):
    c, s = math.cos(PHI), math.sin(PHI)
    return [c * p[0] - s * p[1], s * p[0] + c * p[1], p[2]]


def to_thesis(body, p):
    if body == "femur_r":
        p = femur_turn(p)
    if body == "toes_r":
        p = [a + b for a, b in zip(p, MTP_IN_CALCN)]
        body = "calcn_r"
    name, s, c = FRAMES[body]
    return name, [s * a + b for a, b in zip(p, c)]


def main():
    params = list(csv.DictReader(open(os.path.join(SHARED, "thesis-tables", "crosscheck_gait2392_params.csv"))))
    ours = {}
    for r in csv.DictReader(open(os.path.join(OUT, "muscles.csv"))):
        ours.setdefault(r["name"], r["key"])
    key_of = {}
    for r in params:
        name = r["muscle"] + (f" ({r['part']})" if r["part"] else "")
        key_of[r["osim_muscle"]] = (ours[name], name)
    muscles = {r["muscle"]: r for r in csv.DictReader(open(os.path.join(G, "muscles.csv")))}
    points = list(csv.DictReader(open(os.path.join(G, "path_points.csv"))))
    splines = list(csv.DictReader(open(os.path.join(G, "moving_point_splines.csv"))))
    rows, moving = [], []
    for osim, (key, name) in key_of.items():
        m = muscles[osim]
        for p in [p for p in points if p["muscle"] == osim]:
            kind = {"PathPoint": "fixed", "ConditionalPathPoint": "conditional", "MovingPathPoint": "moving"}[p["type"]]
            row = {
                "key": key,
                "name": name,
                "f0_n": m["max_isometric_force_N"],
                "pennation_deg": f"{math.degrees(float(m['pennation_angle_rad'])):.4f}",
                "l0_m": m["optimal_fiber_length_m"],
                "lt_m": m["tendon_slack_length_m"],
                "point": p["order"],
                "kind": kind,
                "coordinate": "",
                "min_rad": "",
                "max_rad": "",
            }
            if kind == "moving":
                body, _ = to_thesis(p["body"], [0.0, 0.0, 0.0])
                row.update(body=body, x_m="", y_m="", z_m="", coordinate="knee")
                for s in [s for s in splines if s["point_name"] == p["point_name"]]:
                    assert s["coordinate"] == "knee_angle_r", s
                    axis = "xyz".index(s["axis"])
                    _, sc, c = FRAMES[p["body"]]
                    moving.append({
                        "key": key,
                        "point": p["order"],
                        "axis": s["axis"],
                        "knot": s["knot_index"],
                        "knee_angle_rad": s["knot_coordinate_rad"],
                        "value_m": f"{sc * float(s['value_m']) + c[axis]:.6f}",
                    })
            else:
                body, xyz = to_thesis(p["body"], [float(p["x_m"]), float(p["y_m"]), float(p["z_m"])])
                row.update(body=body, x_m=f"{xyz[0]:.5f}", y_m=f"{xyz[1]:.5f}", z_m=f"{xyz[2]:.5f}")
                if kind == "conditional":
                    row.update(
                        coordinate=COORD[p["cond_coordinate"]],
                        min_rad=p["range_min_rad"],
                        max_rad=p["range_max_rad"],
                    )
            rows.append(row)
    cols = ["key", "name", "f0_n", "pennation_deg", "l0_m", "lt_m", "point", "body", "kind", "x_m", "y_m", "z_m",
            "coordinate", "min_rad", "max_rad"]
    with open(os.path.join(OUT, "muscles_gait2392.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, cols)
        w.writeheader()
        w.writerows(rows)
    with open(os.path.join(OUT, "moving_points_gait2392.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, ["key", "point", "axis", "knot", "knee_angle_rad", "value_m"])
        w.writeheader()
        w.writerows(moving)
    # The knee's slide: gait2392's tibia origin moves in the femur frame by (tx, ty)(q); in
    # the thesis thigh frame that is s_femur * (t(q) - t(0)) from the standing knee centre,
    # for the Table 5.1 reference thigh (hip to knee 0.4312 m, data/model/muscle_frames.csv).
    knee = list(csv.DictReader(open(os.path.join(G, "knee_translation_splines.csv"))))
    _, s_f, _ = FRAMES["femur_r"]
    with open(os.path.join(OUT, "knee_slide_gait2392.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["axis", "knot", "knee_angle_rad", "value_m"])
        for axis, name in (("x", "translation1"), ("y", "translation2")):
            r = sorted([k for k in knee if k["transform_axis"] == name], key=lambda k: int(k["knot_index"]))
            xs = [float(k["knot_coordinate_rad"]) for k in r]
            ys = [float(k["value_m"]) for k in r]
            at0 = simm_value(xs, ys, 0.0)
            for k, (x, y) in enumerate(zip(xs, ys)):
                w.writerow([axis, k + 1, r[k]["knot_coordinate_rad"], f"{s_f * (y - at0):.6f}"])
    # (The 0.65° turn of the femur frame changes these displacements by < 0.2 mm: left out.)
    print(len(rows), "points,", len(moving), "knots")


def simm_value(x, y, u):
    """SimmSpline value at u (the spline of tools/make_gait2392_calibration.py)."""
    import sys
    sys.path.insert(0, HERE)
    from make_gait2392_calibration import simm_spline
    return simm_spline(x, y)(u)


if __name__ == "__main__":
    main()
