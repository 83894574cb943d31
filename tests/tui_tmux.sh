#!/bin/sh
# Scripted terminal session: start the gaitlab TUI under tmux (100×30), let it analyse the
# demo, switch views, change the cost (the UI must keep answering keys while the
# optimization re-runs), export an SVG, quit, and check that the terminal was restored.
# With the shared trials, a second session opens a folder of bare C3Ds (a Plug-in Gait walk
# and its static, as the capture system wrote them) and shows the walk's moments after Enter.
# Usage: tests/tui_tmux.sh path/to/gaitlab [capture-dir] [shared-trials-dir]
set -eu
BIN=$1
WORK=$(mktemp -d)
CAP=${2:-$WORK}
SHARED=${3:-}
S="gaitlab-tui-test-$$"
trap 'tmux kill-session -t "$S" 2>/dev/null || true; tmux kill-session -t "$S-bare" 2>/dev/null || true; rm -rf "$WORK"' EXIT
fail() { echo "FAIL: $*"; echo "--- screen ---"; tmux capture-pane -p -t "$S" || true; exit 1; }
screen() { tmux capture-pane -p -t "$S"; }
wait_for() { # pattern, seconds
  i=0
  while [ $i -lt $(( $2 * 10 )) ]; do
    if screen | grep -q -- "$1"; then return 0; fi
    sleep 0.1; i=$((i + 1))
  done
  fail "waited $2 s for: $1"
}
mkdir -p "$WORK/trials"
START=$(date +%s%N)
tmux new-session -d -s "$S" -x 100 -y 30 \
  "cd '$WORK/trials' && GAITLAB_TIMING=1 '$BIN' tui --out '$WORK/exports' 2>'$WORK/stderr'; echo \"exit=\$?\" > '$WORK/exit'; stty -a > '$WORK/stty'; sleep 60"
wait_for "Trials" 20
FIRST=$(date +%s%N)
echo "first screen after $(( (FIRST - START) / 1000000 )) ms (tmux polling included)"
wait_for "analysed in" 60
screen | grep -q "demo (embedded)" || fail "trial list"
# Views: 4 = moments.
tmux send-keys -t "$S" 4
wait_for "Joint moments" 5
screen > "$CAP/moments_100x30.txt"
# Change the cost to CIAMS (settings pane: Tab, down twice, →) and switch view at once.
tmux send-keys -t "$S" Tab Down Down Right 7
wait_for "Muscle activations" 5
wait_for "optimization only\|optimization re-run" 5
wait_for "optimization re-run in" 60
wait_for "CIAMS" 5
screen > "$CAP/activations_100x30.txt"
# The UI still answers: help opens and closes.
tmux send-keys -t "$S" '?'
wait_for "Esc or ? closes" 5
tmux send-keys -t "$S" Escape
# Small terminals: at 80×24 and 70×20 every view's tab is on the bar when selected (] steps
# through them all), the status line names the help key, and the help scrolls.
for size in 80x24 70x20; do
  tmux resize-window -t "$S" -x "${size%x*}" -y "${size#*x}"
  sleep 0.3
  tmux send-keys -t "$S" 1
  n=1
  for name in "Mark" "GRF" "Angle" "Mom" "React" "Resid" "Activ" "Force" "Arms" "SO" "Pow" "QA" "EMG" "Sess" "Warn"; do
    wait_for "$name" 5
    screen | head -1 | grep -q -- "$name" || fail "$size: view $n ($name) not on the tab bar"
    screen | tail -1 | grep -q -- "? help" || fail "$size: no help hint on the status line"
    screen > "$CAP/view${n}_$size.txt"
    tmux send-keys -t "$S" ']'
    n=$((n + 1))
    sleep 0.1
  done
  tmux send-keys -t "$S" '?'
  wait_for "Esc or ? closes" 5
  screen > "$CAP/help_$size.txt"
  tmux send-keys -t "$S" PageDown PageDown
  wait_for "Space " 5
  tmux send-keys -t "$S" Escape
done
tmux resize-window -t "$S" -x 100 -y 30
sleep 0.3
tmux send-keys -t "$S" 7
wait_for "Muscle activations" 5
# Export the current view as SVG.
tmux send-keys -t "$S" e
wait_for "wrote .*activations_glut_med_ant.svg" 10
ls "$WORK"/exports/demo/figures/*.svg >/dev/null 2>&1 || fail "no SVG written"
grep -q "<svg" "$WORK"/exports/demo/figures/*.svg || fail "SVG content"
# Quit: the terminal is restored (canonical mode and echo back on, alternate screen left).
tmux send-keys -t "$S" q
i=0; while [ ! -f "$WORK/stty" ] && [ $i -lt 100 ]; do sleep 0.1; i=$((i + 1)); done
[ -f "$WORK/exit" ] || fail "gaitlab did not exit"
grep -q "exit=0" "$WORK/exit" || fail "exit status $(cat "$WORK/exit")"
grep -q -- "-icanon" "$WORK/stty" && fail "terminal left in raw mode"
grep -q -- "-echo " "$WORK/stty" && fail "terminal left without echo"
screen | grep -q "Trials" && fail "alternate screen not left"
cat "$WORK/stderr"
echo "OK: tmux session passed"
# Signals: SIGTERM and SIGHUP while the TUI shows results end it with 128 + n and the
# terminal restored (canonical mode, echo, alternate screen left).
for SIG in TERM HUP; do
  S="gaitlab-tui-sig-$SIG-$$"
  rm -f "$WORK/pid" "$WORK/exit" "$WORK/stty"
  tmux new-session -d -s "$S" -x 100 -y 30 \
    "cd '$WORK/trials' && sh -c 'echo \$\$ > \"$WORK/pid\"; exec \"$BIN\" tui --out \"$WORK/exports\"' 2>'$WORK/stderr-sig'; echo \"exit=\$?\" > '$WORK/exit'; stty -a > '$WORK/stty'; sleep 60"
  wait_for "analysed in" 60
  kill -$SIG "$(cat "$WORK/pid")"
  i=0; while [ ! -f "$WORK/stty" ] && [ $i -lt 100 ]; do sleep 0.1; i=$((i + 1)); done
  [ -f "$WORK/exit" ] || fail "gaitlab did not exit on SIG$SIG"
  case $SIG in TERM) WANT=143 ;; HUP) WANT=129 ;; esac
  grep -q "exit=$WANT" "$WORK/exit" || fail "SIG$SIG: exit status $(cat "$WORK/exit"), expected $WANT"
  grep -q -- "-icanon" "$WORK/stty" && fail "SIG$SIG: terminal left in raw mode"
  grep -q -- "-echo " "$WORK/stty" && fail "SIG$SIG: terminal left without echo"
  screen | grep -q "Trials" && fail "SIG$SIG: alternate screen not left"
  grep -q "SIG$SIG received" "$WORK/stderr-sig" || fail "SIG$SIG: no message ($(cat "$WORK/stderr-sig"))"
  tmux kill-session -t "$S" 2>/dev/null || true
  echo "OK: SIG$SIG restores the terminal (exit $WANT)"
done
S="gaitlab-tui-test-$$"
if [ -z "$SHARED" ] || [ ! -d "$SHARED/c3d-vicon-pig-fullbody" ]; then
  echo "skipped the bare-C3D session: no shared trials"
  exit 0
fi
# A folder of bare C3Ds: the walk is listed as "check" (its marker diameter fitted), the
# calibration as static; Enter on the walk analyses it to its moments.
mkdir -p "$WORK/bare"
cp "$SHARED/c3d-vicon-pig-fullbody/PiG_Motion-FlatFoot-Full.c3d" "$SHARED/c3d-vicon-pig-fullbody/PiG_Calibration-FlatFoot-Full.c3d" "$WORK/bare/"
S="$S-bare"
tmux new-session -d -s "$S" -x 120 -y 36 \
  "'$BIN' tui '$WORK/bare' --out '$WORK/exports-bare' 2>'$WORK/stderr-bare'; echo \"exit=\$?\" > '$WORK/exit-bare'; sleep 60"
wait_for "static  *PiG_Calib" 60
wait_for "check  *PiG_Motion" 60
# The list: the calibration, the walk, the demo last; nothing analysed until asked.
screen | grep -q "analysed in" && fail "a trial was analysed before the user asked"
tmux send-keys -t "$S" Down Enter
wait_for "analysed in" 60
tmux send-keys -t "$S" 4
wait_for "Joint moments" 5
screen | grep -q "hip, sagittal" || fail "the walk's moments"
screen > "$CAP/bare_c3d_moments_120x36.txt"
tmux send-keys -t "$S" q
i=0; while [ ! -f "$WORK/exit-bare" ] && [ $i -lt 100 ]; do sleep 0.1; i=$((i + 1)); done
grep -q "exit=0" "$WORK/exit-bare" || fail "exit status of the bare-C3D session"
echo "OK: bare-C3D session passed"
