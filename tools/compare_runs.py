#!/usr/bin/env python3
"""Compare two `gaitlab run` output folders file by file: numbers within a relative
tolerance (default 1e-12, scaled by max(1, |a|)), text otherwise identical. report.json is
compared key by key; keys only in the new run (additions) and timings are listed, not failed.
Usage: tools/compare_runs.py OLD NEW [--tol 1e-12]"""
import json, math, os, re, sys

def numbers_or_text(line):
    return re.split(r'([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?|NaN|nan|inf)', line)

def close(a, b, tol):
    try:
        x, y = float(a), float(b)
    except ValueError:
        return a == b, 0.0
    if math.isnan(x) and math.isnan(y):
        return True, 0.0
    d = abs(x - y) / max(1.0, abs(x), abs(y))
    return d <= tol, d

def cmp_text(pa, pb, tol):
    la, lb = open(pa).read().splitlines(), open(pb).read().splitlines()
    if len(la) != len(lb):
        return [f"{pb}: {len(la)} vs {len(lb)} lines"], 0.0
    worst, bad = 0.0, []
    for n, (x, y) in enumerate(zip(la, lb)):
        if x == y:
            continue
        ta, tb = numbers_or_text(x), numbers_or_text(y)
        if len(ta) != len(tb):
            bad.append(f"{pb}:{n+1}: structure differs"); continue
        for i, (u, v) in enumerate(zip(ta, tb)):
            if i % 2 == 0:
                if u != v: bad.append(f"{pb}:{n+1}: text '{u}' vs '{v}'")
            else:
                ok, d = close(u, v, tol); worst = max(worst, d)
                if not ok: bad.append(f"{pb}:{n+1}: {u} vs {v} (rel {d:.2e})")
    return bad, worst

def cmp_json(a, b, path, tol, out):
    if isinstance(a, dict):
        for k in a:
            if k == "timings_ms": continue
            if k not in b: out["bad"].append(f"{path}.{k} missing")
            else: cmp_json(a[k], b[k], f"{path}.{k}", tol, out)
        out["added"] += [f"{path}.{k}" for k in b if k not in a]
    elif isinstance(a, list):
        if len(a) != len(b): out["bad"].append(f"{path}: length {len(a)} vs {len(b)}"); return
        for i, (x, y) in enumerate(zip(a, b)): cmp_json(x, y, f"{path}[{i}]", tol, out)
    elif isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool):
        d = abs(a - b) / max(1.0, abs(a), abs(b)); out["worst"] = max(out["worst"], d)
        if d > tol: out["bad"].append(f"{path}: {a} vs {b} (rel {d:.2e})")
    elif a != b:
        out["bad"].append(f"{path}: {a!r} vs {b!r}")

def main():
    old, new = sys.argv[1], sys.argv[2]
    tol = float(sys.argv[sys.argv.index("--tol") + 1]) if "--tol" in sys.argv else 1e-12
    failed, worst = False, 0.0
    for root, _, files in os.walk(old):
        for f in sorted(files):
            pa = os.path.join(root, f); pb = os.path.join(new, os.path.relpath(pa, old))
            if not os.path.exists(pb):
                print("MISSING", pb); failed = True; continue
            if f == "report.json":
                out = {"bad": [], "added": [], "worst": 0.0}
                cmp_json(json.load(open(pa)), json.load(open(pb)), "report", tol, out)
                worst = max(worst, out["worst"])
                print(f"report.json: added keys {out['added']}")
                bad = out["bad"]
            else:
                bad, w = cmp_text(pa, pb, tol); worst = max(worst, w)
            for b in bad[:5]: print("DIFF", b)
            if bad: failed = True; print(f"  {len(bad)} difference(s) in {pb}")
    print(f"largest relative difference {worst:.2e} (tolerance {tol:.0e}): {'FAIL' if failed else 'OK'}")
    sys.exit(1 if failed else 0)

main()
