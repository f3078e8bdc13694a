"""Summarize Snakemake's per-job benchmark files (``results/benchmarks/<rule>/*.tsv``).

``python benchmarks/rule_times.py [WORKDIR]`` prints a Markdown table per rule: jobs,
total, median and largest wall time, largest resident memory.
"""

from __future__ import annotations

import csv
import statistics
import sys
from pathlib import Path


def main() -> None:
    root = Path(sys.argv[1] if len(sys.argv) > 1 else ".") / "results" / "benchmarks"
    print("| rule | jobs | total (s) | median (s) | max (s) | max RSS (MB) |")
    print("|---|---|---|---|---|---|")
    for rule in sorted(p for p in root.iterdir() if p.is_dir()):
        times, rss = [], []
        for tsv in rule.glob("*.tsv"):
            with tsv.open() as fh:
                row = next(csv.DictReader(fh, delimiter="\t"))
            times.append(float(row["s"]))
            rss.append(float(row["max_rss"]) if row["max_rss"] not in ("", "NA", "-") else 0)
        if times:
            print(
                f"| {rule.name} | {len(times)} | {sum(times):.0f} | "
                f"{statistics.median(times):.1f} | {max(times):.1f} | {max(rss):.0f} |"
            )


if __name__ == "__main__":
    main()
