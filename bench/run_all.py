"""Run every benchmark in this folder (``make bench``), one subprocess each.

Each ``bench_*.py`` prints its own table of measurements and ratios against a peer measured
in the same run; this runner only sequences them and reports which failed.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

here = Path(__file__).resolve().parent
failed = []
for script in sorted(here.glob("bench_*.py")):
    print(f"\n===== {script.name} =====", flush=True)
    if subprocess.run([sys.executable, str(script), *sys.argv[1:]], check=False).returncode != 0:
        failed.append(script.name)
if failed:
    print(f"\nfailed: {', '.join(failed)}")
sys.exit(1 if failed else 0)
