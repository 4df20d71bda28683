"""Engine benchmark as a script: the same as ``mesh bench engine --json [--quick]``.

Usage: ``python benchmarks/engine.py [--quick]``; prints the JSON report on stdout.
"""

from __future__ import annotations

import json
import sys

from mesh.env.bench import run_engine_bench

if __name__ == "__main__":
    print(json.dumps(run_engine_bench(quick="--quick" in sys.argv[1:]), indent=2))
