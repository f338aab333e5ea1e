"""``tamerbench ARGS`` with a fake run function, for tests that need a real process.

Usage: python cli_driver.py RUN_FN LOG ARGS...  (RUN_FN: fake, counted, spin, slow, real;
LOG: the call log of ``counted``). Exits with the command's exit code. With
``CLI_DRIVER_READY`` set, prints ``ready`` on stdout once everything is imported.
"""

import os
import signal
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

# A test runner started as a background job (`cmd &` in a script) hands its children
# SIGINT ignored, and Python keeps it so; the tests' Ctrl-C must reach this driver.
signal.signal(signal.SIGINT, signal.default_int_handler)

import fake_run  # noqa: E402

from tamerbench import cli  # noqa: E402
from tamerbench.harness import execute  # noqa: E402

name, log, args = sys.argv[1], sys.argv[2], sys.argv[3:]
fns = {"fake": lambda: fake_run.fake_run, "counted": lambda: fake_run.Counted(log),
       "spin": lambda: fake_run.Spin(log), "slow": lambda: fake_run.SlowRun(0.3)}
if name != "real":
    chosen = fns[name]()
    execute.default_run_fn = lambda: chosen
    if "ray" in args or "--backend" not in args:
        import ray.cloudpickle

        ray.cloudpickle.register_pickle_by_value(fake_run)
if os.environ.get("CLI_DRIVER_READY"):
    print("ready", flush=True)
sys.exit(cli.main(args))
