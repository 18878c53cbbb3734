#!/usr/bin/env bash
# The same scripted session with curl (JSON picked apart with python3's json module).
#   examples/scripted_session.sh RUN_DIR [BASE_URL]
set -euo pipefail
RUN=${1:?usage: scripted_session.sh RUN_DIR [BASE_URL]}
BASE=${2:-http://127.0.0.1:8000}
API=$BASE/api/v1
json() { python3 -c "import json,sys; d=json.load(sys.stdin); print($1)"; }
wait_job() {  # poll a job until it is finished; print its final status
  while :; do
    s=$(curl -sf "$API/jobs/$1" | json 'd["status"]')
    case $s in succeeded|failed|cancelled) echo "$s"; return;; esac
    sleep 1
  done
}

# 1. upload every file of the run folder (201 new, 200 already stored)
args=(); for f in "$RUN"/*; do [ -f "$f" ] && args+=(-F "files=@$f"); done
rec=$(curl -sf "${args[@]}" -F tags=scripted "$API/recordings")
REC=$(echo "$rec" | json 'd["id"]')
JOB=$(echo "$rec" | json '(d.get("job") or {}).get("id", "")')
[ -n "$JOB" ] && echo "processing: $(wait_job "$JOB")"
curl -sf "$API/recordings/$REC" | json 'd["report"]["sync"]["daq_clock_ppm"]' \
  | sed 's/^/DAQ clock error (ppm): /'

# 2. two solutions: carrier-phase updates every 1 s and every 4 s
sols=$(curl -sf -H 'Content-Type: application/json' "$API/recordings/$REC/solutions:batch" \
  -d '{"configs": [{"name": "cp 1 s", "config": {"update": {"every_s": 1}}},
                   {"name": "cp 4 s", "config": {"update": {"every_s": 4}}}]}')
IDS=$(echo "$sols" | json '" ".join(s["id"] for s in d["items"])')
for j in $(echo "$sols" | json '" ".join(s["job"]["id"] for s in d["items"])'); do
  echo "solution job $j: $(wait_job "$j")"
done

# 3. trajectories and metrics
for id in $IDS; do
  curl -sf "$API/solutions/$id/trajectory.csv" -o "trajectory_$id.csv"
  curl -sf "$API/solutions/$id" | json "d['name'] + ': RMS %.3f m' % d['metrics']['horizontal_rms_m']"
done

# 4. compare them
set -- $IDS
curl -sf -H 'Content-Type: application/json' "$API/comparisons" \
  -d "{\"solution_ids\": [\"$1\", \"$2\"], \"baseline_id\": \"$1\"}" \
  | json 'd["config_differences"]'
