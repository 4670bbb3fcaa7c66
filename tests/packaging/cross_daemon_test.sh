#!/usr/bin/env bash
# The target build's imu-fusiond, run through the emulator on the simulated board, talks to the
# host build's imuctl: attitudes arrive over DDS (loopback only, CYCLONEDDS_URI) with unit
# quaternions and rising cycle numbers, `imuctl status --json` over the control socket shows the
# four sensors fused, and SIGTERM stops the service cleanly. This crosses the architectures on
# both wires (the DDS CDR encoding and the control protocol).
#   cross_daemon_test.sh --emulator "qemu-aarch64 -L /usr/aarch64-linux-gnu" \
#     --target-fusiond ARM_FUSIOND --host-imuctl HOST_IMUCTL --config SIM.yaml --domain ID
set -euo pipefail
emulator="" fusiond="" host="" config="" domain=""
while (($#)); do
  case "$1" in
    --emulator) emulator="$2"; shift 2 ;;
    --target-fusiond) fusiond="$2"; shift 2 ;;
    --host-imuctl) host="$2"; shift 2 ;;
    --config) config="$2"; shift 2 ;;
    --domain) domain="$2"; shift 2 ;;
    *) echo "$0: unknown argument $1" >&2; exit 2 ;;
  esac
done
[[ -x "$host" ]] || { echo "SKIP: no host imuctl at '$host' (build it in the host build first)"; exit 77; }
[[ -n "${CYCLONEDDS_URI:-}" ]] || { echo "FAIL: CYCLONEDDS_URI must point at the loopback config"; exit 1; }

work="$(mktemp -d "${TMPDIR:-/tmp}/imu-cross-daemon.XXXXXX")"
pid=""
cleanup() {
  if [[ -n "$pid" ]] && kill -0 "$pid" 2>/dev/null; then kill -KILL "$pid" 2>/dev/null || true; fi
  rm -rf "$work"
}
trap cleanup EXIT
socket="$work/control.sock"

# No real-time scheduling or memory locking under the emulator (not needed, maybe not allowed).
# shellcheck disable=SC2086  # the emulator is a command with arguments
$emulator "$fusiond" --config "$config" --state-directory "$work/state" --socket "$socket" \
  --set "dds.domain_id=$domain" --set sampler.realtime_priority=0 --set sampler.lock_memory=false \
  >"$work/daemon.log" 2>&1 &
pid=$!

# Up when its control socket answers; bounded (the emulated start can take seconds).
up=0
for _ in $(seq 1 120); do
  if [[ -S "$socket" ]] && "$host" status --json --socket "$socket" >"$work/status.json" 2>/dev/null; then up=1; break; fi
  kill -0 "$pid" 2>/dev/null || break
  sleep 0.5
done
if ((!up)); then echo "FAIL: the emulated daemon did not answer on $socket"; cat "$work/daemon.log"; exit 1; fi

# Attitudes for 3 s, every sample (the host subscriber on the target publisher's domain).
"$host" echo attitude --json --rate 0 --duration 3 --timeout 30 --domain "$domain" >"$work/attitudes.jsonl" ||
  { echo "FAIL: imuctl echo (exit $?)"; cat "$work/daemon.log"; exit 1; }
# The sensors may need a few cycles after start to be fused: take the last status.
"$host" status --json --socket "$socket" >"$work/status.json"

kill -TERM "$pid"
rc=0
for _ in $(seq 1 60); do kill -0 "$pid" 2>/dev/null || break; sleep 0.5; done
if kill -0 "$pid" 2>/dev/null; then echo "FAIL: the daemon did not stop within 30 s of SIGTERM"; exit 1; fi
wait "$pid" || rc=$?
pid=""

python3 - "$work/attitudes.jsonl" "$work/status.json" "$rc" <<'EOF'
import json, math, sys
attitudes = [json.loads(line) for line in open(sys.argv[1]) if line.strip()]
status = json.load(open(sys.argv[2]))
exit_code = int(sys.argv[3])
failures = []
# 3 s at 100 Hz are 300 samples; the emulated daemon and a loaded machine may drop some.
if len(attitudes) < 30:
    failures.append(f"only {len(attitudes)} attitudes in 3 s")
cycles = [a["cycle"] for a in attitudes]
if any(b <= a for a, b in zip(cycles, cycles[1:])):
    failures.append("cycle numbers do not rise")
worst_norm = max((abs(math.sqrt(sum(x * x for x in a["q_world_from_board"])) - 1.0) for a in attitudes), default=1.0)
if worst_norm > 1e-6:
    failures.append(f"a quaternion is {worst_norm:.3g} away from unit norm")
names = [s.get("name") for s in status.get("sensors", [])]
states = [s.get("state") for s in status.get("sensors", [])]
if names != ["imu0", "imu1", "imu2", "imu3"]:
    failures.append(f"status sensors are {names}")
if states != ["ok"] * 4:
    failures.append(f"sensor states are {states}")
if exit_code != 0:
    failures.append(f"the daemon exited {exit_code} on SIGTERM")
print(f"{len(attitudes)} attitudes in 3 s (cycles {cycles[0] if cycles else '-'}..{cycles[-1] if cycles else '-'}), "
      f"largest |q|-1 {worst_norm:.2g}, sensors {list(zip(names, states))}, exit {exit_code}")
for f in failures:
    print("FAIL:", f)
sys.exit(1 if failures else 0)
EOF
