"""The chunked transformer family (learning/chunked.py, learning/chunked_train.py): the chunk
target, its mask, temporal ensembling, denormalisation, training, save and load, and a real
MuJoCo rollout through the runner."""

import json
import math

import numpy as np
import pytest
import torch

from learning.checkpoint import save_checkpoint
from learning.chunked import (
    ChunkedConfig,
    ChunkedTrainConfig,
    ChunkedTransformer,
    ChunkStepper,
    chunked_preset,
    ensembling_weights,
)
from learning.chunked_train import ChunkTrainer, chunk_targets, masked_chunk_loss, valid_samples
from learning.config import Config, ConfigError
from learning.dataset import build_training_set
from learning.families import config_from_dict
from learning.runner import PolicyRunner, load_policy, policy_from_checkpoint
from tests.fixtures import CHUNKED_CHECKPOINT, LSTM_CHECKPOINT
from tests.fixtures import rollout as committed_rollout
from tests.test_ensemble import _drive  # one episode of a runner on given inputs


@pytest.fixture(scope="module")
def data(small_dataset):
    return build_training_set(small_dataset)


def _smoke(**model) -> Config:
    config = chunked_preset("smoke")
    if model:
        from dataclasses import replace

        config = Config(replace(config.model, **model), config.train)
    return config


# ------------------------------------------------------------------------- chunk targets
def test_chunk_target_is_the_next_k_leader_samples_and_masked_past_the_end():
    """targets[r, t] is the leader at t + 1 (the LSTM's next-step target): the chunk of
    sample (r, t) is targets[r, t : t + k]; steps at or past the sequence's real length are
    masked (the padding is not imitated), and the index never leaves the padded array."""
    rows_n, seq_len, k = 2, 10, 4
    targets = torch.zeros(rows_n, seq_len, 24)
    for r in range(rows_n):
        for t in range(seq_len):
            targets[r, t] = 100 * r + t  # every feature encodes (row, step)
    lengths = torch.tensor([10, 6])
    rows = torch.tensor([0, 1, 1, 0])
    steps = torch.tensor([0, 3, 5, 8])
    chunk, mask = chunk_targets(targets, lengths, rows, steps, k)
    assert chunk.shape == (4, k, 24) and mask.shape == (4, k)
    expected = np.array([[0, 1, 2, 3], [103, 104, 105, 106], [105, 106, 107, 108], [8, 9, 9, 9]])
    np.testing.assert_array_equal(chunk[:, :, 0], expected)  # past the padded end: its last
    np.testing.assert_array_equal(mask, [[1, 1, 1, 1], [1, 1, 1, 0], [1, 0, 0, 0], [1, 1, 0, 0]])


def test_first_chunk_entry_is_the_lstm_next_step_target(data):
    """On a real training set, the chunk's first entry is the each-layer LSTM's target at the
    same (sequence, step): both families imitate the same leader samples."""
    samples = valid_samples(data, "train")
    pick = samples[:: max(1, len(samples) // 50)]
    targets = torch.as_tensor(data.targets)
    lengths = torch.as_tensor(data.lengths)
    rows, steps = torch.as_tensor(pick[:, 0]), torch.as_tensor(pick[:, 1])
    chunk, mask = chunk_targets(targets, lengths, rows, steps, 5)
    np.testing.assert_array_equal(chunk[:, 0].numpy(), data.targets[pick[:, 0], pick[:, 1]])
    inside = mask[:, 3].numpy() > 0
    later = data.targets[pick[:, 0], np.minimum(pick[:, 1] + 3, data.seq_len - 1)]
    np.testing.assert_array_equal(chunk[:, 3].numpy()[inside], later[inside])
    assert np.all(pick[:, 1] < np.minimum(data.lengths[pick[:, 0]], data.seq_len))


def test_masked_chunk_loss_ignores_masked_steps_and_joint_2():
    pred = torch.zeros(1, 3, 24)
    target = torch.zeros(1, 3, 24)
    target[0, 2] = 5.0  # masked away
    target[0, 0, 2] = 7.0  # joint 2's theta: not in the loss
    mask = torch.tensor([[1.0, 1.0, 0.0]])
    assert float(masked_chunk_loss(pred, target, mask)) == 0.0
    target[0, 1, 0] = 2.1
    assert math.isclose(float(masked_chunk_loss(pred, target, mask)), 2.1 / 21 / 2, rel_tol=1e-6)
    assert math.isclose(
        float(masked_chunk_loss(pred, target, mask, "mse")), 2.1**2 / 21 / 2, rel_tol=1e-6
    )


# ----------------------------------------------------------------- temporal ensembling
def test_ensembling_weights_favour_the_oldest_chunk_by_exp_decay():
    w = ensembling_weights(3, 0.5)
    np.testing.assert_allclose(w, np.exp([0.0, -0.5, -1.0]) / np.exp([0.0, -0.5, -1.0]).sum())
    assert w[0] > w[1] > w[2]  # ACT's order: index 0 is the oldest prediction
    np.testing.assert_allclose(ensembling_weights(4, 0.0), 0.25)
    assert ensembling_weights(1, 3.0).tolist() == [1.0]


def test_a_negative_ensembling_decay_weighs_the_newest_chunk_most():
    w = ensembling_weights(20, -0.5)
    expected = np.exp(0.5 * np.arange(20))
    np.testing.assert_allclose(w, expected / expected.sum())
    assert w[-1] > 0.39 and w[0] < 1e-4  # the newest (last) dominates
    assert np.isfinite(ensembling_weights(20, -10.0)).all()
    ChunkedConfig(ensemble_decay=-0.5).validate()


def _random_policy(seed: int, **model) -> ChunkedTransformer:
    torch.manual_seed(seed)
    policy = ChunkedTransformer(_smoke(**model).model)
    g = torch.Generator().manual_seed(seed + 50)
    policy.in_std.copy_(torch.rand(24, generator=g) + 0.5)
    policy.out_mean.copy_(torch.randn(24, generator=g))
    policy.out_std.copy_(torch.rand(24, generator=g) * 2 + 0.5)
    return policy.eval()


def test_stepper_blends_the_covering_chunks_oldest_first():
    """Over more steps than a chunk, the command at step t is sum_i w_i c_{s_i}[t - s_i] over
    the chunks s_i = max(0, t-k+1) .. t still covering t, w = ensembling_weights (oldest
    first): recomputed here from the chunks the stepper predicted."""
    policy = _random_policy(1, ensemble_decay=0.7)  # a large decay: the order matters
    stepper = ChunkStepper([policy])
    k = policy.cfg.chunk
    rng = np.random.default_rng(0)
    chunks, commands = [], []
    for _ in range(2 * k + 3):
        features = rng.normal(0, 1, 24)
        frame = rng.integers(0, 256, (64, 64, 3), dtype=np.uint8)
        commands.append(stepper.act(features, frame))
        chunks.append(stepper.last_chunk)
    for t in range(len(commands)):
        starts = range(max(0, t - k + 1), t + 1)
        covering = np.stack([chunks[s][t - s] for s in starts])
        expected = ensembling_weights(len(covering), 0.7) @ covering
        np.testing.assert_allclose(commands[t], expected, rtol=1e-6, atol=1e-9)
        if len(covering) > 1:  # reversed weights would give another command
            reversed_ = ensembling_weights(len(covering), 0.7)[::-1] @ covering
            assert np.abs(commands[t] - reversed_).max() > 1e-3
    np.testing.assert_array_equal(commands[0], chunks[0][0])  # the first step: one chunk
    stepper.reset()
    features = rng.normal(0, 1, 24)
    frame = rng.integers(0, 256, (64, 64, 3), dtype=np.uint8)
    np.testing.assert_array_equal(stepper.act(features, frame), stepper.last_chunk[0])


def test_predicted_chunk_is_denormalised_by_the_policy_buffers():
    policy = _random_policy(2)
    x = torch.randn(3, 24)
    images = torch.randint(0, 256, (3, 64, 64, 3), dtype=torch.uint8)
    raw = policy.predict_chunk(x, images)
    with torch.no_grad():
        norm = policy.forward_normalised(
            (x - policy.in_mean) / policy.in_std, policy.image_input(images)
        )
    np.testing.assert_allclose(raw, norm * policy.out_std + policy.out_mean, rtol=1e-5, atol=1e-6)
    assert float((raw - norm).abs().max()) > 0.1  # the buffers are far from the identity


@pytest.mark.parametrize("encoder", ["mlp", "spatial-softmax"])
@pytest.mark.parametrize("entry", ["tokens", "first"])
def test_image_entry_decides_where_the_image_reaches_the_transformer(encoder, entry):
    """``tokens``: 16 image tokens beside the state token; ``first``: the 32 image features
    in the state token only. Either way a different frame changes the chunk."""
    policy = _random_policy(3, encoder=encoder, image_entry=entry)
    images = torch.randint(0, 256, (2, 64, 64, 3), dtype=torch.uint8)
    image_in = policy.image_input(images)
    assert image_in.shape == ((2, 16, policy.cfg.d_model) if entry == "tokens" else (2, 32))
    x = torch.zeros(2, 24)
    chunk = policy.predict_chunk(x, images)
    assert chunk.shape == (2, policy.cfg.chunk, 24)
    assert float((chunk[0] - chunk[1]).abs().max()) > 1e-5


def test_config_rejects_bad_fields_and_lstm_only_settings():
    with pytest.raises(ConfigError, match="image_entry"):
        ChunkedConfig(image_entry="everywhere").validate()
    with pytest.raises(ConfigError, match="multiple of heads"):
        ChunkedConfig(d_model=30, heads=4).validate()
    with pytest.raises(ConfigError, match="chunk"):
        ChunkedConfig(chunk=0).validate()
    for decay in (float("nan"), 11.0, -11.0):
        with pytest.raises(ConfigError, match="ensemble_decay"):
            ChunkedConfig(ensemble_decay=decay).validate()
    with pytest.raises(ConfigError, match="offsets_per_batch"):
        ChunkedTrainConfig(offsets_per_batch=2).validate()
    with pytest.raises(ConfigError, match="unknown preset"):
        chunked_preset("paper")
    with pytest.raises(ConfigError, match="unknown field"):
        config_from_dict({"family": "chunked", "model": {"lstm_layers": 2}})


# --------------------------------------------------------------------- training, loading
@pytest.fixture(scope="module")
def trained(data, tmp_path_factory):
    out = tmp_path_factory.mktemp("chunked")
    config = _smoke()
    train = ChunkedTrainConfig(epochs=6, batch_size=8, samples_per_epoch=256, warmup_steps=10)
    config = Config(config.model, train)
    trainer = ChunkTrainer(config, data, out, torch.device("cpu"))
    before = trainer.validation_loss()
    history = trainer.run(progress=False)
    return out, before, history, trainer


def test_training_lowers_the_chunk_loss_and_saves_a_chunked_checkpoint(trained):
    out, before, history, _ = trained
    assert len(history) == 6
    assert history[-1]["val_loss"] < 0.8 * before
    state = torch.load(out / "best.pt", weights_only=False)
    assert state["family"] == "chunked" and state["config"]["family"] == "chunked"
    for name in ("best.pt", "last.pt", "log.csv", "loss.png", "config.json"):
        assert (out / name).exists()


def test_best_pt_holds_the_epoch_of_the_lowest_validation_loss(data, tmp_path):
    """The checkpoint rule: best.pt is the epoch whose validation loss is lowest, not the last
    (validation losses scripted 0.5, 0.2, 0.4: epoch 1), its weights those kept at epoch 2."""
    train = ChunkedTrainConfig(epochs=3, batch_size=8, samples_per_epoch=16, val_samples=16,
                               keep_every=1)  # fmt: skip
    trainer = ChunkTrainer(Config(_smoke().model, train), data, tmp_path, torch.device("cpu"))
    scripted = iter([0.5, 0.2, 0.4])
    trainer.validation_loss = lambda: next(scripted)
    trainer.run(progress=False)
    best = torch.load(tmp_path / "best.pt", weights_only=False)
    kept = torch.load(tmp_path / "epoch_0002.pt", weights_only=False)
    last = torch.load(tmp_path / "epoch_0003.pt", weights_only=False)
    assert best["epoch"] == 1 and last["epoch"] == 2
    for name, value in best["model"].items():
        assert torch.equal(value, kept["model"][name]), name
    assert any(not torch.equal(v, last["model"][k]) for k, v in best["model"].items())


def test_checkpoint_round_trip_gives_the_same_module_and_config(trained):
    out, _, _, trainer = trained
    policy, state = policy_from_checkpoint(out / "last.pt")
    assert isinstance(policy, ChunkedTransformer)
    assert config_from_dict(state["config"]) == trainer.config
    ours = trainer.policy.state_dict()
    for key, value in policy.state_dict().items():
        assert torch.equal(value, ours[key]), key
    x = torch.as_tensor(trainer.data.inputs[0, :4])
    frames = torch.as_tensor(trainer.data.frames[trainer.data.image_index[0, :4]])
    trainer.policy.eval()
    assert torch.equal(policy.predict_chunk(x, frames), trainer.policy.predict_chunk(x, frames))


def test_resume_continues_the_run_exactly(data, tmp_path):
    """Three epochs, then --resume to five: the same weights as five epochs in one go."""
    train = ChunkedTrainConfig(epochs=5, batch_size=8, samples_per_epoch=32, val_samples=16)
    config = Config(_smoke().model, train)
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    ChunkTrainer(config, data, tmp_path / "a", torch.device("cpu")).run(progress=False)
    ChunkTrainer(config, data, tmp_path / "b", torch.device("cpu")).run(epochs=3, progress=False)
    resumed = ChunkTrainer(config, data, tmp_path / "b", torch.device("cpu"), resume=True)
    assert resumed.start_epoch == 3
    resumed.run(progress=False)
    a = torch.load(tmp_path / "a" / "last.pt", weights_only=False)["model"]
    b = torch.load(tmp_path / "b" / "last.pt", weights_only=False)["model"]
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_learning_rate_warms_up_then_follows_the_cosine_to_zero(data, tmp_path):
    train = ChunkedTrainConfig(
        epochs=4, batch_size=8, samples_per_epoch=80, warmup_steps=5, val_samples=16
    )
    config = Config(_smoke().model, train)
    trainer = ChunkTrainer(config, data, tmp_path, torch.device("cpu"))
    lr = config.train.lr
    assert trainer.steps_per_epoch() == 10
    assert math.isclose(trainer.learning_rate(0, 0), lr * 0.2 * 1.0, rel_tol=1e-3)
    assert math.isclose(trainer.learning_rate(2, 0), lr * 0.5, rel_tol=1e-9)  # half way
    assert trainer.learning_rate(3, 9) < 0.01 * lr


# ------------------------------------------------------------------- a real rollout
def test_runner_drives_a_real_rollout_through_the_chunk_stepper(tmp_path):
    """A chunked checkpoint through bilateral-run's rollout (MuJoCo physics, follower
    controller, 500 Hz filter, camera): one command per 50 Hz step, and a fresh stepper fed
    the features and frames the rollout recorded gives the same commands, so each is the
    temporal ensemble of the chunks predicted from what the runner observed."""
    from learning.autonomous import run_policy

    policy = _random_policy(4, ensemble_decay=0.3)
    config = _smoke(ensemble_decay=0.3)
    norm = {k: getattr(policy, k).tolist() for k in ("in_mean", "in_std", "out_mean", "out_std")}
    extra = {"seq_len": 30, "normalisation": norm, "builder": {"lowpass_hz": 10.0}}
    save_checkpoint(tmp_path / "c.pt", policy, None, config, 0, extra)
    loaded, state = load_policy(tmp_path / "c.pt")
    result = run_policy(loaded, state, position=2.0, seed=3)
    assert result.predictions.shape == (30, 24) and np.all(np.isfinite(result.predictions))
    assert np.abs(np.diff(result.predictions, axis=0)).max() > 1e-4
    replay = ChunkStepper([loaded])
    again = np.array(
        [replay.act(f, im) for f, im in zip(result.features, result.frames, strict=True)]
    )
    np.testing.assert_allclose(again, result.predictions, rtol=1e-5, atol=1e-6)
    runner = PolicyRunner(loaded, state)
    assert isinstance(runner.stepper, ChunkStepper) and runner.steps == 30
    with pytest.raises(ValueError, match="lstm family only"):
        PolicyRunner(loaded, state, image_lowpass_hz=5.0)


def _save_random(path, seed: int, seq_len: int = 30) -> None:
    policy = _random_policy(seed, ensemble_decay=0.3)
    norm = {k: getattr(policy, k).tolist() for k in ("in_mean", "in_std", "out_mean", "out_std")}
    extra = {"seq_len": seq_len, "normalisation": norm, "builder": {"lowpass_hz": 10.0}}
    save_checkpoint(path, policy, None, _smoke(ensemble_decay=0.3), 0, extra)


def test_a_chunked_ensemble_commands_the_mean_of_its_members_and_refuses_another_family(tmp_path):
    """Members' chunks are averaged before the (linear) temporal ensembling, so the ensemble's
    command is the mean of the members' commands run alone; a member of the lstm family in a
    chunked ensemble is refused, naming the file."""
    from learning.checkpoint import CheckpointError

    for seed in (5, 6):
        _save_random(tmp_path / f"m{seed}.pt", seed)
    (tmp_path / "e.toml").write_text('members = ["m5.pt", "m6.pt"]\n')
    rng = np.random.default_rng(4)
    joints = rng.normal(0, 0.3, (8, 24))
    frames = rng.integers(0, 256, (8, 64, 64, 3), dtype=np.uint8)

    def drive(path):
        return _drive(PolicyRunner(*load_policy(path)), joints, frames)

    alone = [drive(tmp_path / f"m{s}.pt") for s in (5, 6)]
    np.testing.assert_allclose(drive(tmp_path / "e.toml"), (alone[0] + alone[1]) / 2, atol=1e-5)
    assert np.abs(alone[0] - alone[1]).max() > 1e-3
    lstm = LSTM_CHECKPOINT
    (tmp_path / "mixed.toml").write_text(f'members = ["m5.pt", "{lstm}"]\n')
    with pytest.raises(CheckpointError, match="family = 'lstm'"):
        load_policy(tmp_path / "mixed.toml")


@pytest.mark.parametrize("space", ["raw", "normalised"])
def test_input_noise_has_the_configured_variance_in_its_space(data, tmp_path, space):
    train = ChunkedTrainConfig(batch_size=8, samples_per_epoch=64, input_noise_space=space)
    trainer = ChunkTrainer(Config(_smoke().model, train), data, tmp_path, torch.device("cpu"))
    noise = torch.cat([trainer.input_noise(0, s, 4000) for s in range(3)])
    scale = trainer.policy.in_std if space == "normalised" else torch.ones(24)
    std = (noise / scale).std(0)
    np.testing.assert_allclose(std.numpy(), 0.1, rtol=0.05)  # variance 0.01 in its space
    assert torch.equal(trainer.input_noise(2, 1, 5), trainer.input_noise(2, 1, 5))
    assert not torch.equal(trainer.input_noise(2, 1, 5), trainer.input_noise(2, 2, 5))


def test_a_training_step_feeds_the_model_the_noisy_inputs(data, tmp_path):
    """The input noise is the regulariser the chunked recipe rests on (the demo's row went
    from 47 % to 86 % with it): a step's loss is that of the noisy inputs, not the clean."""
    from learning.chunked_train import masked_chunk_loss

    train = ChunkedTrainConfig(batch_size=8, samples_per_epoch=64)
    trainer = ChunkTrainer(Config(_smoke().model, train), data, tmp_path, torch.device("cpu"))
    samples = trainer.epoch_order(0)[:8]
    trainer.policy.train()
    torch.manual_seed(0)  # dropout, if any, the same in all three

    def loss(noise):
        torch.manual_seed(0)
        with torch.no_grad():
            return float(masked_chunk_loss(*trainer._predict(samples, noise), train.command_loss))

    noisy, clean = loss(trainer.input_noise(0, 0, 8)), loss(None)
    assert abs(noisy - clean) > 1e-4 * clean
    torch.manual_seed(0)
    assert trainer.train_step(0, 0) == pytest.approx(noisy, rel=1e-6)


def test_residual_skip_is_fitted_on_the_training_set_and_added_to_every_chunk_entry(data, tmp_path):
    """``residual``: gain and bias are the per-feature least-squares line from the normalised
    input to the normalised next target (theta about +1, the torques negative: the leader
    pushes back), and the skip adds the same line to each of the k entries."""
    from learning.chunked_train import fit_skip

    config = _smoke(residual=True)
    trainer = ChunkTrainer(config, data, tmp_path, torch.device("cpu"))
    gain, bias = fit_skip(data, trainer.norm)
    np.testing.assert_allclose(trainer.policy.skip_gain, gain, rtol=1e-6)
    moving = [0, 1, 3, 5, 6]  # joint 2 is locked, joint 4 and the gripper barely move here
    assert np.all(gain[moving] > 0.9) and np.mean(gain[16:24] < 0) >= 0.5
    policy = trainer.policy.eval()
    x = torch.randn(2, 24)
    images = torch.randint(0, 256, (2, 64, 64, 3), dtype=torch.uint8)
    with torch.no_grad():
        with_skip = policy.forward_normalised(x, policy.image_input(images))
        policy.cfg = ChunkedConfig(**{**policy.cfg.__dict__, "residual": False})
        without = policy.forward_normalised(x, policy.image_input(images))
    skip = policy.skip_gain * x + policy.skip_bias
    np.testing.assert_allclose(with_skip - without, skip[:, None].expand_as(without), atol=1e-5)


def test_a_checkpoint_without_the_skip_buffers_loads_with_the_skip_off(tmp_path):
    policy = _random_policy(7)
    state = {k: v for k, v in policy.state_dict().items() if not k.startswith("skip_")}
    again = ChunkedTransformer(policy.cfg)
    again.load_state_dict(state)
    assert float(again.skip_gain.abs().sum() + again.skip_bias.abs().sum()) == 0.0
    with_skip = ChunkedTransformer(_smoke(residual=True).model)
    with pytest.raises(RuntimeError, match="skip_gain"):
        with_skip.load_state_dict(state)  # a skip model must carry its fitted skip


def test_bilateral_run_and_select_take_chunked_checkpoints(tmp_path):
    """The commands through the one loading door: bilateral-run writes its report for a
    chunked checkpoint, bilateral-select ranks two of them (short 30-step rollouts)."""

    from learning import autonomous, selection

    for seed in (8, 9):
        _save_random(tmp_path / f"c{seed}.pt", seed)
    report = tmp_path / "run.json"
    args = ["--policy", str(tmp_path / "c8.pt"), "--position", "2", "--json", str(report)]
    assert autonomous.main(args) == 0
    assert json.loads(report.read_text())["policy_steps"] == 30
    out = tmp_path / "select"
    args = ["--policy", str(tmp_path / "c8.pt"), str(tmp_path / "c9.pt"), "--positions", "2"]
    args += ["--trials", "1", "--out", str(out), "--no-progress", "--workers", "1"]
    assert selection.main(args) == 0
    chosen = json.loads((out / "selection.json").read_text())
    assert [r["rank"] for r in chosen["ranking"]] == [1, 2]
    assert chosen["selected"] == chosen["ranking"][0]["path"]  # a tie: the first listed
    success = json.loads((out / "success.json").read_text())
    assert all(m["label"]["family"] == "chunked" for m in success["models"].values())


@pytest.mark.parametrize("rollout", ["p+4.5_t0", "p+4.5_t3"])
def test_the_committed_chunked_checkpoint_reproduces_its_committed_rollouts(rollout):
    """results/chunked's CNN+MLP seed-0 model (the final weights, optimiser stripped) at the
    position where it lifted 4 of 5 at evaluation seed 1: one lifted trial, one failed."""
    from learning.autonomous import run_policy

    committed = committed_rollout("chunked-mlp-w-s0", rollout)
    policy, state = load_policy(CHUNKED_CHECKPOINT)
    result = run_policy(policy, state, committed["position"], committed["seed"])
    assert result.lifted == committed["lifted"]
    assert result.placed == committed["placed"]


def test_the_wipe_preset_is_the_table_preset_with_the_force_tasks_recipe():
    from dataclasses import asdict

    table, wipe = chunked_preset("table"), chunked_preset("wipe")
    assert (wipe.model.ensemble_decay, wipe.train.keep_every) == (0.1, 2)
    differ = {k for k, v in asdict(wipe.model).items() if asdict(table.model)[k] != v}
    differ |= {k for k, v in asdict(wipe.train).items() if asdict(table.train)[k] != v}
    assert differ == {"ensemble_decay", "keep_every"}


def _flat(tensors) -> np.ndarray:
    return torch.cat([t.detach().reshape(-1) for t in tensors]).numpy()


def _chunked_ddp_worker(rank, world, port, data_dir, out, queue):
    import os

    os.environ.update(
        MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port), RANK=str(rank), WORLD_SIZE=str(world)
    )
    from dataclasses import replace

    import torch.distributed as dist

    from learning.train import Distributed

    torch.set_num_threads(1)
    dist.init_process_group("gloo", rank=rank, world_size=world)
    config = _smoke()
    config = Config(config.model, replace(config.train, batch_size=4))
    trainer = ChunkTrainer(
        config, build_training_set(data_dir), out, torch.device("cpu"), Distributed(rank, world)
    )
    loss = trainer.train_step(0, 1)
    params = list(trainer.policy.parameters())
    queue.put((rank, loss, trainer.steps_per_epoch(), _flat(p.grad for p in params),
               _flat(params)))  # fmt: skip
    dist.destroy_process_group()


def test_the_chunked_family_on_two_ranks_equals_one_process_with_twice_the_batch(
    small_dataset, data, tmp_path
):
    """torchrun's guarantee for the chunked family: 2 gloo ranks of batch 4 take the step of
    one process of batch 8: the same global batch and noise, the loss and the gradient of all
    of it (the masked mean over the whole batch), the same weights after the step."""
    import socket
    from dataclasses import replace

    import torch.multiprocessing as mp

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    procs = [ctx.Process(target=_chunked_ddp_worker,
                         args=(r, 2, port, small_dataset, tmp_path / f"r{r}", queue))
             for r in range(2)]  # fmt: skip
    for p in procs:
        p.start()
    results = sorted((queue.get(timeout=300) for _ in procs), key=lambda r: r[0])
    for p in procs:
        p.join(timeout=60)
    config = _smoke()
    torch.set_num_threads(1)
    config = Config(config.model, replace(config.train, batch_size=8))
    single = ChunkTrainer(config, data, tmp_path / "one", torch.device("cpu"))
    loss = single.train_step(0, 1)
    params = list(single.policy.parameters())
    grad, weights = _flat(p.grad for p in params), _flat(params)
    assert np.abs(grad).max() > 1e-3  # a real gradient
    for rank, rank_loss, steps, rank_grad, rank_weights in results:
        assert steps == single.steps_per_epoch()
        assert rank_loss == pytest.approx(loss, rel=1e-5), rank
        np.testing.assert_allclose(rank_grad, grad, rtol=1e-4, atol=1e-7)
        np.testing.assert_allclose(rank_weights, weights, atol=5e-6)  # Adam: ~1e-6 rounding


def test_under_torchrun_cuda_means_the_gpu_of_the_rank(monkeypatch):
    from learning.devices import pick_device

    monkeypatch.setenv("LOCAL_RANK", "1")
    assert pick_device("cuda") == torch.device("cuda:1")
    assert pick_device("cuda:0") == torch.device("cuda:0") and pick_device("cpu").type == "cpu"
    monkeypatch.delenv("LOCAL_RANK")
    assert pick_device("cuda") == torch.device("cuda")
