#!/usr/bin/env bash
# The target build's `imuctl replay` (run through the emulator) must give the host build's
# attitudes on the same recording, to TOLERANCE_DEG, with identical flags and sensor masks.
#   cross_replay_test.sh --emulator "qemu-aarch64 -L /usr/aarch64-linux-gnu" \
#     --target-imuctl ARM_IMUCTL --host-imuctl HOST_IMUCTL --recording DIR --rows N --tolerance-deg T
set -euo pipefail
emulator="" target="" host="" recording="" rows=3000 tolerance=""
while (($#)); do
  case "$1" in
    --emulator) emulator="$2"; shift 2 ;;
    --target-imuctl) target="$2"; shift 2 ;;
    --host-imuctl) host="$2"; shift 2 ;;
    --recording) recording="$2"; shift 2 ;;
    --rows) rows="$2"; shift 2 ;;
    --tolerance-deg) tolerance="$2"; shift 2 ;;
    *) echo "$0: unknown argument $1" >&2; exit 2 ;;
  esac
done
[[ -x "$host" ]] || { echo "SKIP: no host imuctl at '$host' (build it in the host build first)"; exit 77; }
[[ -f "$recording/input.csv.gz" ]] || { echo "SKIP: no recording at $recording"; exit 77; }

work="$(mktemp -d "${TMPDIR:-/tmp}/imu-cross-replay.XXXXXX")"
trap 'rm -rf "$work"' EXIT
# The first ROWS cycles (header + rows): long enough for the filter to converge, initialise
# and use the magnetometer, short enough for the emulator.
zcat "$recording/input.csv.gz" | awk -v n="$((rows + 1))" 'NR <= n' >"$work/input.csv"

start=$EPOCHREALTIME
# shellcheck disable=SC2086  # the emulator is a command with arguments
$emulator "$target" replay --config "$recording/config.yaml" --input "$work/input.csv" --output "$work/target.csv"
mid=$EPOCHREALTIME
"$host" replay --config "$recording/config.yaml" --input "$work/input.csv" --output "$work/host.csv"
end=$EPOCHREALTIME
awk -v n="$rows" -v a="$start" -v b="$mid" -v c="$end" \
  'BEGIN { printf "replay of %d cycles: target (emulated) %.2f s, host %.2f s\n", n, b - a, c - b }'
python3 "$(dirname "$0")/compare_replays.py" "$work/target.csv" "$work/host.csv" "$tolerance"
