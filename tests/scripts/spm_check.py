#!/usr/bin/env python3
"""Independent check of gaitlab's spm.csv / spm_t.csv with the spm1d package.

usage: spm_check.py BATCH_A BATCH_B SPM_DIR CLINICAL_PANEL_CSV
Reads each session's per-trial cycles/<table>[_segments]_<side>.csv (101-point curves, of the
model spm.csv names), applies the
clinical panel's sign, leaves out cycles with a gap, runs
spm1d.stats.ttest2(A, B, equal_var=True).inference(0.05, two_tailed=True)
(gaitlab pools the variances, df = nA + nB − 2: spm1d's default equal_var=False corrects the
df by REML instead) and compares the t curve (1e-6),
the critical threshold and each cluster's p (1e-3) and ends (1e-3 %).
Prints one line per problem and 'N passed, M failed'; exit 1 on a problem, 2 when spm1d
cannot be imported."""
import csv, glob, os, sys

try:
    import numpy as np
    import spm1d
except Exception as e:  # noqa: BLE001
    print(f"spm1d unavailable: {e}")
    sys.exit(2)

a_dir, b_dir, spm_dir, panel_csv = sys.argv[1:5]
signs = {}
for r in csv.DictReader(open(panel_csv)):
    signs[(r["table"], r["variable"])] = (float(r["sign_right"]), float(r["sign_left"]))


def curves(batch, table, side, variable, model):
    out = []
    suffix = "_segments" if model == "segments" else ""
    for path in sorted(glob.glob(os.path.join(batch, "*", "cycles", f"{table}{suffix}_{side}.csv"))):
        rows = list(csv.DictReader(open(path)))
        col = next((c for c in rows[0] if c not in ("trial", "cycle", "cycle_pct")
                    and "_".join(t for t in c.split("_") if t not in ("r", "l")) == variable), None) if rows else None
        if col is None:
            continue
        cyc = {}
        for r in rows:
            cyc.setdefault(r["cycle"], [None] * 101)[int(r["cycle_pct"])] = float(r[col]) if r[col] else float("nan")
        s = signs[(table, variable)][0 if side == "right" else 1]
        for v in cyc.values():
            v = np.array([np.nan if x is None else x for x in v]) * s
            if np.all(np.isfinite(v)):
                out.append(v)
    return np.array(out)


tests = {}
for r in csv.DictReader(open(os.path.join(spm_dir, "spm.csv"))):
    tests.setdefault((r["table"], r["variable"], r["side"]), []).append(r)
tcurves = {}
for r in csv.DictReader(open(os.path.join(spm_dir, "spm_t.csv"))):
    tcurves.setdefault((r["table"], r["variable"], r["side"]), []).append(float(r["t"]))

passed, failed = 0, 0
def check(ok, what):
    global passed, failed
    if ok:
        passed += 1
    else:
        failed += 1
        print("FAIL", what)

for key, rows in tests.items():
    table, variable, side = key
    model = rows[0]["model"]
    A, B = curves(a_dir, table, side, variable, model), curves(b_dir, table, side, variable, model)
    check(len(A) == int(rows[0]["n_a"]) and len(B) == int(rows[0]["n_b"]), f"{key}: cycles {len(A)}/{len(B)}")
    t = spm1d.stats.ttest2(A, B, equal_var=True)
    ti = t.inference(0.05, two_tailed=True)
    ours = np.array(tcurves[key])
    check(np.max(np.abs(ours - t.z)) < 1e-6, f"{key}: t differs by {np.max(np.abs(ours - t.z))}")
    check(abs(float(rows[0]["threshold_t"]) - ti.zstar) < 1e-3, f"{key}: threshold {rows[0]['threshold_t']} vs {ti.zstar}")
    check(abs(float(rows[0]["fwhm_nodes"]) - t.fwhm) < 1e-6, f"{key}: fwhm {rows[0]['fwhm_nodes']} vs {t.fwhm}")
    ours_c = [r for r in rows if r["cluster_sign"]]
    check(len(ours_c) == len(ti.clusters), f"{key}: {len(ours_c)} clusters vs {len(ti.clusters)}")
    theirs = sorted(ti.clusters, key=lambda c: c.endpoints[0])
    for o, c in zip(ours_c, theirs):
        check(abs(float(o["p"]) - c.P) < 1e-3, f"{key}: cluster p {o['p']} vs {c.P}")
        check(abs(float(o["start_pct"]) - c.endpoints[0]) < 1e-3 and abs(float(o["end_pct"]) - c.endpoints[1]) < 1e-3,
              f"{key}: cluster {o['start_pct']}–{o['end_pct']} vs {c.endpoints}")
print(f"{passed} passed, {failed} failed")
sys.exit(1 if failed else 0)
