#!/usr/bin/env bash
# Fuzzes every native reader for SECONDS each (libFuzzer build: make
# sanitize-build) starting from the corpus of make_corpus.sh, and prints per target
# the executions, the coverage reached and the findings (crash-*, leak-*,
# timeout-*, oom-* files written to ARTIFACTS/<layout>/).
#   run_fuzz.sh BIN_DIR [SECONDS (60)] [ARTIFACTS (fuzz-findings)] [target ...]
set -uo pipefail
here=$(cd "$(dirname "$0")" && pwd)
bin=${1:?usage: run_fuzz.sh BIN_DIR [SECONDS] [ARTIFACTS] [layout ...]}
seconds=${2:-60}
artifacts=${3:-fuzz-findings}
shift $(( $# < 3 ? $# : 3 ))
layouts=("$@")
(( ${#layouts[@]} )) || layouts=(scene queries descriptors vocabulary words map)
export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1} UBSAN_OPTIONS=${UBSAN_OPTIONS:-halt_on_error=1:print_stacktrace=1}
corpus=$(mktemp -d)
trap 'rm -rf "$corpus"' EXIT
bash "$here/make_corpus.sh" "$corpus" "$bin" >/dev/null
printf '%-12s %10s %8s %6s %s\n' target executions exec/s cov findings
status=0
for layout in "${layouts[@]}"; do
  work=$(mktemp -d)
  cp "$corpus/$layout"/* "$work/"
  mkdir -p "$artifacts/$layout"
  log="$artifacts/$layout/fuzz.log"
  # -fork=1 with -ignore_*: a finding is saved and fuzzing goes on.
  "$bin/fuzz_$layout" "$work" -fork=1 -ignore_crashes=1 -ignore_ooms=1 -ignore_timeouts=1 \
    -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 -max_len=65536 \
    -artifact_prefix="$artifacts/$layout/" >"$log" 2>&1
  last=$(grep -E '^#[0-9]+: cov:' "$log" | tail -1)
  runs=$(sed -E 's/^#([0-9]+):.*/\1/' <<<"$last")
  speed=$(grep -oE 'exec/s:? [0-9]+' <<<"$last" | grep -oE '[0-9]+')
  cov=$(grep -oE 'cov: [0-9]+' <<<"$last" | grep -oE '[0-9]+')
  findings=$(find "$artifacts/$layout" -name 'crash-*' -o -name 'leak-*' -o -name 'timeout-*' -o -name 'oom-*' | wc -l)
  (( findings )) && status=1
  printf '%-12s %10s %8s %6s %s\n' "$layout" "${runs:-?}" "${speed:-?}" "${cov:-?}" "$findings"
  rm -rf "$work"
done
exit $status
