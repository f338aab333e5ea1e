"""Run a study on a local Ray instance with a slow fake run; exit 130 on Ctrl-C, like the CLI.

Usage: python interrupt_driver.py STUDY.toml OUT_ROOT
"""

import signal
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

# A test runner started as a background job (`cmd &` in a script) hands its children
# SIGINT ignored, and Python keeps it so; the tests' Ctrl-C must reach this driver.
signal.signal(signal.SIGINT, signal.default_int_handler)

import fake_run  # noqa: E402
import ray.cloudpickle  # noqa: E402

from tamerbench.harness.execute import run_study  # noqa: E402
from tamerbench.harness.study import load_study  # noqa: E402

ray.cloudpickle.register_pickle_by_value(fake_run)

try:
    run_study(load_study(sys.argv[1]), sys.argv[2], workers=2, run_fn=fake_run.SlowRun(2.0))
except KeyboardInterrupt:
    sys.exit(130)
