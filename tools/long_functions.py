#!/usr/bin/env python3
"""List the functions of src/ longer than a limit (default 150 lines), longest first:
`tools/long_functions.py [LIMIT]`. Counts from the `fn` line to its closing brace (braces in
strings, chars and comments skipped); test modules included."""
import os, re, sys

def functions(path):
    text = open(path).read()
    lines = text.split('\n')
    out = []
    fn_re = re.compile(r'^\s*(pub(\([^)]*\))?\s+)?(const\s+)?(async\s+)?(unsafe\s+)?fn\s+(\w+)')
    for i, line in enumerate(lines):
        m = fn_re.match(line)
        if not m:
            continue
        depth, started, j = 0, False, i
        while j < len(lines):
            s = re.sub(r'"(\\.|[^"\\])*"', '""', lines[j])
            s = re.sub(r"'(\\.|[^'\\])'", "''", s)
            s = s.split('//')[0]
            if not started and ';' in s and '{' not in s:
                break
            for c in s:
                if c == '{':
                    depth += 1; started = True
                elif c == '}':
                    depth -= 1
            if started and depth == 0:
                out.append((j - i + 1, path, i + 1, m.group(6)))
                break
            j += 1
    return out

limit = int(sys.argv[1]) if len(sys.argv) > 1 else 150
found = []
for d, _, fs in os.walk('src'):
    for f in fs:
        if f.endswith('.rs'):
            found += functions(os.path.join(d, f))
long = sorted((x for x in found if x[0] > limit), reverse=True)
for n, p, l, name in long:
    print(f'{n:5} {p}:{l} {name}')
print(f'{len(long)} function(s) over {limit} lines')
sys.exit(1 if long else 0)
