# bash experiments/results/po_slope_2026-12-18/region_check.sh POLICY OUTPREFIX (from the repo root): every run whose
# command the push-off slope edit can reach (0.9-1.5 m/s x +2.5..+10 deg; 1.2, 1.4 m/s grid cells uphill), JSON per part
P=$1; O=$2
mjx-walk grid --backend cpu --policy $P --speeds 0.9:1.5:0.2 --slopes 2.5:10:2.5 --start both --duration 20 --json ${O}_off.json 2>&1 | tail -1
mjx-walk grid --backend cpu --policy $P --speeds 1.2:1.4:0.2 --slopes 5:10:5 --start both --seeds 3 --duration 20 --json ${O}_grid.json 2>&1 | tail -1
mjx-walk grid --backend cpu --policy $P --speeds 1.2:1.4:0.2 --slopes 2.5:7.5:5 --start both --duration 20 --json ${O}_half.json 2>&1 | tail -1
