#!/bin/bash
# The scene bounds of issue 15, as README.md's "Measured: the scene bounds" gives them; gen.py writes the scenes.
OUT=${OUT:-/tmp/bs-m}
# usage: wait.sh BINDIR [coordinator flags...]: submits the 65-light scene, and 1 s later the one-triangle scene;
# prints how long each `farm submit --detach` took and the coordinator's peak memory and log lines.
BIN=$1; shift 1
LOG=$(mktemp $OUT/coord.XXXX.log)
$BIN/farm-coordinator --listen 127.0.0.1:0 "$@" > $LOG.out 2> $LOG &
PID=$!
for i in $(seq 100); do grep -q listening $LOG.out && break; sleep 0.1; done
ADDR=$(sed -n 's/farm-coordinator listening on //p' $LOG.out)
( S=$(date +%s.%N); $BIN/farm submit $OUT/lights/scene.toml --detach --coordinator http://$ADDR > $OUT/heavy.out 2>&1; echo "heavy rc=$? seconds=$(echo "$(date +%s.%N) - $S" | bc) $(tail -c 250 $OUT/heavy.out)" ) &
HEAVY=$!
sleep 1
S=$(date +%s.%N); $BIN/farm submit $OUT/small/scene.toml --detach --coordinator http://$ADDR > $OUT/small.out 2>&1
echo "small rc=$? seconds=$(echo "$(date +%s.%N) - $S" | bc) $(tail -c 200 $OUT/small.out)"
wait $HEAVY
grep -E "VmHWM" /proc/$PID/status
grep -o "scene prepared.*" $LOG | sed 's/blob=[0-9a-f]* //' | head -c 600; echo
kill $PID; wait $PID 2>/dev/null
