"""Time the cohort kernel on N fixed severe members of valve model V (compile excluded): the
best of 3 runs, printed as JSON with the beats run.

    python benchmarks/results/workspace_speed.py 200 M3

An earlier version is timed the same way from a non-editable install of its commit on
PYTHONPATH (git worktree add /tmp/old REV; pip install --no-deps --target /tmp/old-site
/tmp/old; PYTHONPATH=/tmp/old-site python ...), the versions in turn, several rounds. A record:
it runs against the code of that time (popsim.engine is popsim.solver since).
"""
import json
import sys
import time

import popsim
from popsim.virtual_cohort import CohortRequest, build_members
from popsim.engine import run_cohort
print(popsim.__file__, file=sys.stderr)
n, valve = int(sys.argv[1]), sys.argv[2]
request = CohortRequest(n=n, grade="severe", valve=valve, seed=11)
members = build_members(request)
args = (request.valve_code, request.settings, request.min_beats, request.max_beats,
        request.steady_tol)
run_cohort(members.params[:, :2], *args, members.starts[:2])
times = []
for _ in range(3):
    t0 = time.perf_counter()
    out = run_cohort(members.params, *args, members.starts)
    times.append(time.perf_counter() - t0)
print(json.dumps({"min_s": min(times), "beats": int(out["beats"].sum())}))
