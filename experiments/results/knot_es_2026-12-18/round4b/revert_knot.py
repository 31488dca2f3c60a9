import sys
sys.path.insert(0, "experiments")
import numpy as np
from knot_es import knot_slots
from mjx_walk import policy_io
src, keep_from, out = sys.argv[1:4]
p, meta, ctrl = policy_io.load_policy(src)
q = policy_io.load_policy(keep_from)[0]
for v, s in [(0.8, 10.0)]:
    for k, ij in knot_slots(v, s):
        p[k][ij] = q[k][ij]
diff = [k for k in p if not np.array_equal(p[k], q[k])]
print("entries differing from round3:", diff)
policy_io.save_policy(out, p, dict(meta, note=meta.get("note", "") + "; knot 0.8:+10 back to round 3"), controller=ctrl)
