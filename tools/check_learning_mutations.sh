#!/usr/bin/env bash
# Mutation check of the learning tests: each silent learning bug (outputs left in normalised
# units, no live low-pass filter, input noise after normalisation, attribution without dx/dt;
# for the chunked family a chunk shifted by one step, reversed ensembling weights, a chunk
# left normalised, the mask dropped, the input noise dropped or moved to the other space,
# the cosine schedule or its warm-up dropped, the configured chunk or ensembling decay
# ignored; for both, best.pt kept by the last epoch instead of the lowest validation loss)
# is applied in turn, the test that guards it is run, and the file restored.
# Prints "caught" or "MUTATION SURVIVED" per mutation. Usage: tools/check_learning_mutations.sh
set -u
cd "$(dirname "$0")/.."
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
run() { # file, python-replace-old, new, test-selector[, test file]
  cp "$1" "$tmp/orig"
  python3 - "$1" "$2" "$3" <<'PY'
import sys; p, old, new = sys.argv[1:4]; s = open(p).read(); assert old in s, old; open(p, "w").write(s.replace(old, new))
PY
  if timeout 900 .venv/bin/python -m pytest -q -x "${5:-tests/test_learning.py}" -k "$4" -p no:cacheprovider > "$tmp/mut.log" 2>&1; then echo "MUTATION SURVIVED: $1 :: $2"; else echo "caught: $2 -> $(grep -m1 -o 'FAILED [^ ]*' "$tmp/mut.log")"; fi
  cp "$tmp/orig" "$1"
}
run learning/models.py "return y * self.out_std + self.out_mean, new_state" "return y, new_state" "denormalised"
run learning/models.py "            out = y * self.out_std + self.out_mean
" "            out = y
" "denormalised"
run learning/runner.py "self.features = self._lowpass.step(raw)" "self.features = raw" "low_pass"
run learning/trainer.py "            x = x + noise
" "            x = x + noise * self.policy.in_std
" "noise_scale"
run learning/attribution.py "total[k][i] = (g[1:].abs() * rate).sum(dim=0)" "total[k][i] = g[1:].abs().sum(dim=0)" "rate_of_each"
run learning/chunked_train.py "return targets[rows[:, None], t.clamp(max=seq_len - 1)], mask" "return targets[rows[:, None], (t + 1).clamp(max=seq_len - 1)], mask" "chunk_target or first_chunk" tests/test_chunked.py
run learning/chunked.py "    w = np.exp(-decay * np.arange(n))" "    w = np.exp(-decay * np.arange(n))[::-1]" "ensembling or blends" tests/test_chunked.py
run learning/chunked.py "        covering = np.stack([c[t - s] for s, c in self.history])  # oldest first" "        covering = np.stack([c[t - s] for s, c in self.history][::-1])" "blends" tests/test_chunked.py
run learning/chunked.py "        return chunk_norm * self.out_std + self.out_mean" "        return chunk_norm" "denormalised or round_trip" tests/test_chunked.py
run learning/chunked_train.py "    return (err * mask).sum() / mask.sum().clamp(min=1.0)" "    return err.mean()" "masked_chunk_loss" tests/test_chunked.py
run learning/chunked_train.py "            x = x + noise
" "            x = x
" "noisy_inputs" tests/test_chunked.py
run learning/chunked_train.py "self._predict(samples, self.input_noise(epoch, step, len(samples)))" "self._predict(samples, None)" "noisy_inputs" tests/test_chunked.py
run learning/models.py "    return table.index_select(0, index.reshape(-1)).reshape(*index.shape, table.shape[-1])" "    return table[index]" "gather_rows" tests/test_families.py
run learning/chunked_train.py '        if cfg.input_noise_space == "normalised":' '        if False:' "configured_variance" tests/test_chunked.py
run learning/chunked_train.py "            scale = 0.5 * (1.0 + math.cos(math.pi * min(k, total) / max(total, 1)))" "            scale = 1.0" "cosine" tests/test_chunked.py
run learning/chunked_train.py "            scale *= (k + 1) / cfg.warmup_steps" "            scale *= 1.0" "cosine" tests/test_chunked.py
run learning/chunked_train.py "y, mask = chunk_targets(self.targets, self.lengths, rows, steps, self.config.model.chunk)" "y, mask = chunk_targets(self.targets, self.lengths, rows, steps, 20)" "lowers_the_chunk_loss" tests/test_chunked.py
run learning/chunked.py "        self.decay = members[0].cfg.ensemble_decay" "        self.decay = 0.01" "blends" tests/test_chunked.py
run learning/trainer.py "            improved = val_loss < self.best_val" "            improved = True" "best_pt_holds" tests/test_chunked.py
git status --short learning bilateral
