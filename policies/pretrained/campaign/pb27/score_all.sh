#!/usr/bin/env bash
# pb27's rules (preregistration.md): the candidate zip and the shipped controller on the same fresh seeds.
# usage: bash policies/pretrained/campaign/pb27/score_all.sh CANDIDATE.zip
set -euo pipefail
cand=$1
d=policies/pretrained/campaign/pb27
s=policies/pretrained/campaign/pb26/score.py
python $s "$cand" paper-high 4900-5099 6 $d/rule1_cand.json
python $s mappo paper-high 4900-5099 6 $d/rule1_shipped.json
python $s "$cand" paper-low 8060-8099 6 $d/rule2_cand.json
python $s mappo paper-low 8060-8099 6 $d/rule2_shipped.json
python $s "$cand" paper-medium 1960-1999 6 $d/rule3_cand.json
python $s mappo paper-medium 1960-1999 6 $d/rule3_shipped.json
python $s "$cand" paper-medium 2000-2019 6 $d/rule4_cand_n6.json
python $s "$cand" paper-medium 2000-2019 4 $d/rule4_cand_n4.json
