"""Quick IP foot-placement run: PPO on the IP MDP vs the exact DP optimum (a few minutes on CPU).

Usage: python experiments/ip_quick.py [out_dir]   (default runs/ip_quick)

Measured (seed 0, 2-core CPU shared with a test run): 8 segments, 2.46 M env steps, 196 s of
training plus 12 s of DP; rl_return 17.309 vs dp_return 18.033 from the same 50 start states,
ratio 0.960 (>= 0.95), no falls; the reported segment (the last) was chosen on validation states.
"""

from __future__ import annotations

import json
import sys

from mjx_walk.optim import ip_rl

CONFIG = ip_rl.default_config(quick=True)

if __name__ == "__main__":
    out = sys.argv[1] if len(sys.argv) > 1 else "runs/ip_quick"
    print(json.dumps(ip_rl.train_ip(out, config=CONFIG, seed=0), indent=2))
