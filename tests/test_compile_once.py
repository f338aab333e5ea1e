"""No compiled function of tamerbench is specialised twice by a study's runs (docs/engine.md,
"Where the compile time goes"): a duplicate compiles its callees again on every cold start."""

import json
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_quickstart_compiles_every_tamerbench_function_once(tmp_path):
    out = tmp_path / "compile.json"
    subprocess.run([sys.executable, str(ROOT / "scripts" / "compile_times.py"), "--json",
                    str(out)], check=True, cwd=ROOT, capture_output=True, timeout=1800)
    signatures = defaultdict(set)
    for row in json.loads(out.read_text())["functions"]:
        signatures[row["function"]].add(row["signature"])
    assert len(signatures) > 50  # the loop was compiled, not loaded from a cache
    twice = {f: s for f, s in signatures.items() if f.startswith("tamerbench.") and len(s) > 1}
    assert not twice, twice
