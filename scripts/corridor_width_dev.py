"""A development probe of the world, not the benchmark's: every corridor ``WIDTH`` mm wide
instead of 140, measured as `psl_dev.py` measures (its arguments pass through; the teacher
records the demonstrations in the narrower corridors too, so ``--agent teacher`` says whether
a person could still demonstrate there).

The benchmark's width is the narrowest at which its teacher drives without touching the walls
(docs/tasks.md). There a centred robot's side sensors read at the edge of their range, where
the paper's robot saw the walls beside it. This probe measures what the learners and the
teacher do when the walls are nearer; it changes nothing for the benchmark. Run it with
``--workers 1`` (the patch lives in this process):

    WIDTH=120 python3 scripts/corridor_width_dev.py --tasks KheperaCorridor-v0 --sets 4 --workers 1
"""

from __future__ import annotations

import os
import runpy
import sys
from pathlib import Path

from psl_gym.envs.world import layouts

if __name__ == "__main__":
    layouts.CORRIDOR_WIDTH_MM = float(os.environ.get("WIDTH", layouts.CORRIDOR_WIDTH_MM))
    sys.argv = ["psl_dev.py", *sys.argv[1:]]
    runpy.run_path(str(Path(__file__).with_name("psl_dev.py")), run_name="__main__")
