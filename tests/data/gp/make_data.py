#!/usr/bin/env python3
"""Writes the small data sets of tests/data/gp (deterministic; run from this folder)."""
import math

rows = []
for i in range(60):
    a = -1 + 2 * ((i * 37) % 60) / 59.0
    b = -1 + 2 * ((i * 11) % 60) / 59.0
    rows.append((a, b, math.sin(2 * a) + 0.5 * b, a * b))


def write(name, data, header="a,b,f,g"):
    with open(name, "w") as f:
        f.write(header + "\n")
        for r in data:
            f.write(",".join(v if isinstance(v, str) else repr(v) for v in r) + "\n")


write("good.csv", rows)
write("bad_nan.csv", [r if k != 4 else (r[0], "nan", r[2], r[3]) for k, r in enumerate(rows[:10])])
write("bad_few_rows.csv", rows[:2])
write("bad_constant.csv", [(r[0], 0.5, r[2], r[3]) for r in rows[:20]])
write("bad_duplicates.csv", rows[:10] + rows[3:4])
write("points.csv", [(0.1, 0.2), (-0.3, 0.4)], header="b,a")
write("points_wrong.csv", [(0.1, 0.2)], header="a,c")
write("cov.csv", [(0.01, 0.002), (0.002, 0.02)], header="a,b")
# A period column that changes at row 7 (file line 8): not one sample period.
write("bad_period.csv", [(r[0], r[1], r[2], 0.01 if k < 6 else 0.02) for k, r in enumerate(rows[:20])],
      header="a,b,f,period")
