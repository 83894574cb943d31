"""Regenerate data/model/muscles.csv from ../shared/reference/thesis-tables/muscles_corrected.csv.

Run once by hand (python3 tools/make_muscles_csv.py); the CSV it writes is committed and is
the project's own table. It adds gait2392-style keys, names bodies by model segment key, and
applies the project's own decision on the low-confidence items (data/model/CORRECTIONS.md).
"""
import csv, pathlib

root = pathlib.Path(__file__).resolve().parent.parent
src = root / "../shared/reference/thesis-tables/muscles_corrected.csv"
dst = root / "data/model/muscles.csv"
keys = {
    ("Gluteus medius", "anterior"): "glut_med_ant", ("Gluteus medius", "middle"): "glut_med_mid",
    ("Gluteus medius", "posterior"): "glut_med_post", ("Gluteus minimus", "anterior"): "glut_min_ant",
    ("Gluteus minimus", "middle"): "glut_min_mid", ("Gluteus minimus", "posterior"): "glut_min_post",
    ("Gluteus maximus", "anterior"): "glut_max_ant", ("Gluteus maximus", "middle"): "glut_max_mid",
    ("Gluteus maximus", "posterior"): "glut_max_post", ("Adductor longus", ""): "add_long",
    ("Adductor brevis", ""): "add_brev", ("Adductor magnus", "superior"): "add_mag_sup",
    ("Adductor magnus", "middle"): "add_mag_mid", ("Adductor magnus", "inferior"): "add_mag_inf",
    ("Tensor fasciae latae", ""): "tfl", ("Pectineus", ""): "pect", ("Iliacus", ""): "iliacus",
    ("Psoas", ""): "psoas", ("Quadratus femoris", ""): "quad_fem", ("Gemellus", ""): "gem",
    ("Piriformis", ""): "piri", ("Semitendinosus", ""): "semiten", ("Semimembranosus", ""): "semimem",
    ("Biceps femoris", "long head"): "bifem_lh", ("Biceps femoris", "short head"): "bifem_sh",
    ("Sartorius", ""): "sart", ("Gracilis", ""): "grac", ("Rectus femoris", ""): "rect_fem",
    ("Vastus medialis", ""): "vas_med", ("Vastus intermedius", ""): "vas_int",
    ("Vastus lateralis", ""): "vas_lat", ("Gastrocnemius", "medial head"): "med_gas",
    ("Gastrocnemius", "lateral head"): "lat_gas", ("Soleus", ""): "soleus",
    ("Tibialis posterior", ""): "tib_post", ("Tibialis anterior", ""): "tib_ant",
    ("Flexor digitorum longus", ""): "flex_dig", ("Flexor hallucis longus", ""): "flex_hal",
    ("Extensor digitorum longus", ""): "ext_dig", ("Extensor hallucis longus", ""): "ext_hal",
    ("Peroneus brevis", ""): "per_brev", ("Peroneus tertius", ""): "per_tert",
    ("Peroneus longus", ""): "per_long",
}
bodies = {"1": "r_foot", "2": "r_shank", "3": "r_thigh", "4": "pelvis"}
rows = list(csv.DictReader(open(src)))
out = []
for r in rows:
    key = keys[(r["muscle"], r["part"])]
    change = r["change"]
    y = r["y"]
    # Project decision (CORRECTIONS.md): FHL P4 at ankle height 5 cm anterior of the ankle
    # would put a plantar tendon inside the talus; use the gait2392 position.
    if key == "flex_hal" and r["point_index"] == "4":
        assert y == "0.0348"
        y, change = "0.0001", "y 0.0348 -> 0.0001 (project; low-confidence item of corrections.csv)"
    name = r["muscle"] + (f" ({r['part']})" if r["part"] else "")
    out.append([key, name, r["F0_N"], r["pennation_deg"], r["L0_m"], r["LT_m"], r["point_index"],
                bodies[r["body_id"]], r["x"], y, r["z"], change])
with open(dst, "w", newline="") as f:
    w = csv.writer(f, lineterminator="\n")
    w.writerow(["key", "name", "f0_n", "pennation_deg", "l0_m", "lt_m", "point", "body", "x_m", "y_m", "z_m", "correction"])
    w.writerows(out)
print(len(out), "rows,", len({o[0] for o in out}), "muscles")
