"""Runs the SQL recipes of docs/analysis.md (code blocks that start with `-- recipe: NAME`)
through DuckDB on a run directory and prints {name: rows} as JSON (used by tests/analysis.rs).

Usage: python3 tools/run_recipes.py RUN docs/analysis.md
"""

import json
import re
import sys

import duckdb


def main():
    run, doc = sys.argv[1], sys.argv[2]
    text = open(doc, encoding="utf-8").read()
    out = {}
    for block in re.findall(r"```sql\n(.*?)```", text, flags=re.S):
        name = re.match(r"-- recipe: (\w+)", block)
        if name:
            rows = duckdb.sql(block.replace("RUN", run)).fetchall()
            out[name.group(1)] = [list(r) for r in rows]
    json.dump(out, sys.stdout)
    return 0


if __name__ == "__main__":
    sys.exit(main())
