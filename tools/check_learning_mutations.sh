#!/usr/bin/env bash
# Mutation check of the learning tests: each silent learning bug of issue 9 (outputs left in
# normalised units, no live low-pass filter, input noise after normalisation, attribution
# without dx/dt) is applied in turn, the test that guards it is run, and the file restored.
# Prints "caught" or "MUTATION SURVIVED" per mutation. Usage: tools/check_learning_mutations.sh
set -u
cd "$(dirname "$0")/.."
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
run() { # file, python-replace-old, new, test-selector
  cp "$1" "$tmp/orig"
  python3 - "$1" "$2" "$3" <<'PY'
import sys; p, old, new = sys.argv[1:4]; s = open(p).read(); assert old in s, old; open(p, "w").write(s.replace(old, new))
PY
  if timeout 900 .venv/bin/python -m pytest -q -x tests/test_learning.py -k "$4" -p no:cacheprovider > "$tmp/mut.log" 2>&1; then echo "MUTATION SURVIVED: $1 :: $2"; else echo "caught: $2 -> $(grep -m1 -o 'FAILED [^ ]*' "$tmp/mut.log")"; fi
  cp "$tmp/orig" "$1"
}
run learning/models.py "return y * self.out_std + self.out_mean, new_state" "return y, new_state" "denormalised"
run learning/models.py "        return y * self.out_std + self.out_mean

    # ---" "        return y

    # ---" "denormalised"
run learning/runner.py "self.features = self._lowpass.step(raw)" "self.features = raw" "low_pass"
run learning/train.py "            x = x + noise
" "            x = x + noise * self.policy.in_std
" "noise_scale"
run learning/attribution.py "total[k][i] = (g[1:].abs() * rate).sum(dim=0)" "total[k][i] = g[1:].abs().sum(dim=0)" "rate_of_each"
git status --short learning bilateral
