"""``RETRACT=R python run_measure.py ARGS...``: ../touchdown_slip_2026-12-21/measure.py with the
retraction of patch.py (R s/m; 0 = the controller as it is)."""
import runpy
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
import patch  # noqa: E402,F401  (patches mjx_walk.controller before the runs)
import traction  # noqa: E402,F401

HERE = Path(__file__).parent
sys.argv = ["measure.py", *sys.argv[1:]]
runpy.run_path(str(HERE.parent / "touchdown_slip_2026-12-21" / "measure.py"), run_name="__main__")
