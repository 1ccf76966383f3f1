"""Prints benches/train/run.sh's rounds: `summary.py round ROUNDS.jsonl` the last round's line,
`summary.py medians ROUNDS.jsonl [OUT.json]` the medians of every round (and writes them with the
rounds to OUT.json)."""

import json
import statistics
import sys

RECIPES = ["train_s5", "train_paper_s5"]
THREADS = ["1_thread", "all_threads"]


def round_line(d):
    b = d["bench"]
    line = "round {} (load {}): FMA peak {:.0f} / {:.0f} GFLOP/s".format(
        d["round"], d["load"], b["fma_peak_gflops_1_thread"], b["fma_peak_gflops_all_threads"]
    )
    for key in RECIPES:
        for t in THREADS:
            x = b[key][t]
            line += "; {} {}t {:.0f} steps/s ({:.0f}% of peak, PPO {:.0f}%)".format(
                key, x["threads"], x["env_steps_per_s"], 100 * x["peak_ratio"], 100 * x["shares"]["ppo"]
            )
    base = d["baseline_s5_env_steps_per_s"]
    if base:
        line += "; baseline " + ", ".join("{}t {:.0f}".format(t, v) for t, v in base.items())
    return line


def medians(rows):
    med = lambda f: statistics.median(f(r) for r in rows)
    out = {
        "rounds": len(rows),
        "fma_peak_gflops_1_thread": med(lambda r: r["bench"]["fma_peak_gflops_1_thread"]),
        "fma_peak_gflops_all_threads": med(lambda r: r["bench"]["fma_peak_gflops_all_threads"]),
    }
    for key in RECIPES:
        for t in THREADS:
            for k in ["env_steps_per_s", "gflops", "peak_ratio"]:
                out["{}.{}.{}".format(key, t, k)] = med(lambda r: r["bench"][key][t][k])
            out["{}.{}.ppo_share".format(key, t)] = med(lambda r: r["bench"][key][t]["shares"]["ppo"])
        out[key + ".speedup_all_threads"] = med(lambda r: r["bench"][key]["speedup_all_threads"])
    if all(r["baseline_s5_env_steps_per_s"] for r in rows):
        for t in rows[0]["baseline_s5_env_steps_per_s"]:
            out["baseline_s5.{}_threads.env_steps_per_s".format(t)] = med(lambda r: r["baseline_s5_env_steps_per_s"][t])
    return out


if __name__ == "__main__":
    rows = [json.loads(line) for line in open(sys.argv[2])]
    if sys.argv[1] == "round":
        print(round_line(rows[-1]))
    else:
        summary = medians(rows)
        print("medians of {} rounds:".format(len(rows)))
        for k, v in summary.items():
            print("  {}: {}".format(k, round(v, 3) if isinstance(v, float) else v))
        if len(sys.argv) > 3:
            with open(sys.argv[3], "w") as f:
                json.dump({"summary": summary, "rounds": rows}, f, indent=1)
