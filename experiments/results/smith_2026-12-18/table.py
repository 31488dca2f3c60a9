"""Print the tables of README.md from runs.jsonl (accepted / no fall, of 50 cells)."""

import json
from pathlib import Path

L = [json.loads(x) for x in open(Path(__file__).parent / "runs.jsonl")]
BASE = dict(bmode="mean", acc=1, accwin=1, knee=None, ovr=None, hold=False, lib=False)


def pick(**kw):
    want = dict(BASE, **kw)
    rs = [r for r in L if all(r.get(k, BASE.get(k)) == v for k, v in want.items())]
    return f"{rs[0]['accepted']} / {rs[0]['no_fall']}" if rs else ""


def main():
    bs = (0.3, 0.45, 0.5, 0.6, 0.75, 0.8, 1.0, 1.5, 2.0)
    print("| PD gains x | " + " | ".join(f"s = {b:g}" for b in bs) + " |")
    print("|---" * (len(bs) + 1) + "|")
    for g in ([1.0, 1.0], [0.7, 0.7], [0.5, 0.5], [0.4, 0.4]):
        print(f"| {g[0]:g} | " + " | ".join(pick(cond="8", gains=g, bscale=b) for b in bs) + " |")
    print()
    gs = ([0.35, 0.35], [0.4, 0.3], [0.5, 0.35], [0.5, 0.5], [0.7, 0.5], [0.7, 0.7])
    print(
        "| kp x, kd x | "
        + " | ".join(f"s = {b:g}, draws 0 / 1 / 2" for b in (0.45, 0.6, 0.75))
        + " |"
    )
    print("|---|---|---|---|")
    for g in gs:
        cells = []
        for b in (0.45, 0.6, 0.75):
            cells.append(
                ", ".join(pick(cond="all", gains=g, bscale=b, draw=d, seed=d) for d in (0, 1, 2))
            )
        print(f"| {g[0]:g}, {g[1]:g} | " + " | ".join(cells) + " |")
    print()
    g, b = [0.5, 0.5], 0.6
    rows = [
        ("as above (mean B, last-period acceleration)", {}),
        ("B diagonal only", dict(bmode="diag")),
        ("B by regression (`B_reg.json`)", dict(bmode="reg")),
        ("no measured acceleration (`ACC=0`)", dict(acc=0)),
        ("acceleration over two periods (`ACCWIN=2`)", dict(accwin=2)),
        ("stance knee at full gains (`KNEE=1,1`)", dict(knee="1,1")),
        ("stance knee kp x1, kd x0.5", dict(knee="1,0.5")),
        ("stance knee kp x0.75, kd x0.5", dict(knee="0.75,0.5")),
        ("torso at full gains (`OVR=torso_pd:1,1`)", dict(ovr="torso_pd:1,1")),
        ("torso kp x1, kd x0.5", dict(ovr="torso_pd:1,0.5")),
        ("swing hip at full gains", dict(ovr="swing_hip_pd:1,1")),
    ]
    print("| variant (gains x0.5, s = 0.6) | 8 ms | all four, draw 0 |")
    print("|---|---|---|")
    for name, kw in rows:
        print(
            f"| {name} | {pick(cond='8', gains=g, bscale=b, **kw)} | "
            f"{pick(cond='all', gains=g, bscale=b, **kw)} |"
        )


if __name__ == "__main__":
    main()
