"""Compare two folders of metrics JSON (benchmarks/paper_cases.sh) ignoring wall-clock fields.

Run: python benchmarks/compare_metrics.py BEFORE_DIR AFTER_DIR   (exit 1 on any difference)
"""

import json
import pathlib
import sys

WALL_CLOCK = ("controller_time_ms_mean", "controller_time_ms_max")


def main() -> int:
    a, b = map(pathlib.Path, sys.argv[1:3])
    differences = 0
    for f in sorted(a.glob("*.json")):
        x, y = json.loads(f.read_text()), json.loads((b / f.name).read_text())
        for key in sorted(set(x) | set(y)):
            if key not in WALL_CLOCK and x.get(key) != y.get(key):
                differences += 1
                print(f.name, key, x.get(key), y.get(key))
    print(f"files {len(list(a.glob('*.json')))}, differences {differences}")
    return 1 if differences else 0


if __name__ == "__main__":
    sys.exit(main())
