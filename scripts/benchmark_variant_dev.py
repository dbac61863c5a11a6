"""A development probe of the benchmark, not the benchmark: every corridor ``WIDTH`` mm wide
instead of 140, or the teacher's wrong steers at ``MISTAKE_RATE`` a cruising stage instead of
0.03, measured as `psl_dev.py` measures (its arguments pass through), or by another script of
this folder (``SCRIPT=teacher_quality.py``: how clean the teacher's recorded demonstrations are
under the variant; `psl_dev.py`'s ``--agent teacher`` plays it as the benchmark does, without
mistakes). The teacher records the learners' demonstrations under the variant too.

The benchmark's width is the narrowest at which its teacher drives without touching the walls
(docs/tasks.md); there a centred robot's side sensors read at the edge of their range. The
mistake rate is an assumption (the paper: the teacher's mistakes "often helped the robot to
recover"). This probe measures what the learners and the teacher do under other values; it
changes nothing for the benchmark. Run it with ``--workers 1`` (the patch lives in this
process):

    WIDTH=120 python3 scripts/benchmark_variant_dev.py --tasks KheperaCorridor-v0 --workers 1
    MISTAKE_RATE=0 python3 scripts/benchmark_variant_dev.py --sets 4 --workers 1
    WIDTH=120 SCRIPT=teacher_quality.py python3 scripts/benchmark_variant_dev.py --seeds 80
"""

from __future__ import annotations

import os
import runpy
import sys
from pathlib import Path

from psl_gym.agents import teachers
from psl_gym.envs.world import layouts

if __name__ == "__main__":
    layouts.CORRIDOR_WIDTH_MM = float(os.environ.get("WIDTH", layouts.CORRIDOR_WIDTH_MM))
    teachers.MISTAKE_RATE = float(os.environ.get("MISTAKE_RATE", teachers.MISTAKE_RATE))
    script = os.environ.get("SCRIPT", "psl_dev.py")
    sys.argv = [script, *sys.argv[1:]]
    runpy.run_path(str(Path(__file__).with_name(script)), run_name="__main__")
