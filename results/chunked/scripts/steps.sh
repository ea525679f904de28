# The resumable steps of the study's scripts (sourced).
train() {  # name data preset encoder entry-flag seed
  local run="$OUT/models/$1"
  if [ -f "$run/config.json" ]; then echo "skip training $1"; return; fi
  local extra=(); [ -f "$run/last.pt" ] && extra=(--resume)
  /usr/bin/time -f "$1 train wall %e s" $PY/bilateral-train --family chunked --data "$2" \
    --preset "$3" --encoder "$4" "$5" --seed "$6" --out "$run" --no-progress "${extra[@]}"
}
evaluate() {  # name trials eval-seed
  local out="$OUT/eval/$1-e$3"
  if [ -f "$out/success.json" ]; then echo "skip eval $1 e$3"; return; fi
  /usr/bin/time -f "$1 eval e$3 wall %e s" $PY/bilateral-eval --policy "$OUT/models/$1/last.pt" \
    --trials "$2" --seed "$3" --workers 2 --out "$out" --resume --no-progress
}

