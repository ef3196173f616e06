#!/usr/bin/python3
"""Writes a seam-eval JSON without its per-query records, gzipped.

    scripts/slim_eval_json.py IN.json[.gz] OUT.json.gz

Every episode's "queries" list (one record of server timings per chunk request) is dropped:
no report reads it (the per-method timing summaries stay in methods[*].timing), and it is
the largest part of a full run. Everything else, the episodes' actions and positions
included, is kept as it was.
"""
import gzip
import json
import sys


def main(argv):
    if len(argv) != 3:
        sys.exit(__doc__)
    src, dst = argv[1], argv[2]
    opener = gzip.open if src.endswith(".gz") else open
    with opener(src, "rt") as f:
        run = json.load(f)
    for episode in run.get("episodes", []):
        episode.pop("queries", None)
    with gzip.open(dst, "wt", compresslevel=9) as f:
        json.dump(run, f)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
