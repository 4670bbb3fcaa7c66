#!/usr/bin/env python3
"""Compares two `imuctl replay` outputs row by row: the target's (arm64, emulated) against the
host's (amd64). Prints the largest attitude difference and fails when it exceeds the tolerance,
when the rows or the discrete columns (flags, reset counter, sensors used) differ.

  compare_replays.py TARGET.csv HOST.csv TOLERANCE_DEG

Why a tolerance and not equality: the two builds may sum in different orders (Eigen uses NEON
on aarch64, SSE2 on x86-64) and their libm may round transcendental functions differently in
the last bit, so the estimates differ by rounding, which the filter does not amplify.
"""
import csv
import math
import sys


def rows(path):
    with open(path, newline="") as f:
        reader = csv.reader(f)
        header = next(reader)
        return header, [r for r in reader]


def main():
    if len(sys.argv) != 4:
        print(__doc__, file=sys.stderr)
        return 2
    target_path, host_path, tolerance_deg = sys.argv[1], sys.argv[2], float(sys.argv[3])
    th, target = rows(target_path)
    hh, host = rows(host_path)
    if th != hh:
        print(f"FAIL: headers differ: {th} vs {hh}")
        return 1
    if len(target) != len(host) or not target:
        print(f"FAIL: {len(target)} target rows, {len(host)} host rows")
        return 1
    col = {name: i for i, name in enumerate(th)}
    q_cols = [col[c] for c in ("qw", "qx", "qy", "qz")]
    exact = [col[c] for c in ("t", "flags", "reset_counter", "sensors_used") if c in col]
    worst_deg, worst_row, compared = 0.0, -1, 0
    for i, (a, b) in enumerate(zip(target, host)):
        for c in exact:
            if a[c] != b[c]:
                print(f"FAIL: row {i + 2}: {th[c]} is {a[c]} on the target, {b[c]} on the host")
                return 1
        qa = [float(a[c]) for c in q_cols]
        qb = [float(b[c]) for c in q_cols]
        if any(math.isnan(x) for x in qa + qb):
            if [math.isnan(x) for x in qa] != [math.isnan(x) for x in qb]:
                print(f"FAIL: row {i + 2}: attitude present on one side only")
                return 1
            continue
        # Rotation angle between the two attitudes from the chord |qa - qb| (q and -q are the
        # same rotation): 4·asin(chord/2), accurate for tiny angles, unlike 2·acos(|qa·qb|).
        na = math.sqrt(sum(x * x for x in qa))
        nb = math.sqrt(sum(y * y for y in qb))
        qa = [x / na for x in qa]
        qb = [y / nb for y in qb]
        chord = min(math.dist(qa, qb), math.dist(qa, [-y for y in qb]))
        angle_deg = math.degrees(4.0 * math.asin(min(1.0, chord / 2.0)))
        compared += 1
        if angle_deg > worst_deg:
            worst_deg, worst_row = angle_deg, i + 2
    print(f"{compared} attitudes compared; largest target-host difference {worst_deg:.3g} deg "
          f"(row {worst_row}); tolerance {tolerance_deg:g} deg")
    if compared == 0:
        print("FAIL: no attitude to compare")
        return 1
    if worst_deg > tolerance_deg:
        print("FAIL: difference above tolerance")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
