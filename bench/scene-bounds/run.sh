#!/bin/bash
# The scene bounds of issue 15, as README.md's "Measured: the scene bounds" gives them; gen.py writes the scenes.
OUT=${OUT:-/tmp/bs-m}
# usage: run.sh BINDIR SCENE_DIR [coordinator flags...]: starts a coordinator, submits SCENE_DIR/scene.toml
# with `farm submit --detach`, prints the client's time and output and the coordinator's VmHWM, then stops it.
BIN=$1; SCENE=$2; shift 2
LOG=$(mktemp $OUT/coord.XXXX.log)
$BIN/farm-coordinator --listen 127.0.0.1:0 "$@" > $LOG.out 2> $LOG &
PID=$!
for i in $(seq 100); do grep -q listening $LOG.out && break; sleep 0.1; done
ADDR=$(sed -n 's/farm-coordinator listening on //p' $LOG.out)
ROOTARG=""; $BIN/farm submit --help | grep -q -- --root && ROOTARG="--root $SCENE"
START=$(date +%s.%N)
$BIN/farm submit $SCENE/scene.toml $ROOTARG --detach --coordinator http://$ADDR > $OUT/client.out 2> $OUT/client.err
RC=$?
END=$(date +%s.%N)
echo "client rc=$RC seconds=$(echo "$END - $START" | bc) stdout=$(head -c 200 $OUT/client.out) stderr_lines=$(wc -l < $OUT/client.err) stderr_head=$(head -c 300 $OUT/client.err)"
grep -E "VmHWM|VmRSS" /proc/$PID/status | tr '\n' ' '; echo
echo "jobs: $($BIN/farm jobs --coordinator http://$ADDR 2>&1 | head -c 400)"
grep -o "scene prepared.*" $LOG | head -c 300; grep -o "blob_bytes=[0-9]*\|load_s=[0-9.]*\|prepare_s=[0-9.]*" $LOG | tr '\n' ' '; echo
kill $PID; wait $PID 2>/dev/null
