#!/usr/bin/env python3
"""Compare two robustness.json files: every record, the nominal verdicts and the summary must be equal
(settings too, apart from the margins' description; run times and job counts may differ).

    python3 tools/compare_robustness.py A/robustness.json B/robustness.json
"""
import json
import sys

a, b = (json.load(open(p)) for p in sys.argv[1:3])
bad = []
for key in ("samples", "nominal", "summary"):
    if a[key] != b[key]:
        bad.append(key)
sa, sb = dict(a["settings"]), dict(b["settings"])
sa.pop("margins", None)
sb.pop("margins", None)
if sa != sb:
    bad.append("settings")
print(f"{len(a['samples'])} records: " + ("identical" if not bad else f"DIFFER in {', '.join(bad)}"))
sys.exit(1 if bad else 0)
