#!/usr/bin/python3
"""The bifurcation policy in float32 against a faster compute dtype, closed loop, paired.

    /usr/bin/python3 scripts/dtype_eval_compare.py FP32_EVAL.json FAST_EVAL.json [--json OUT]

Both files are seam-eval JSON from the same bundle, methods, tasks and seeds (scripts/eval.sh,
the second with --server-flag --compute-dtype=bfloat16). Per method: success and BJ in each,
and the paired counts: episodes only one of the two succeeded in, and episodes with the same
outcome and length. Standard library only.
"""
import argparse
import json
import sys


def main(argv):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("fp32")
    parser.add_argument("fast")
    parser.add_argument("--json")
    args = parser.parse_args(argv)
    a, b = json.load(open(args.fp32)), json.load(open(args.fast))
    key = lambda r: (r["method"], r["task"], r["episode"])  # noqa: E731
    A = {key(r): r for r in a["episodes"]}
    B = {key(r): r for r in b["episodes"]}
    if set(A) != set(B):
        raise SystemExit("dtype_eval_compare: the two runs do not hold the same episodes")
    out = {"fp32": args.fp32, "fast": args.fast, "methods": {}}
    print("| method | pairs | success fp32 % | success fast % | only fp32 | only fast | same outcome+length | "
          "BJ fp32 | BJ fast |")
    print("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for method in a["methods"]:
        ks = [k for k in A if k[0] == method]
        ok = lambda r: r["outcome"] == "success"  # noqa: E731
        row = {"pairs": len(ks),
               "success_pct_fp32": a["methods"][method]["success_pct"],
               "success_pct_fast": b["methods"][method]["success_pct"],
               "only_fp32_succeeded": sum(ok(A[k]) and not ok(B[k]) for k in ks),
               "only_fast_succeeded": sum(ok(B[k]) and not ok(A[k]) for k in ks),
               "same_outcome_and_length": sum(A[k]["outcome"] == B[k]["outcome"] and A[k]["steps"] == B[k]["steps"]
                                              for k in ks),
               "BJ_fp32": a["methods"][method]["BJ"], "BJ_fast": b["methods"][method]["BJ"]}
        out["methods"][method] = row
        bj = lambda v: v["mean"] if isinstance(v, dict) else v  # noqa: E731
        print(f"| {method} | {row['pairs']} | {row['success_pct_fp32']:.1f} | {row['success_pct_fast']:.1f} | "
              f"{row['only_fp32_succeeded']} | {row['only_fast_succeeded']} | {row['same_outcome_and_length']} | "
              f"{bj(row['BJ_fp32'])} | {bj(row['BJ_fast'])} |")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=2)
            f.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
