"""Quick IP foot-placement run: PPO on the IP MDP vs the exact DP optimum (a few minutes on CPU).

Usage: python experiments/ip_quick.py [out_dir]   (default runs/ip_quick)
"""

from __future__ import annotations

import json
import sys

from mjx_walk.optim import ip_rl

CONFIG = ip_rl.default_config(quick=True)

if __name__ == "__main__":
    out = sys.argv[1] if len(sys.argv) > 1 else "runs/ip_quick"
    print(json.dumps(ip_rl.train_ip(out, config=CONFIG, seed=0), indent=2))
