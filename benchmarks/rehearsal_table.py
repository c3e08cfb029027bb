"""Each rule's time and peak memory in a finished rehearsal (configs/rehearsal.yaml), beside what
profiles/slurm requests for that rule at full scale, as a Markdown table for benchmarks/RESULTS.md.

    python benchmarks/rehearsal_table.py [RESULTS_DIR (default results/rehearsal)]

Read from Snakemake's benchmark files ({results}/logs/benchmarks/{rule}/...tsv: wall s, cpu_time,
max_rss) and the profile's set-resources (default-resources where a rule has none). How the
full-scale figures follow from these is in RESULTS.md beside the table.
"""
import csv
import sys
from collections import defaultdict
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]


def benchmarks(results: Path) -> dict[str, list[dict]]:
    """rule -> one row per job (s, cpu_time, max_rss as floats)."""
    out = defaultdict(list)
    base = results / "logs" / "benchmarks"
    for f in sorted(base.rglob("*.tsv")):
        rule = f.relative_to(base).parts[0].removesuffix(".tsv")  # {rule}.tsv or {rule}/{wildcards}.tsv
        rule = "agent_pretrain" if rule.startswith("agent_pretrain") else rule
        with open(f) as fh:
            for row in csv.DictReader(fh, delimiter="\t"):
                out[rule].append({k: float(row[k]) if row[k] not in ("-", "NA") else 0.0
                                  for k in ("s", "cpu_time", "max_rss")})
    return out


def requests() -> dict[str, dict]:
    prof = yaml.safe_load((ROOT / "profiles/slurm/config.yaml").read_text())
    default = prof["default-resources"]
    return defaultdict(lambda: dict(default), {r: {**default, **v} for r, v in prof["set-resources"].items()})


def main():
    results = Path(sys.argv[1] if len(sys.argv) > 1 else "results/rehearsal")
    rows, req = benchmarks(results), requests()
    print("| rule | jobs | wall s (longest job) | CPU s (all jobs) | peak RSS MB (largest job) | profile: mem_mb | "
          "profile: runtime min | peak / request |")
    print("|---|---|---|---|---|---|---|---|")
    for rule, jobs in rows.items():
        r = req[rule]
        peak = max(j["max_rss"] for j in jobs)
        print(f"| {rule} | {len(jobs)} | {max(j['s'] for j in jobs):.0f} | {sum(j['cpu_time'] for j in jobs):.0f} | "
              f"{peak:.0f} | {r['mem_mb']} | {r['runtime']} | {peak / r['mem_mb']:.2f} |")


if __name__ == "__main__":
    main()
