#!/usr/bin/env bash
# The integration rig with podman: builds the service image (stage "runtime") and the rig image
# (stage "integration"), starts the service as container "burden" on the network "burden-rig"
# with its database on the volume "burden-rig-data", waits until its health check passes, runs
# the integration tests against http://burden:8000, stops the service (SIGTERM), starts it again
# on the same volume, checks that it shut down gracefully and kept every logged dump, and exits
# with the result.
#
#   deploy/rig.sh [--keep-volume]
#
# --keep-volume   keep the dump log for the next run (default: the volume is removed at the end)
# PYTHON_IMAGE    the base image (default python:3.11-slim)
# BURDEN_API_KEY  when set, configured on the service and sent by the tests
# HEALTH_TIMEOUT  seconds to wait for a healthy service (default 120)
# docs/deploy.md, "The rig with podman", says more.
set -euo pipefail

usage() { sed -n '2,/^set /p' "$0" | sed '$d; s/^# \{0,1\}//'; }
keep_volume=false
for arg in "$@"; do
  case $arg in
    --keep-volume) keep_volume=true ;;
    -h | --help) usage; exit 0 ;;
    *) echo "rig.sh: unknown argument '$arg'" >&2; usage >&2; exit 2 ;;
  esac
done
command -v podman >/dev/null || {
  echo "rig.sh: podman is not installed (Debian/Ubuntu: apt-get install podman)" >&2; exit 2; }

root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
python_image=${PYTHON_IMAGE:-python:3.11-slim}
health_timeout=${HEALTH_TIMEOUT:-120}
service=burden network=burden-rig volume=burden-rig-data rig=burden-rig-integration
api_key=()
[[ -n ${BURDEN_API_KEY:-} ]] && api_key=(--env BURDEN_API_KEY)   # passed on from this environment

ms() { echo $(( ${EPOCHREALTIME/[.,]/} / 1000 )); }
seconds() { printf '%d.%d s' $(( $1 / 1000 )) $(( $1 % 1000 / 100 )); }

for c in "$service" "$rig"; do
  if podman container exists "$c"; then
    echo "rig.sh: a container named '$c' exists already; remove it first (podman rm -f $c)" >&2; exit 2
  fi
done

log=$(mktemp)
created=()
cleanup() {
  local status=$?
  for c in ${created[@]+"${created[@]}"}; do podman rm --force --time 30 "$c" >/dev/null 2>&1 || true; done
  podman network rm --force "$network" >/dev/null 2>&1 || true
  if $keep_volume; then echo "rig.sh: kept the volume $volume"
  else podman volume rm --force "$volume" >/dev/null 2>&1 || true; fi
  rm -f "$log"
  exit "$status"
}
trap cleanup EXIT
trap 'exit 130' INT
trap 'exit 143' TERM

# --format docker keeps the HEALTHCHECK (the OCI image format has none); the builds' pip reaches
# the package index through the host's network, as pip on the host does.
build() {
  podman build --format docker --network host --build-arg PYTHON_IMAGE="$python_image" \
    --ignorefile "$root/deploy/Dockerfile.dockerignore" -f "$root/deploy/Dockerfile" \
    --target "$1" --tag "$2" "$root"
}
start=$(ms)
build runtime localhost/burden:latest
build integration localhost/burden-integration:latest
build_ms=$(( $(ms) - start ))

podman network exists "$network" || podman network create "$network" >/dev/null
podman volume exists "$volume" || podman volume create "$volume" >/dev/null
start_service() {
  created+=("$service")
  podman run --detach --name "$service" --network "$network" --volume "$volume:/var/lib/burden" \
    --env BURDEN_ALLOWED_HOSTS="$service" ${api_key[@]+"${api_key[@]}"} localhost/burden:latest >/dev/null
}

# podman schedules health checks with systemd timers; without systemd nothing runs them (podman
# logs that it cannot reach systemd), so the check is run here until it passes.
wait_healthy() {
  local started=$1 answer problem
  until answer=$(podman healthcheck run "$service" 2>&1); do
    problem=
    if [[ $(podman inspect --format '{{.State.Running}}' "$service") != true ]]; then
      problem="the service exited with status $(podman inspect --format '{{.State.ExitCode}}' "$service")"
    elif [[ $answer == *"no defined healthcheck"* ]]; then
      problem="the image has no health check"
    elif (( $(ms) - started > health_timeout * 1000 )); then
      problem="the service is not healthy after ${health_timeout} s (health check: $answer)"
    fi
    if [[ -n $problem ]]; then
      echo "rig.sh: $problem; its log:" >&2
      podman logs --tail 50 "$service" >&2 || true
      exit 1
    fi
    sleep 0.5
  done
}

# The dumps in the service's log, as its /readyz counts them (asked inside the container).
readyz='import json, os, urllib.request as u; print(json.load(u.urlopen("http://127.0.0.1:%s/readyz" % os.environ["BURDEN_PORT"]))["dumps_logged"])'
dumps_logged() { podman exec "$service" python -c "$readyz"; }

start=$(ms)
start_service
wait_healthy "$start"
healthy_ms=$(( $(ms) - start ))

start=$(ms)
created+=("$rig")
set +e
podman run --name "$rig" --network "$network" ${api_key[@]+"${api_key[@]}"} \
  localhost/burden-integration:latest 2>&1 | tee "$log"
status=${PIPESTATUS[0]}
set -e
rig_ms=$(( $(ms) - start ))

# A stop as a plant's would be (SIGTERM, up to 30 s), then the same volume in a new container:
# the shutdown must be uvicorn's graceful one and every dump logged before it must be there after.
before=$(dumps_logged)
podman stop --time 30 "$service" >/dev/null
stopped=$(podman inspect --format '{{.State.ExitCode}}' "$service")
if [[ $stopped != 0 && $stopped != 143 ]] || ! podman logs "$service" 2>&1 | grep '"Application shutdown complete."' >/dev/null; then
  echo "rig.sh: the service did not shut down gracefully (exit status $stopped); its log:" >&2
  podman logs --tail 20 "$service" >&2 || true
  status=1
fi
podman rm "$service" >/dev/null
start_service
wait_healthy "$(ms)"
after=$(dumps_logged)
if [[ $after != "$before" ]]; then
  echo "rig.sh: $before dumps were logged before the restart, $after after it" >&2
  status=1
fi

echo
echo "rig: images built in $(seconds "$build_ms") (PYTHON_IMAGE=$python_image)"
echo "rig: service healthy $(seconds "$healthy_ms") after start"
grep -E '^(replayed [0-9]+ trace|latency over)' "$log" | sed 's/^/rig: /' || true
echo "rig: stopped with status $stopped; restarted on the same volume: $before dumps logged before, $after after"
echo "rig: integration tests: $(grep -E '[0-9]+ (passed|failed|error)' "$log" | tail -n 1 || echo 'no result'), exit status $status ($(seconds "$rig_ms") with the container)"
exit "$status"
