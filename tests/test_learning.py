"""The paper's networks, training, checkpoints, autonomous mode, evaluation and attribution."""

import csv
import json
import os
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest
import torch

from learning.checkpoint import CheckpointError, save_checkpoint
from learning.config import IMAGE_FEATURES, Config, ConfigError, preset
from learning.dataset import build_training_set
from learning.models import CNNMLPEncoder, Policy, SpatialSoftmaxEncoder, TrainingInputs
from learning.runner import policy_from_checkpoint
from learning.train import Trainer, masked_mse


def test_encoders_have_the_papers_shapes():
    images = torch.rand(2, 3, 64, 64)
    mlp = CNNMLPEncoder((8, 16, 16), 1024)
    assert mlp(images).shape == (2, 32)
    sizes = [64]
    x = images
    for layer in mlp.conv:
        x = layer(x)
        if isinstance(layer, torch.nn.Conv2d):
            assert layer.kernel_size == (4, 4) and layer.stride == (2, 2)
            sizes.append(x.shape[-1])
    assert sizes == [64, 32, 16, 8]  # each convolution halves the image
    assert [m.out_features for m in mlp.mlp if isinstance(m, torch.nn.Linear)] == [1024, 32]
    ss = SpatialSoftmaxEncoder((4, 4, 4, 16), temperature=0.1)
    convs = [m for m in ss.conv if isinstance(m, torch.nn.Conv2d)]
    assert len(convs) == 4 and all(c.kernel_size == (3, 3) and c.stride == (1, 1) for c in convs)
    assert ss.conv(images).shape[-2:] == (64, 64)  # no downsampling
    assert float(ss.log_temperature.detach().exp()) == pytest.approx(0.1)
    assert ss.log_temperature.requires_grad


def test_spatial_softmax_orders_x_then_y():
    ss = SpatialSoftmaxEncoder((4, 4, 4, 16))
    maps = torch.full((1, 16, 64, 64), -50.0)
    maps[0, 3, 10, 50] = 50.0  # keypoint 3: row 10 (y), column 50 (x)
    out = ss.spatial_softmax(maps)[0].detach()
    xs = torch.linspace(-1, 1, 64)
    assert out[3] == pytest.approx(float(xs[50]), abs=1e-4)  # x_3
    assert out[16 + 3] == pytest.approx(float(xs[10]), abs=1e-4)  # y_3


def test_paper_preset_sizes():
    cfg = preset("paper", "mlp").model
    assert (cfg.lstm_layers, cfg.lstm_hidden, cfg.mlp_hidden) == (6, 400, 1024)
    policy = Policy(cfg)
    assert policy.lstm.layers[0].input_size == 24 + 32
    assert all(layer.input_size == 400 + 32 for layer in policy.lstm.layers[1:])
    assert policy.lstm.output.in_features == 400 + 32 and policy.lstm.output.out_features == 24
    off = Policy(preset("paper", "mlp", each_layer_input=False).model)
    assert off.lstm.layers[0].input_size == 56 and off.lstm.layers[1].input_size == 400
    assert off.lstm.output.in_features == 400
    assert preset("paper").train.epochs == 5000 and preset("paper").train.batch_size == 16


@pytest.mark.parametrize("each", [True, False])
def test_each_layer_wiring_of_the_gradient(each):
    cfg = preset("smoke", "mlp", each_layer_input=each).model
    lstm = Policy(cfg).lstm
    joints = torch.randn(2, 5, 24)
    z = torch.randn(2, 5, 32)
    per_layer = [z.clone().requires_grad_(True) for _ in range(cfg.lstm_layers + 1)]
    out, _ = lstm(joints, per_layer)
    out.sum().backward()
    reached = [p.grad is not None and float(p.grad.abs().sum()) > 0 for p in per_layer]
    if each:
        assert all(reached)  # every LSTM layer and the output layer get z directly
    else:
        assert reached == [True] + [False] * cfg.lstm_layers  # only through layer 1


def test_partial_feature_mask():
    cfg = replace(preset("smoke").model, feature_mask=(False, True, True))
    policy = Policy(cfg)
    assert policy.lstm.layers[0].input_size == 24 and policy.lstm.layers[1].input_size == 48
    with pytest.raises(ConfigError, match="feature_mask needs 3 flags"):
        Policy(replace(cfg, feature_mask=(True, True)))


@pytest.mark.parametrize("encoder", ["mlp", "spatial-softmax"])
@pytest.mark.parametrize("each", [True, False])
def test_step_by_step_equals_full_sequence(encoder, each):
    torch.manual_seed(0)
    policy = Policy(preset("smoke", encoder, each).model).eval()
    policy.in_std.fill_(2.0)
    policy.out_mean.fill_(0.3)
    joints = torch.randn(3, 12, 24)
    images = torch.randint(0, 255, (3, 12, 64, 64, 3), dtype=torch.uint8)
    with torch.no_grad():
        full = policy(joints, images)
    state = policy.initial_state(3)
    steps = []
    for t in range(12):
        y, state = policy.step(joints[:, t], images[:, t], state)
        steps.append(y)
    np.testing.assert_allclose(torch.stack(steps, 1).numpy(), full.numpy(), atol=1e-5)


def test_loss_leaves_out_joint_2():
    pred, target = torch.zeros(1, 1, 24), torch.zeros(1, 1, 24)
    target[..., [2, 10, 18]] = 100.0
    assert float(masked_mse(pred, target)) == 0.0
    target[..., 0] = 21.0**0.5
    assert float(masked_mse(pred, target)) == pytest.approx(1.0)


@pytest.fixture(scope="module")
def data(small_dataset):
    return build_training_set(small_dataset)


@pytest.fixture(scope="module")
def smoke_run(data, tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    torch.manual_seed(0)
    trainer = Trainer(preset("smoke"), data, out, torch.device("cpu"))
    before = trainer.validation_loss()
    history = trainer.run(epochs=40, progress=False)
    return out, before, history


def test_smoke_training_lowers_the_validation_loss(smoke_run):
    out, before, history = smoke_run
    assert history[-1]["val_loss"] < 0.97 * before
    assert history[-1]["val_loss"] < history[0]["val_loss"]
    for name in ("best.pt", "last.pt", "log.csv", "loss.png"):
        assert (out / name).exists()
    rows = (out / "log.csv").read_text().splitlines()
    assert rows[0] == "epoch,train_loss,val_loss,seconds,grad_norm_median,grad_norm_max"
    assert len(rows) == 41
    medians, maxima = np.array([[float(v) for v in r.split(",")[4:]] for r in rows[1:]]).T
    assert np.all(medians > 0) and np.all(maxima >= medians)


def test_normalisation_comes_from_the_training_split(smoke_run, data):
    policy, state = policy_from_checkpoint(smoke_run[0] / "best.pt")
    train = data.subset("train")
    valid = np.concatenate([data.inputs[r, : min(data.lengths[r], data.seq_len)] for r in train])
    np.testing.assert_allclose(policy.in_mean.numpy(), valid.mean(0), rtol=1e-4, atol=1e-5)
    assert state["seq_len"] == data.seq_len


def test_resume_continues_exactly(data, tmp_path):
    straight = Trainer(preset("smoke"), data, tmp_path / "a", torch.device("cpu"))
    (tmp_path / "a").mkdir()
    straight.run(epochs=4, progress=False)
    (tmp_path / "b").mkdir()
    first = Trainer(preset("smoke"), data, tmp_path / "b", torch.device("cpu"))
    first.run(epochs=2, progress=False)
    # A log that does not match last.pt (a row repeated, as a snapshot of a running training
    # or a kill between the two writes can leave): the resumed log is last.pt's history.
    log = tmp_path / "b" / "log.csv"
    log.write_text(log.read_text() + log.read_text().splitlines()[-1] + "\n")
    resumed = Trainer(preset("smoke"), data, tmp_path / "b", torch.device("cpu"), resume=True)
    assert resumed.start_epoch == 2
    resumed.run(epochs=4, progress=False)
    a = [r["val_loss"] for r in straight.history]
    b = [r["val_loss"] for r in resumed.history]
    np.testing.assert_allclose(a, b, rtol=1e-6)
    rows = list(csv.DictReader(log.open()))
    assert [int(r["epoch"]) for r in rows] == [0, 1, 2, 3]
    np.testing.assert_allclose([float(r["val_loss"]) for r in rows], a, rtol=1e-6)
    for pa, pb in zip(straight.policy.parameters(), resumed.policy.parameters(), strict=True):
        torch.testing.assert_close(pa, pb)


def test_checkpoint_round_trip_and_mismatch(smoke_run, tmp_path):
    policy, state = policy_from_checkpoint(smoke_run[0] / "best.pt")
    path = tmp_path / "copy.pt"
    save_checkpoint(
        path,
        policy,
        None,
        Config.from_dict(state["config"]),
        state["epoch"],
        {k: state[k] for k in ("seq_len", "normalisation")},
    )
    again, _ = policy_from_checkpoint(path)
    for pa, pb in zip(policy.state_dict().values(), again.state_dict().values(), strict=True):
        torch.testing.assert_close(pa, pb)
    # Same weights, different architecture in the config: a clear error.
    state["config"]["model"]["lstm_hidden"] = 17
    torch.save(state, tmp_path / "bad.pt")
    with pytest.raises(CheckpointError, match="weights do not match the model"):
        policy_from_checkpoint(tmp_path / "bad.pt")
    (tmp_path / "junk.pt").write_text("not a checkpoint")
    with pytest.raises(CheckpointError, match="not a readable checkpoint"):
        policy_from_checkpoint(tmp_path / "junk.pt")


def _cli(*args):
    return subprocess.run([sys.executable, "-m", *args], capture_output=True, text=True)


def test_train_cli_errors(small_dataset, smoke_run, tmp_path):
    missing = _cli("learning.train", "--data", str(tmp_path / "absent"), "--out", str(tmp_path))
    assert missing.returncode == 2 and "no such dataset" in missing.stderr
    empty = tmp_path / "empty"
    (empty / "episodes").mkdir(parents=True)
    result = _cli("learning.train", "--data", str(empty), "--out", str(tmp_path / "r"))
    assert result.returncode == 2 and "no episode files" in result.stderr
    not_h5 = tmp_path / "bad" / "episodes"
    not_h5.mkdir(parents=True)
    (not_h5 / "episode_00000.h5").write_text("x")
    result = _cli("learning.train", "--data", str(not_h5.parent), "--out", str(tmp_path / "r2"))
    assert result.returncode == 2 and "not a readable HDF5 file" in result.stderr
    # An existing run is never overwritten; resuming it with another model is an error.
    run = smoke_run[0]
    again = _cli(
        "learning.train", "--data", str(small_dataset), "--preset", "smoke", "--out", str(run)
    )
    assert again.returncode == 2 and "--resume" in again.stderr
    other = _cli(
        "learning.train",
        "--data",
        str(small_dataset),
        "--preset",
        "smoke",
        "--encoder",
        "spatial-softmax",
        "--out",
        str(run),
        "--resume",
    )
    assert other.returncode == 2 and "encoder" in other.stderr
    assert "Traceback" not in other.stderr


def _ddp_worker(rank, world, port, data_dir, queue):
    os.environ.update(
        MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port), RANK=str(rank), WORLD_SIZE=str(world)
    )
    import torch.distributed as dist

    from learning.train import Distributed

    dist.init_process_group("gloo", rank=rank, world_size=world)
    data = build_training_set(data_dir)
    cfg = preset("smoke")
    trainer = Trainer(
        Config(cfg.model, replace(cfg.train, batch_size=4)),
        data,
        data_dir,
        torch.device("cpu"),
        Distributed(rank, world),
    )
    loss = trainer.train_step(0, 0)
    params = torch.cat([p.detach().reshape(-1) for p in trainer.policy.parameters()])
    queue.put((rank, loss, params.numpy()))
    dist.destroy_process_group()


def test_ddp_two_processes_equal_one_with_double_batch(small_dataset, data):
    import socket

    import torch.multiprocessing as mp

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    procs = [
        ctx.Process(target=_ddp_worker, args=(r, 2, port, small_dataset, queue)) for r in range(2)
    ]
    for p in procs:
        p.start()
    results = sorted(queue.get(timeout=300) for _ in procs)
    for p in procs:
        p.join(timeout=60)
    cfg = preset("smoke")
    single = Trainer(
        Config(cfg.model, replace(cfg.train, batch_size=8)),
        data,
        small_dataset,
        torch.device("cpu"),
    )
    loss = single.train_step(0, 0)
    assert results[0][1] == pytest.approx(loss, rel=1e-5)
    assert results[1][1] == pytest.approx(loss, rel=1e-5)
    params = torch.cat([p.detach().reshape(-1) for p in single.policy.parameters()]).numpy()
    np.testing.assert_allclose(results[0][2], params, atol=1e-6)
    np.testing.assert_allclose(results[1][2], params, atol=1e-6)


def test_autonomous_run_with_injected_nan_never_reaches_the_motors(smoke_run):
    from learning.autonomous import run_policy

    policy, state = policy_from_checkpoint(smoke_run[0] / "best.pt")
    state = dict(state, seq_len=60)  # 1.2 s is enough to exercise the loop

    def inject(step, prediction):
        if step % 3 == 1:
            prediction = prediction.copy()
            prediction[[0, 9, 20]] = np.nan
        return prediction

    result = run_policy(policy, state, 2.0, seed=3, prediction_hook=inject)
    rep = result.report
    assert rep["policy_steps"] == 60
    assert rep["guard_events"]["command non-finite (held)"] == 20
    assert rep["controller_events"]["events"] == []  # nothing non-finite reached the controller
    assert 0 < rep["max_torque_over_clip"] <= 1.0
    assert np.all(np.isfinite(result.features))


def test_run_eval_and_attribution_clis(smoke_run, tmp_path):
    best = smoke_run[0] / "best.pt"
    run = _cli(
        "learning.autonomous",
        "--policy",
        str(best),
        "--position",
        "4.5",
        "--json",
        str(tmp_path / "run.json"),
    )
    assert run.returncode == 0, run.stderr
    report = json.loads((tmp_path / "run.json").read_text())
    assert report["policy_steps"] > 300 and report["command"] == "held"
    bad = _cli("learning.autonomous", "--policy", str(tmp_path / "none.pt"), "--position", "1")
    assert bad.returncode == 2 and "no such checkpoint" in bad.stderr
    out = tmp_path / "eval"
    other = tmp_path / "other.pt"  # a second row of the table
    other.write_bytes(best.read_bytes())
    ev = _cli(
        "learning.evaluate",
        "--policy",
        str(best),
        "--policy",
        str(other),
        "--positions",
        "0",
        "4.5",
        "--trials",
        "1",
        "--workers",
        "2",
        "--out",
        str(out),
        "--no-progress",
    )
    assert ev.returncode == 0, ev.stderr
    table = (out / "success.md").read_text()
    assert "| CNN + MLP | w/ |" in table and table.count("| CNN + MLP |") == 2
    success = json.loads((out / "success.json").read_text())
    assert success["positions"] == [0.0, 4.5] and len(success["models"]) == 2
    assert (out / "success.png").exists() and (out / "success.csv").exists()
    att = _cli(
        "learning.attribution",
        "--policy",
        str(best),
        "--rollouts",
        str(out / "rollouts" / "model0"),
        "--out",
        str(tmp_path / "att"),
        "--no-progress",
    )
    assert att.returncode == 0, att.stderr
    matrix = np.load(tmp_path / "att" / "attribution.npy")
    layers = preset("smoke").model.lstm_layers
    assert matrix.shape == (24, 24 + 32 + 2 * layers)
    np.testing.assert_allclose(matrix.max(axis=1)[matrix.max(axis=1) > 0], 1.0)


def test_autonomous_command_over_a_link_with_an_outage(smoke_run):
    from bilateral.acceptance import AUTONOMOUS
    from bilateral.faults import Faults, FaultyLink
    from bilateral.link import LocalLink
    from learning.autonomous import run_policy

    policy, state = policy_from_checkpoint(smoke_run[0] / "best.pt")
    with pytest.raises(ValueError, match="autonomous"):
        run_policy(policy, state, 2.0, link=LocalLink())  # a teleoperation link
    link = FaultyLink(LocalLink(allowed=AUTONOMOUS), Faults(outages=((0.4, 0.2),)))
    result = run_policy(policy, dict(state, seq_len=60), 2.0, link=link, watchdog=(10, 20))
    events = result.report["link"]["events"]
    assert [e["event"] for e in events] == ["link timeout", "rearmed"]
    assert events[0]["tick"] - events[0]["last_frame_tick"] == 10  # 20 ms after the last frame
    assert result.report["max_torque_over_clip"] <= 1.0


def test_config_file_overrides_the_preset(tmp_path):
    path = tmp_path / "mask.toml"
    path.write_text("[model]\nfeature_mask = [false, true, true]\n[train]\nlr = 0.0005\n")
    cfg = preset("smoke").overridden(path)
    assert cfg.model.mask() == (False, True, True) and cfg.train.lr == 0.0005
    assert cfg.model.lstm_hidden == preset("smoke").model.lstm_hidden  # the rest is the preset
    path.write_text("[model]\nfeature_mask = [true, true]\n")
    with pytest.raises(ConfigError, match="feature_mask needs 3 flags"):
        preset("smoke").overridden(path)
    path.write_text("[model]\nlayers = 3\n")
    with pytest.raises(ConfigError, match="unknown field"):
        preset("smoke").overridden(path)


@pytest.mark.parametrize("encoder", ["mlp", "spatial-softmax"])
def test_outputs_are_denormalised_in_forward_and_step(encoder):
    """The network's output layer works in normalised units; forward and step must both map it
    back with out_std and out_mean (the command reaches the follower in rad, rad/s and Nm)."""
    policy = Policy(preset("smoke", encoder).model).eval()
    policy.out_mean.copy_(torch.linspace(-1.0, 1.0, 24))
    policy.out_std.copy_(torch.linspace(0.5, 3.0, 24))
    with torch.no_grad():
        policy.lstm.output.weight.zero_()
        policy.lstm.output.bias.fill_(1.0)  # normalised output = 1 -> mean + std
    expected = (policy.out_mean + policy.out_std).numpy()
    joints = torch.randn(2, 4, 24)
    images = torch.randint(0, 255, (2, 4, 64, 64, 3), dtype=torch.uint8)
    with torch.no_grad():
        full = policy(joints, images)
    np.testing.assert_allclose(full.numpy(), np.broadcast_to(expected, full.shape), rtol=1e-6)
    y, _ = policy.step(joints[:, 0], images[:, 0], policy.initial_state(2))
    np.testing.assert_allclose(y.numpy(), np.broadcast_to(expected, y.shape), rtol=1e-6)


@pytest.mark.parametrize("encoder", ["mlp", "spatial-softmax"])
def test_step_equals_forward_at_the_papers_size(encoder):
    torch.manual_seed(1)
    policy = Policy(preset("paper", encoder).model).eval()
    policy.in_std.copy_(torch.linspace(0.01, 2.0, 24))
    policy.out_std.copy_(torch.linspace(0.1, 3.0, 24))
    policy.out_mean.fill_(0.2)
    joints = torch.randn(2, 6, 24)
    images = torch.randint(0, 255, (2, 6, 64, 64, 3), dtype=torch.uint8)
    with torch.no_grad():
        full = policy(joints, images)
    state, steps = policy.initial_state(2), []
    for t in range(6):
        y, state = policy.step(joints[:, t], images[:, t], state)
        steps.append(y)
    np.testing.assert_allclose(torch.stack(steps, 1).numpy(), full.numpy(), atol=2e-5, rtol=1e-4)


def test_spatial_softmax_temperature_folded_into_the_last_convolution():
    """softmax(conv(x) / T) computed by dividing the weights: the same values and gradients as
    dividing the full-resolution maps."""
    torch.manual_seed(2)
    ss = SpatialSoftmaxEncoder((4, 4, 4, 16), temperature=0.3)
    images = torch.rand(3, 3, 64, 64)
    out = ss(images)
    out.pow(2).sum().backward()
    grads = [p.grad.clone() for p in ss.parameters()]
    ss.zero_grad()
    maps = ss.conv(images) / ss.log_temperature.exp()
    reference = ss.spatial_softmax(maps)
    reference.pow(2).sum().backward()
    np.testing.assert_allclose(out.detach().numpy(), reference.detach().numpy(), atol=1e-6)
    for g, p in zip(grads, ss.parameters(), strict=True):
        np.testing.assert_allclose(g.numpy(), p.grad.numpy(), atol=1e-5, rtol=1e-4)
    assert float(ss.log_temperature.grad.abs()) > 0


@pytest.mark.parametrize("space", ["raw", "normalised"])
def test_input_noise_scale(data, tmp_path, space):
    """The paper adds noise of variance 0.01 *before* normalisation, so in the network's units
    feature j sees a std of 0.1 / in_std_j; ``normalised`` gives 0.1 for every feature."""
    base = preset("smoke")
    config = Config(base.model, replace(base.train, input_noise_space=space, batch_size=2))
    trainer = Trainer(config, data, tmp_path, torch.device("cpu"))
    seen = []
    trainer.policy.lstm.register_forward_pre_hook(lambda m, args: seen.append(args[0].detach()))
    order = trainer.epoch_order(0)
    trainer.train_step(0, 0, order)
    rows = torch.as_tensor(order[:2])
    clean = (trainer.inputs[rows] - trainer.policy.in_mean) / trainer.policy.in_std
    noise_std = (seen[0] - clean).reshape(-1, 24).std(0).numpy()
    in_std = trainer.policy.in_std.numpy()
    expected = 0.1 / in_std if space == "raw" else np.full(24, 0.1)
    np.testing.assert_allclose(noise_std, expected, rtol=0.1)
    assert in_std.min() < 0.05  # the data has features where the two spaces differ a lot


def test_attribution_uses_the_rate_of_each_input():
    """A_ij = |dy_i/dx_j * dx_j/dt|: an input that does not change contributes nothing, however
    large dy/dx is; one that changes contributes |dy/dx| times its rate."""
    from learning.attribution import rollout_attribution

    torch.manual_seed(3)
    policy = Policy(preset("smoke").model).eval()
    policy.fuse()
    t = np.arange(20, dtype=np.float32)
    features = np.zeros((20, 24), np.float32)
    features[:, 0] = 0.05 * t  # theta_0 ramps: rate 0.05 / 0.02 s = 2.5 per second
    features[:, 9] = 0.3  # omega_1 constant
    frames = np.zeros((20, 64, 64, 3), np.uint8)  # one still image: dz/dt = 0
    blocks, steps = rollout_attribution(policy, features, frames)
    joints, image = blocks[0], blocks[1]
    assert steps == 19
    assert np.all(image == 0.0)  # the still image never moves the output
    assert np.all(joints[:, 9] == 0.0) and np.all(joints[:, 1:8] == 0.0)
    assert np.all(joints[:, 0] > 0.0)
    # Independent check of column theta_0: central differences of one policy step about the
    # recorded state, times the (constant) rate of the normalised input.
    rate = 0.05 / float(policy.in_std[0]) / 0.02
    z = policy.encode(torch.as_tensor(frames[:1]))
    state, expected, eps = policy.initial_state(1), np.zeros(24), 1e-3
    for k in range(20):
        x = torch.as_tensor(features[k])[None]
        if k >= 1:
            dx = torch.zeros(1, 24)
            dx[0, 0] = eps * float(policy.in_std[0])  # eps in normalised units
            hi, _ = policy.step(x + dx, None, state, features=z)
            lo, _ = policy.step(x - dx, None, state, features=z)
            dy = (hi - lo) / (2 * eps) / policy.out_std  # the matrix is in normalised units
            expected += np.abs(dy[0].numpy()) * rate
        _, state = policy.step(x, None, state, features=z)
    np.testing.assert_allclose(joints[:, 0], expected, rtol=2e-2, atol=1e-6)


def test_autonomous_policy_sees_the_builders_low_pass_filter(smoke_run, data):
    """At run time the policy must see the follower's features through the same causal
    low-pass filter, with the checkpoint's settings, as the training-set builder applied: a
    fresh filter over the unfiltered 500 Hz features, sampled every 10th tick, gives exactly
    what the policy was fed; and it is not the unfiltered signal."""
    from controllers.filters import SignalLowPass
    from learning.autonomous import run_policy

    policy, state = policy_from_checkpoint(smoke_run[0] / "best.pt")
    state = dict(state, seq_len=50)
    result = run_policy(policy, state, 1.0, seed=5)
    cfg = data.config
    assert state["builder"]["lowpass_hz"] == cfg.lowpass_hz
    lp = SignalLowPass(24, cfg.lowpass_hz, cfg.lowpass_order)
    lp.reset(result.raw_features[0])
    filtered = lp.filter(result.raw_features.astype(float))
    np.testing.assert_allclose(result.features, filtered[::10], atol=1e-5)
    omega_raw = result.raw_features[::10, 8:16]
    assert np.abs(result.features[:, 8:16] - omega_raw).max() > 1e-3  # really filtered


def test_clip_windows_are_contiguous_slices_of_the_source(data, tmp_path):
    from learning.train import clip_windows

    base = preset("smoke")
    config = Config(base.model, replace(base.train, clip_min_steps=30, batch_size=4))
    trainer = Trainer(config, data, tmp_path, torch.device("cpu"))
    rows = trainer.epoch_order(0)[:4]
    (starts, length), shifts = trainer.augmentation(0, 0, rows)
    assert shifts is None and 30 <= length <= data.seq_len
    assert np.all(starts >= 0) and np.all(starts + length <= data.seq_len)
    x, idx, y = trainer._batch(rows, None)
    cx, cidx, cy = clip_windows(x, idx, y, starts, length)
    for b, s in enumerate(starts):
        assert torch.equal(cx[b], x[b, s : s + length])
        assert torch.equal(cy[b], y[b, s : s + length])
        assert torch.equal(cidx[b], idx[b, s : s + length])
    (starts2, length2), _ = trainer.augmentation(0, 0, rows)
    assert length2 == length and np.array_equal(starts2, starts)  # seeded: resume repeats it
    trainer.train_step(0, 0)  # a clipped step runs end to end


def test_image_shift_moves_the_image_and_replicates_the_edge():
    from learning.models import shift_images

    images = torch.zeros(1, 64, 64, 3, dtype=torch.uint8)
    images[0, 20, 30] = 200
    images[0, :, 0] = 50  # left edge column
    moved = shift_images(images, 3, -2)
    assert moved[0, 23, 28, 0] == 200 and moved[0, 20, 30, 0] == 0
    moved = shift_images(images, 0, 4)
    assert torch.all(moved[0, :, :5] == 50)  # uncovered columns copy the edge
    assert torch.equal(shift_images(images, 0, 0), images)


def test_shifted_training_encodes_the_shifted_frames(data, tmp_path):
    torch.manual_seed(4)
    policy = Policy(preset("smoke", "spatial-softmax").model).eval()
    frames = torch.as_tensor(data.frames[:40])
    index = torch.arange(40).reshape(2, 20)
    shift = torch.tensor([[2, -3], [0, 1]])
    joints = torch.randn(2, 20, 24)
    from learning.models import shift_images

    explicit = torch.stack([shift_images(frames[index[b]], *shift[b].tolist()) for b in range(2)])
    with torch.no_grad():
        shifted = TrainingInputs(image_shift=shift)
        a = policy(joints, frames=frames, image_index=index, training=shifted).next_step
        b = policy(joints, images=explicit)
        c = policy(joints, frames=frames, image_index=index)
    np.testing.assert_allclose(a.numpy(), b.numpy(), atol=1e-6)
    assert not np.allclose(a.numpy(), c.numpy(), atol=1e-4)  # the shift changed the input


def test_augmentation_off_is_todays_training(data, tmp_path):
    """With the augmentations at 0 (clipping, shift, pixel and feature noise), a step is
    bit-identical to the default configuration's; with each one on it is not."""
    base = preset("smoke")

    def weights_after_step(train_cfg, out):
        torch.manual_seed(0)
        trainer = Trainer(Config(base.model, train_cfg), data, out, torch.device("cpu"))
        trainer.train_step(0, 0)
        return [p.detach().clone() for p in trainer.policy.parameters()]

    # As bilateral-train does on a CPU: the gradient of the frame index (repeated frames) is
    # otherwise summed in a thread-dependent order.
    torch.use_deterministic_algorithms(True, warn_only=True)
    try:
        default = weights_after_step(base.train, tmp_path / "a")
        off = replace(
            base.train,
            clip_min_steps=0,
            image_shift_px=0,
            image_noise_var=0.0,
            image_feature_noise_var=0.0,
        )
        off = weights_after_step(off, tmp_path / "b")
        changed = [
            weights_after_step(replace(base.train, **{name: value}), tmp_path / name)
            for name, value in (
                ("image_shift_px", 4),
                ("image_noise_var", 0.01),
                ("image_feature_noise_var", 0.01),
            )
        ]
    finally:
        torch.use_deterministic_algorithms(False)
    assert all(torch.equal(p, q) for p, q in zip(default, off, strict=True))
    for weights in changed:
        assert not all(torch.equal(p, q) for p, q in zip(default, weights, strict=True))


def _encode_with_grads(policy, frames, weights, chunk, compiled):
    policy.set_training_encoder(chunk, compiled)
    policy.zero_grad()
    z = policy.encode(frames)
    (z * weights).sum().backward()
    grads = torch.cat([p.grad.flatten() for p in policy.encoder.parameters()])
    return z.detach(), grads


def _have_cpp_compiler() -> bool:
    from torch._inductor.cpp_builder import get_cpp_compiler

    try:
        get_cpp_compiler()
        return True
    except Exception:
        return False


@pytest.mark.parametrize(
    "encoder, compiled", [("mlp", False), ("spatial-softmax", False), ("spatial-softmax", True)]
)
def test_chunked_encoder_has_the_whole_batchs_features_and_gradients(encoder, compiled):
    """encoder_chunk_frames / encoder_compile are speed settings: same features, same gradients
    (45 frames = 3 chunks of 12 and a padded fourth), the same state dict."""
    if compiled and not _have_cpp_compiler():
        pytest.skip("no C++ compiler for torch.compile here (encoder_compile needs one)")
    torch.manual_seed(3)
    policy = Policy(preset("smoke", encoder).model)
    keys = set(policy.state_dict())
    frames = torch.randint(0, 256, (45, 64, 64, 3), dtype=torch.uint8)
    weights = torch.randn(45, IMAGE_FEATURES)
    z_whole, g_whole = _encode_with_grads(policy, frames, weights, 0, False)
    z_chunk, g_chunk = _encode_with_grads(policy, frames, weights, 12, compiled)
    torch.testing.assert_close(z_chunk, z_whole, atol=2e-6, rtol=1e-5)
    assert float(g_whole.norm()) > 0
    assert float((g_chunk - g_whole).norm()) < 1e-4 * float(g_whole.norm())
    with torch.no_grad():  # the no-gradient path (validation) chunks without recomputation
        torch.testing.assert_close(policy.encode(frames), z_whole, atol=2e-6, rtol=1e-5)
    assert set(policy.state_dict()) == keys
    with pytest.raises(ValueError, match="chunk_frames"):
        policy.set_training_encoder(-1)


def test_chunked_encoder_keeps_no_full_resolution_maps():
    """With chunks, the backward pass recomputes each chunk's maps: nothing of the batch's
    (N, C, 64, 64) activations is kept between the forward and the backward pass."""
    torch.manual_seed(4)
    policy = Policy(preset("smoke", "spatial-softmax").model)
    frames = torch.randint(0, 256, (40, 64, 64, 3), dtype=torch.uint8)

    def saved_bytes(chunk: int) -> int:
        policy.set_training_encoder(chunk)
        total = 0

        def pack(t):
            nonlocal total
            total += t.numel() * t.element_size()
            return t

        with torch.autograd.graph.saved_tensors_hooks(pack, lambda t: t):
            policy.encode(frames).sum().backward()
        return total

    one_layer = 40 * 4 * 64 * 64 * 4  # float32 maps of the first 4-channel convolution
    assert saved_bytes(0) > 3 * one_layer
    assert saved_bytes(8) < one_layer / 4


def test_speed_settings_do_not_block_a_resume(data, tmp_path):
    """A run trained with the whole batch resumes with chunks (and the other way); a setting
    that changes the training still refuses to resume."""
    cfg = preset("smoke", "spatial-softmax")
    Trainer(cfg, data, tmp_path, torch.device("cpu")).run(epochs=1, progress=False)
    chunked = Config(cfg.model, replace(cfg.train, encoder_chunk_frames=8))
    resumed = Trainer(chunked, data, tmp_path, torch.device("cpu"), resume=True)
    assert resumed.start_epoch == 1
    resumed.run(epochs=2, progress=False)
    assert len(resumed.history) == 2
    other = Config(cfg.model, replace(cfg.train, encoder_chunk_frames=8, lr=5e-4))
    with pytest.raises(CheckpointError, match="lr"):
        Trainer(other, data, tmp_path, torch.device("cpu"), resume=True)


def test_encoder_compile_without_a_compiler_is_a_clear_error(data, tmp_path):
    from torch._inductor import config as inductor_config

    # Inductor's own patch, not pytest's monkeypatch: monkeypatch's undo deletes the setting
    # on torch's config proxy, and every later compile in the session then finds no compiler.
    cfg = preset("smoke", "spatial-softmax")
    cfg = Config(cfg.model, replace(cfg.train, encoder_compile=True))
    with inductor_config.patch({"cpp.cxx": (None, "no-such-c++-compiler")}):
        with pytest.raises(ConfigError, match="C\\+\\+ compiler"):
            Trainer(cfg, data, tmp_path, torch.device("cpu"))
    assert inductor_config.cpp.cxx != (None, "no-such-c++-compiler")


def _first_frame_policy(encoder: str = "mlp") -> Policy:
    torch.manual_seed(3)
    model = replace(preset("smoke", encoder).model, image_frames="first")
    policy = Policy(model).eval()
    policy.in_std.copy_(torch.linspace(0.5, 2.0, 24))
    policy.out_std.copy_(torch.linspace(0.1, 3.0, 24))
    return policy


@pytest.mark.parametrize("encoder", ["mlp", "spatial-softmax"])
def test_first_frame_policy_sees_the_first_image_at_every_step(encoder):
    """image_frames = "first": the later frames change nothing, the first one does, and the
    result is the live policy's on the first frame repeated, through every input path."""
    policy = _first_frame_policy(encoder)
    live = Policy(replace(policy.cfg, image_frames="live")).eval()
    live.load_state_dict(policy.state_dict())
    joints = torch.randn(2, 7, 24)
    images = torch.randint(0, 255, (2, 7, 64, 64, 3), dtype=torch.uint8)
    others = images.clone()
    others[:, 1:] = torch.randint(0, 255, (2, 6, 64, 64, 3), dtype=torch.uint8)
    with torch.no_grad():
        y = policy(joints, images)
        np.testing.assert_array_equal(policy(joints, others).numpy(), y.numpy())
        repeated = images[:, :1].expand_as(images).contiguous()
        np.testing.assert_allclose(live(joints, repeated).numpy(), y.numpy(), atol=1e-6)
        assert np.abs(live(joints, images).numpy() - y.numpy()).max() > 1e-4
        frames = images.reshape(-1, 64, 64, 3)
        index = torch.arange(14).reshape(2, 7)
        by_index = policy(joints, frames=frames, image_index=index)
        np.testing.assert_allclose(by_index.numpy(), y.numpy(), atol=1e-6)
        z = policy.encode(images)
        np.testing.assert_allclose(policy(joints, features=z).numpy(), y.numpy(), atol=1e-6)
        changed = images.clone()
        changed[:, 0] = 255 - changed[:, 0]
        assert np.abs(policy(joints, changed).numpy() - y.numpy()).max() > 1e-4


def test_first_frame_runner_and_attribution_hold_the_first_image():
    """At run time the runner encodes the episode's first frame and keeps it until reset, so
    its steps equal forward; the attribution then sees a constant image (dz/dt = 0: no image
    column), while the joint columns are non-zero."""
    from learning.attribution import rollout_attribution
    from learning.runner import PolicyRunner

    policy = _first_frame_policy()
    joints = torch.randn(1, 6, 24)
    images = torch.randint(0, 255, (1, 6, 64, 64, 3), dtype=torch.uint8)
    with torch.no_grad():
        full = policy(joints, images)[0].numpy()
    runner = PolicyRunner(policy, {"seq_len": 6})
    for episode in range(2):  # reset must forget the previous episode's image
        runner.reset()
        if episode == 1:
            runner.features = joints[0, 0].numpy()
            runner.act(255 - images[0, 0].numpy())
            runner.reset()
        steps = []
        for t in range(6):
            runner.features = joints[0, t].numpy()
            steps.append(runner.act(images[0, t].numpy()))
        np.testing.assert_allclose(np.array(steps), full, atol=1e-5)
    total, n = rollout_attribution(policy, joints[0].numpy(), images[0].numpy())
    assert n == 5
    joint_cols, image_cols = total[0], total[1]  # blocks: joints, image, then h and c
    assert image_cols.shape == (24, IMAGE_FEATURES)
    assert np.abs(image_cols).max() == 0.0 and np.abs(joint_cols).max() > 0.0


def test_the_run_time_image_lowpass_smooths_a_jump_of_the_image_features():
    """image_lowpass_hz > 0: on a still image the features equal the encoder's (primed at the
    first frame); when the image changes they move part of the way, as a 1st-order low-pass
    at 50 Hz does; off (the default), the runner's steps equal the unfiltered forward pass."""
    from scipy import signal

    from learning.runner import PolicyRunner

    policy = Policy(preset("smoke", encoder="spatial-softmax").model).eval()
    a = torch.full((64, 64, 3), 60, dtype=torch.uint8)
    b = a.clone()
    b[10:30, 34:60] = 255
    with torch.no_grad():
        za, zb = (policy.encode(x[None])[0].numpy() for x in (a, b))
    assert np.abs(zb - za).max() > 1e-3
    runner = PolicyRunner(policy, {"seq_len": 6}, image_lowpass_hz=5.0)
    runner.reset()
    for _ in range(3):
        runner.act(a.numpy())
        np.testing.assert_allclose(runner.image_features, za, atol=1e-6)
    runner.act(b.numpy())
    num, den = signal.butter(1, 5.0, fs=50.0)
    expected = za + (zb - za) * num[0]  # first step of a 1st-order filter's step response
    np.testing.assert_allclose(runner.image_features, expected, atol=1e-5)
    assert 0.0 < num[0] < 0.5
    off = PolicyRunner(policy, {"seq_len": 6})
    off.reset()
    joints = torch.zeros(1, 2, 24)
    with torch.no_grad():
        full = policy(joints, torch.stack([a, b])[None])[0].numpy()
    steps = [off.act(x.numpy()) for x in (a, b)]
    np.testing.assert_allclose(np.array(steps), full, atol=1e-5)
    assert off.image_features is None
    with pytest.raises(ValueError, match="image_lowpass_hz"):
        PolicyRunner(policy, {"seq_len": 6}, image_lowpass_hz=30.0)


def test_image_frames_is_checked_and_old_checkpoints_resume(data, tmp_path):
    """A bad value is a ConfigError naming the field; a checkpoint written before the field
    existed resumes as "live" (its default), and one trained "live" does not resume "first"."""
    with pytest.raises(ConfigError, match="image_frames"):
        replace(preset("smoke").model, image_frames="last").validate()
    cfg = preset("smoke")
    Trainer(cfg, data, tmp_path, torch.device("cpu")).run(epochs=1, progress=False)
    state = torch.load(tmp_path / "last.pt", weights_only=False)
    del state["config"]["model"]["image_frames"]
    torch.save(state, tmp_path / "last.pt")
    assert Trainer(cfg, data, tmp_path, torch.device("cpu"), resume=True).start_epoch == 1
    first = Config(replace(cfg.model, image_frames="first"), cfg.train)
    with pytest.raises(CheckpointError, match="image_frames"):
        Trainer(first, data, tmp_path, torch.device("cpu"), resume=True)


@pytest.mark.research
def test_image_reliance_conditions(smoke_run, tmp_path):
    """tools/research/image_reliance.py on real demonstrations (validation at 0 and 4): the copy
    baseline is the follower's angle against the leader's next one; a live policy's loss moves
    when its images are held, a first-frame policy's does not (it already sees the first frame
    only); without validation pairs the CLI fails with exit 2 and keeps an existing file."""
    from bilateral.collect import collect
    from tools.research import image_reliance

    data_dir = tmp_path / "val"
    collect(data_dir, [0.0, 4.0], 1, 1, seed=21, progress=False)
    live = image_reliance.reliance(smoke_run[0] / "best.pt", data_dir)
    onset = live["windows"][0]
    assert live["sequences"] == 2 * len(image_reliance.OFFSETS)
    assert onset["loss_first"] != onset["loss_true"]
    ts = build_training_set(data_dir, seq_len=torch.load(smoke_run[0] / "best.pt")["seq_len"])
    rows = [r for r in range(len(ts.offset)) if ts.offset[r] in image_reliance.OFFSETS]
    expected = np.mean([(ts.inputs[r, :50, 0] - ts.targets[r, :50, 0]) ** 2 for r in rows])
    assert onset["theta0_copy"] == pytest.approx(expected, rel=1e-5)

    policy, state = policy_from_checkpoint(smoke_run[0] / "best.pt")
    held = Config.from_dict(state["config"])
    held = Config(replace(held.model, image_frames="first"), held.train)
    path = tmp_path / "first.pt"
    save_checkpoint(
        path, policy, None, held, 0, {k: state[k] for k in ("seq_len", "normalisation")}
    )
    first = image_reliance.reliance(path, data_dir)["windows"]
    for w in first:
        assert w["loss_first"] == pytest.approx(w["loss_true"], rel=1e-6)
        assert w["loss_first-other"] != pytest.approx(w["loss_first"], rel=1e-6)

    out = tmp_path / "kept.json"
    out.write_text("{}")
    assert image_reliance.main(["--data", str(data_dir), "--policy", str(path)]) == 0
    no_pairs = tmp_path / "one"
    collect(no_pairs, [2.0], 1, 1, seed=22, progress=False)
    args = ["--data", str(no_pairs), "--policy", str(path), "--json", str(tmp_path / "new.json")]
    assert image_reliance.main(args) == 2
    assert (
        image_reliance.main(["--data", str(data_dir), "--policy", str(path), "--json", str(out)])
        == 2
    )
    assert out.read_text() == "{}"


@pytest.mark.research
def test_object_ratio_reads_the_objects_place(smoke_run, tmp_path):
    """The object ratio (theta_0's error with another position's first frame held over that
    with the own first frame held, 1-3 s) is 1 exactly for a policy whose image features are
    constant (encoder weights zeroed) and moves off 1 for a trained one; ``--run`` scores every
    kept epoch_NNNN.pt of a run and ``--plot`` draws them; bad input exits 2, nothing
    overwritten."""
    from bilateral.collect import collect
    from tools.research import image_reliance

    data_dir = tmp_path / "val"
    collect(data_dir, [0.0, 4.0], 1, 1, seed=21, progress=False)
    live = image_reliance.reliance(smoke_run[0] / "best.pt", data_dir)
    (approach,) = [w for w in live["windows"] if (w["from_s"], w["to_s"]) == (1.0, 3.0)]
    assert live["object_ratio"] == pytest.approx(
        approach["theta0_first-other"] / approach["theta0_first"], rel=1e-12
    )
    assert abs(live["object_ratio"] - 1.0) > 1e-3

    policy, state = policy_from_checkpoint(smoke_run[0] / "best.pt")
    with torch.no_grad():
        for parameter in policy.encoder.parameters():
            parameter.zero_()
    run = tmp_path / "run"
    run.mkdir()
    extra = {k: state[k] for k in ("seq_len", "normalisation")}
    cfg = Config.from_dict(state["config"])
    save_checkpoint(run / "epoch_0020.pt", policy, None, cfg, 19, extra)
    (run / "epoch_0010.pt").write_bytes((smoke_run[0] / "best.pt").read_bytes())
    blind = image_reliance.reliance(run / "epoch_0020.pt", data_dir)
    assert blind["object_ratio"] == pytest.approx(1.0, abs=1e-9)
    assert image_reliance.ratio_table([blind]).splitlines()[-1] == "| run/epoch_0020 | 1.000 | no |"

    out, png = tmp_path / "ratios.json", tmp_path / "ratios.png"
    args = ["--data", str(data_dir), "--run", str(run), "--json", str(out), "--plot", str(png)]
    assert image_reliance.main(args) == 0
    scored = json.loads(out.read_text())
    assert [os.path.basename(r["policy"]) for r in scored] == ["epoch_0010.pt", "epoch_0020.pt"]
    assert scored[0]["object_ratio"] == pytest.approx(live["object_ratio"], rel=1e-9)
    assert png.stat().st_size > 0
    png.write_bytes(b"kept")
    again = ["--data", str(data_dir), "--run", str(run), "--plot", str(png)]
    assert image_reliance.main(again) == 2
    assert png.read_bytes() == b"kept"
    assert image_reliance.main(["--data", str(data_dir), "--run", str(tmp_path / "val")]) == 2
    plot_alone = ["--data", str(data_dir), "--policy", str(run / "epoch_0010.pt")]
    assert image_reliance.main([*plot_alone, "--plot", str(tmp_path / "p.png")]) == 2
    assert image_reliance.main(["--data", str(data_dir)]) == 2


def test_future_targets_are_the_leader_that_many_samples_later(data):
    """At [:, t, j] the builder's leader features at sample t + steps[j], taken straight from
    the filtered, decimated episode (not from the padded targets), and the last value past the
    end; a window cut after them keeps each step's own future."""
    from bilateral.storage import read_episode
    from learning.dataset import filter_episode
    from learning.train import clip_windows, future_targets

    row = int(data.subset("train")[3])
    ep = read_episode(data.files[data.episode[row]])
    leader, _ = filter_episode(ep, data.config)
    decimated = leader[data.offset[row] :: data.config.decimation]
    y = torch.as_tensor(data.targets[row : row + 1])
    future = future_targets(y, (5, 40))
    n = min(len(decimated), data.seq_len)
    for j, h in enumerate((5, 40)):
        for t in (0, 17, n - h - 1):
            np.testing.assert_allclose(future[0, t, j].numpy(), decimated[t + h], atol=1e-5)
    torch.testing.assert_close(future[0, -1, 1], y[0, -1])  # past the end: the last value
    x = torch.as_tensor(data.inputs[row : row + 1])
    idx = torch.as_tensor(data.image_index[row : row + 1])
    *_, cut = clip_windows(x, idx, y, np.array([30]), 20, future)
    torch.testing.assert_close(cut[0, 0, 1], future[0, 30, 1])  # 40 steps past 30, not past 0


def test_keep_every_keeps_the_weights_of_those_epochs(data, tmp_path):
    """keep_every = 2 over 4 epochs: epoch_0002.pt and epoch_0004.pt, loadable policies; the
    last one has last.pt's weights, the earlier one other weights."""
    base = preset("smoke")
    cfg = Config(base.model, replace(base.train, keep_every=2))
    Trainer(cfg, data, tmp_path, torch.device("cpu")).run(epochs=4, progress=False)
    assert sorted(p.name for p in tmp_path.glob("epoch_*.pt")) == [
        "epoch_0002.pt",
        "epoch_0004.pt",
    ]
    last, _ = policy_from_checkpoint(tmp_path / "last.pt")
    fourth, _ = policy_from_checkpoint(tmp_path / "epoch_0004.pt")
    second, _ = policy_from_checkpoint(tmp_path / "epoch_0002.pt")
    weights = [dict(m.named_parameters()) for m in (last, fourth, second)]
    assert all(torch.equal(weights[0][k], weights[1][k]) for k in weights[0])
    assert any(not torch.equal(weights[0][k], weights[2][k]) for k in weights[0])
    # A wall budget that ends the run keeps its final epoch too (epoch 1 of 10, keep_every 4).
    budget = tmp_path / "budget"
    budget.mkdir()
    cfg = Config(base.model, replace(base.train, keep_every=4, max_minutes=0.0))
    Trainer(cfg, data, budget, torch.device("cpu")).run(epochs=10, progress=False)
    assert [p.name for p in budget.glob("epoch_*.pt")] == ["epoch_0001.pt"]
    with pytest.raises(ConfigError, match="keep_every"):
        replace(base.train, keep_every=-1).validate()


def test_gradient_clipping_bounds_the_step_s_gradient(data, tmp_path):
    """grad_clip_norm: the gradient the optimiser steps on has at most that global norm; 0 (the
    default) leaves it as backward made it; a negative value is a ConfigError."""
    base = preset("smoke")

    def gradient_norm(clip, out):
        torch.manual_seed(0)
        trainer = Trainer(
            Config(base.model, replace(base.train, grad_clip_norm=clip)), data, out, "cpu"
        )
        trainer.train_step(0, 0)
        grads = [p.grad for p in trainer.policy.parameters() if p.grad is not None]
        stepped = torch.linalg.vector_norm(torch.stack([g.norm() for g in grads])).item()
        return stepped, trainer.last_grad_norm

    free, logged = gradient_norm(0.0, tmp_path / "free")
    assert free > 1e-2
    assert logged == pytest.approx(free, rel=1e-5)
    clipped, logged = gradient_norm(1e-3, tmp_path / "clipped")
    assert clipped == pytest.approx(1e-3, rel=1e-3)
    assert logged == pytest.approx(free, rel=1e-5)  # the log has the norm before clipping
    assert gradient_norm(10 * free, tmp_path / "loose")[0] == pytest.approx(free, rel=1e-5)
    with pytest.raises(ConfigError, match="grad_clip_norm"):
        replace(base.train, grad_clip_norm=-1.0).validate()


def test_future_head_trains_the_encoder_and_leaves_the_command_alone(data, tmp_path):
    """With weight 0 the future head changes nothing the command depends on (bit-identical to
    a model without it after one step); with a weight its loss reaches the encoder; the log
    has its column; step = forward for such a model and its checkpoint loads with the head."""
    base = preset("smoke")
    future_model = replace(base.model, future_steps=(5, 25))

    def after_step(model_cfg, weight, out):
        torch.manual_seed(0)
        cfg = Config(model_cfg, replace(base.train, future_loss_weight=weight))
        out.mkdir()
        trainer = Trainer(cfg, data, out, torch.device("cpu"))
        trainer.train_step(0, 0)
        named = dict(trainer.policy.named_parameters())
        return trainer, {k: v.detach().clone() for k, v in named.items() if "future" not in k}

    torch.use_deterministic_algorithms(True, warn_only=True)
    try:
        _, plain = after_step(base.model, 0.1, tmp_path / "a")
        _, unweighted = after_step(future_model, 0.0, tmp_path / "b")
        trainer, weighted = after_step(future_model, 1.0, tmp_path / "c")
    finally:
        torch.use_deterministic_algorithms(False)
    assert plain.keys() == unweighted.keys()
    assert all(torch.equal(plain[k], unweighted[k]) for k in plain)
    encoder = [k for k in plain if k.startswith("encoder.")]
    assert any(not torch.equal(plain[k], weighted[k]) for k in encoder)
    assert trainer.last_future_loss > 0
    trainer.run(epochs=1, progress=False)
    header = (tmp_path / "c" / "log.csv").read_text().splitlines()[0]
    assert header.endswith("seconds,grad_norm_median,grad_norm_max,train_future_loss")
    policy, _ = policy_from_checkpoint(tmp_path / "c" / "last.pt")
    assert policy.lstm.future.out_features == 2 * 24
    policy.eval()
    joints = torch.randn(1, 6, 24)
    images = torch.randint(0, 255, (1, 6, 64, 64, 3), dtype=torch.uint8)
    with torch.no_grad():
        full = policy(joints, images=images)
        store = images.reshape(6, 64, 64, 3)
        both = policy(
            joints, frames=store, image_index=torch.arange(6)[None], training=TrainingInputs()
        )
    torch.testing.assert_close(both.next_step, full)
    assert both.future.shape == (1, 6, 2, 24) and both.reconstruction_mse is None
    with torch.no_grad():  # a head that predicts 0 in network units gives the mean in raw ones
        policy.lstm.future.weight.zero_()
        policy.lstm.future.bias.zero_()
        zero = policy(
            joints, frames=store, image_index=torch.arange(6)[None], training=TrainingInputs()
        ).future
    torch.testing.assert_close(zero, policy.out_mean.expand_as(zero))
    state = policy.initial_state()
    for t in range(6):
        y, state = policy.step(joints[:, t], images[:, t], state)
        np.testing.assert_allclose(y.numpy(), full[:, t].numpy(), atol=1e-5)


@pytest.mark.parametrize("steps", [(1,), (0, 5), (5, 5), (2.5,)])
def test_future_steps_are_checked(steps):
    with pytest.raises(ConfigError, match="future_steps"):
        replace(preset("smoke").model, future_steps=steps).validate()
    with pytest.raises(ConfigError, match="future_loss_weight"):
        replace(preset("smoke").train, future_loss_weight=-1.0).validate()


def test_average_of_kept_checkpoints(data, tmp_path):
    """bilateral-average --run RUN --last 2: RUN/average.pt holds the mean of the two newest
    kept weights and loads as a policy; an existing output is
    kept (exit 2); too few kept checkpoints, a run stopped between kept epochs, and checkpoints
    of another model are clear errors."""
    from learning.average import average_checkpoints, tail_checkpoints
    from learning.average import main as average_main

    base = preset("smoke")
    run, stopped, other = tmp_path / "run", tmp_path / "stopped", tmp_path / "other"
    for folder in (run, stopped, other):
        folder.mkdir()
    cfg = Config(base.model, replace(base.train, keep_every=1))
    Trainer(cfg, data, run, torch.device("cpu")).run(epochs=3, progress=False)
    assert average_main(["--run", str(run), "--last", "2"]) == 0
    mean, state = policy_from_checkpoint(run / "average.pt")
    assert [a["epoch"] for a in state["averaged_from"]] == [1, 2] and state["epoch"] == 2
    second, _ = policy_from_checkpoint(run / "epoch_0002.pt")
    third, _ = policy_from_checkpoint(run / "epoch_0003.pt")
    w = [dict(m.named_parameters()) for m in (mean, second, third)]
    for key in w[0]:
        torch.testing.assert_close(w[0][key], (w[1][key] + w[2][key]) / 2)
    assert any(not torch.equal(w[1][k], w[2][k]) for k in w[0])  # not a trivial mean

    before = (run / "average.pt").read_bytes()
    with pytest.raises(SystemExit) as exc:
        average_main(["--run", str(run), "--last", "3"])
    assert exc.value.code == 2 and (run / "average.pt").read_bytes() == before
    with pytest.raises(SystemExit) as exc:
        average_main(["--run", str(run), "--last", "4", "--out", str(tmp_path / "a.pt")])
    assert exc.value.code == 2 and not (tmp_path / "a.pt").exists()

    # A results folder that keeps only average.pt, config and log: accepted as it is when it
    # averages --last checkpoints ending at the logged final epoch, else a clear error.
    import shutil

    from learning.average import run_average

    pruned = tmp_path / "pruned"
    shutil.copytree(run, pruned, ignore=shutil.ignore_patterns("epoch_*.pt"))
    made_before = (pruned / "average.pt").read_bytes()
    assert run_average(pruned, 2) == (pruned / "average.pt", False)
    assert (pruned / "average.pt").read_bytes() == made_before
    with pytest.raises(CheckpointError, match="averages 2 checkpoint"):
        run_average(pruned, 3)
    log_lines = (pruned / "log.csv").read_text().splitlines()
    (pruned / "log.csv").write_text("\n".join(log_lines + [log_lines[-1].replace("2,", "3,", 1)]))
    with pytest.raises(CheckpointError, match="not the final epoch"):
        run_average(pruned, 2)

    # The final epoch is kept too; without it the newest kept weights are not the run's end.
    cfg = Config(base.model, replace(base.train, keep_every=2))
    Trainer(cfg, data, stopped, torch.device("cpu")).run(epochs=3, progress=False)
    assert [p.name for p in tail_checkpoints(stopped, 2)] == ["epoch_0002.pt", "epoch_0003.pt"]
    (stopped / "epoch_0003.pt").unlink()
    with pytest.raises(CheckpointError, match="not the run's last epoch"):
        tail_checkpoints(stopped, 1)

    # other: another model, the image at the first layer only
    Trainer(preset("smoke", each_layer_input=False), data, other, torch.device("cpu")).run(
        epochs=1, progress=False
    )
    with pytest.raises(CheckpointError, match="config differs"):
        average_checkpoints([run / "epoch_0003.pt", other / "last.pt"])


def test_the_wall_budget_counts_the_epochs_before_a_resume(data, tmp_path):
    """max_minutes bounds the whole run: resumed with a budget its first epochs already spent,
    a run trains no further; with budget left it goes on."""
    base = preset("smoke")
    Trainer(base, data, tmp_path, torch.device("cpu")).run(epochs=2, progress=False)
    spent = sum(r["seconds"] for r in Trainer(base, data, tmp_path, "cpu", resume=True).history)
    tight = Config(base.model, replace(base.train, max_minutes=0.9 * spent / 60))
    resumed = Trainer(tight, data, tmp_path, torch.device("cpu"), resume=True)
    assert len(resumed.run(epochs=4, progress=False)) == 2
    loose = Config(base.model, replace(base.train, max_minutes=60.0))
    resumed = Trainer(loose, data, tmp_path, torch.device("cpu"), resume=True)
    assert len(resumed.run(epochs=4, progress=False)) == 4


def test_image_noise_is_added_to_the_pixels_per_frame(data, tmp_path):
    """``image_noise_var``: each frame's pixel noise (intensities in [0, 1]) has the set
    variance, depends on (seed, epoch, step, frame) only, not on the frame's place in the
    batch, and reaches the encoder through every path (whole batch, chunks, shifts)."""
    cfg = preset("smoke", "spatial-softmax")
    cfg = Config(cfg.model, replace(cfg.train, image_noise_var=0.01))
    trainer = Trainer(cfg, data, tmp_path, torch.device("cpu"))
    noise = trainer.frame_noise(0, 0)
    a = noise(torch.tensor([3, 7, 11]))
    b = noise(torch.tensor([11, 3]))
    assert a.shape == (3, 64, 64, 3)
    assert torch.equal(a[0], b[1]) and torch.equal(a[2], b[0])  # keyed by the frame
    assert not torch.equal(a[0], a[1])
    assert abs(float(a.var()) - 0.01) < 0.001
    assert not torch.equal(trainer.frame_noise(0, 1)(torch.tensor([3]))[0], a[0])
    off = Trainer(preset("smoke", "spatial-softmax"), data, tmp_path / "off", torch.device("cpu"))
    assert off.frame_noise(0, 0) is None

    policy = trainer.policy.eval()
    frames = torch.as_tensor(data.frames[:40])
    n = noise(torch.arange(40))
    with torch.no_grad():
        x = frames.permute(0, 3, 1, 2).float() / 255.0 + n.permute(0, 3, 1, 2)
        expected = policy.encoder(x)
        torch.testing.assert_close(policy.encode(frames, noise=n), expected)
        assert not torch.allclose(policy.encode(frames), expected, atol=1e-3)
        index = torch.arange(40).reshape(2, 20)
        joints = torch.randn(2, 20, 24)
        noisy = TrainingInputs(frame_noise=noise)
        via_store = policy(joints, frames=frames, image_index=index, training=noisy).next_step
        via_features = policy(joints, features=expected.reshape(2, 20, -1))
        torch.testing.assert_close(via_store, via_features, atol=1e-5, rtol=1e-5)
        zero_shift = torch.zeros(2, 2, dtype=torch.int64)
        shifted = policy(
            joints, frames=frames, image_index=index, training=TrainingInputs(zero_shift, noise)
        ).next_step
        torch.testing.assert_close(shifted, via_features, atol=1e-5, rtol=1e-5)
    policy.set_training_encoder(12)  # 40 frames: 3 chunks and a padded fourth
    chunked = policy.encode(frames, noise=n)
    policy.set_training_encoder(0)
    torch.testing.assert_close(chunked.detach(), expected, atol=2e-6, rtol=1e-5)
    with pytest.raises(ConfigError, match="image_noise_var"):
        Config(cfg.model, replace(cfg.train, image_noise_var=-0.1)).train.validate()


def test_image_feature_noise_reaches_the_lstm_and_leaves_the_joint_noise(data, tmp_path):
    """``image_feature_noise_var``: noise of that variance on the 32 image features of every
    step, cut with the same windows as the sequences, drawn after the joint noise (the noisy
    joint inputs are those of the same step without feature noise)."""
    base = preset("smoke", "spatial-softmax")
    clipped = replace(base.train, clip_min_steps=5)

    def first_step_inputs(train_cfg, out):
        trainer = Trainer(Config(base.model, train_cfg), data, out, torch.device("cpu"))
        seen = {}
        forward = trainer.policy.forward

        def spy(joints, *args, **kwargs):
            if kwargs.get("training") is not None:
                seen["joints"], seen["noise"] = joints, kwargs["training"].feature_noise
            return forward(joints, *args, **kwargs)

        trainer.model.forward = spy
        trainer.train_step(0, 0)
        return trainer, seen

    trainer, noisy = first_step_inputs(replace(clipped, image_feature_noise_var=0.04), tmp_path)
    _, plain = first_step_inputs(clipped, tmp_path / "plain")
    (_, length), _ = trainer.augmentation(0, 0, trainer.epoch_order(0)[:16])
    noise = noisy["noise"]
    assert noise.shape == (*noisy["joints"].shape[:2], IMAGE_FEATURES)
    assert noise.shape[1] == length
    assert abs(float(noise.var()) - 0.04) < 0.01
    assert plain["noise"] is None
    assert torch.equal(noisy["joints"], plain["joints"])
    policy = trainer.policy.eval()
    frames = torch.as_tensor(data.frames[:20])
    joints = torch.randn(1, 20, 24)
    z = torch.randn(1, 20, IMAGE_FEATURES)
    with torch.no_grad():
        z_frames = policy.encode(frames)[None]
        noisy = TrainingInputs(feature_noise=z)
        a = policy(joints, frames=frames, image_index=torch.arange(20)[None], training=noisy)
        a = a.next_step
        b = policy(joints, features=z_frames + z)
    torch.testing.assert_close(a, b)
    with pytest.raises(ConfigError, match="image_feature_noise_var"):
        replace(base.train, image_feature_noise_var=-1.0).validate()


def test_the_reconstruction_loss_is_the_decoders_mse_and_reaches_the_encoder(data, tmp_path):
    """``reconstruction_size``: a linear decoder from the 32 features to the frame pooled to
    size x size; its MSE is returned beside an unchanged output, its gradient reaches the
    convolutions, it is logged, and without it the model has no decoder (old checkpoints)."""
    base = preset("smoke", "spatial-softmax")
    assert not any(k.startswith("decoder") for k in Policy(base.model).state_dict())
    model = replace(base.model, reconstruction_size=16)
    torch.manual_seed(0)
    policy = Policy(model)
    frames = torch.as_tensor(data.frames[:30])
    index = torch.arange(30).reshape(2, 15)
    joints = torch.randn(2, 15, 24)
    out = policy(joints, frames=frames, image_index=index, training=TrainingInputs())
    mse = out.reconstruction_mse
    torch.testing.assert_close(out.next_step, policy(joints, frames=frames, image_index=index))
    z = policy.encode(frames)
    target = torch.nn.functional.avg_pool2d(frames.permute(0, 3, 1, 2).float() / 255.0, 4)
    pred = policy.decoder(z).reshape(30, 3, 16, 16)
    torch.testing.assert_close(mse, torch.mean((pred - target) ** 2))
    policy.zero_grad()
    mse.backward()
    assert float(policy.encoder.conv[0].weight.grad.norm()) > 0
    assert all(p.grad is None for p in policy.lstm.parameters())
    plain = Policy(base.model)
    assert plain(joints, frames=frames, image_index=index, training=TrainingInputs()).future is None
    assert (
        plain(
            joints, frames=frames, image_index=index, training=TrainingInputs()
        ).reconstruction_mse
        is None
    )
    with pytest.raises(ValueError, match="reconstruction_size"):
        plain.reconstruction_mse(z, frames)
    with pytest.raises(ValueError, match="frame store"):
        policy(joints, images=frames.reshape(2, 15, 64, 64, 3), training=TrainingInputs())
    with pytest.raises(ConfigError, match="reconstruction_size"):
        replace(base.model, reconstruction_size=5).validate()
    cfg = Config(model, base.train)
    trainer = Trainer(cfg, data, tmp_path, torch.device("cpu"))
    trainer.run(epochs=1, progress=False)
    log = (tmp_path / "log.csv").read_text().splitlines()
    assert "train_reconstruction_loss" in log[0].split(",")
    assert float(log[1].split(",")[-1]) > 0


def test_bf16_encoder_on_a_cpu_without_native_bf16_is_warned_about():
    """The table1 preset asks for bf16 autocast; where oneDNN has no native bf16 (AVX2-only
    CPUs) it is emulated and slower than float32, and training says so and names the fix."""
    from learning.train import emulated_bf16_warning

    config = preset("table1", "spatial-softmax")
    assert config.train.encoder_bf16
    cpu = torch.device("cpu")
    note = emulated_bf16_warning(config, cpu)
    assert (note is None) == torch.ops.mkldnn._is_mkldnn_bf16_supported()
    if note is not None:
        assert "encoder_bf16 = false" in note and torch.backends.cpu.get_cpu_capability() in note
    off = replace(config, train=replace(config.train, encoder_bf16=False))
    assert emulated_bf16_warning(off, cpu) is None


def test_l1_command_loss_is_what_the_step_optimises(data, tmp_path):
    """command_loss = "l1": the training step optimises (and returns) the mean absolute error
    of the model's prediction on its batch over the loss features; "mse" (the default) the
    MSE of the same prediction; the validation loss stays the MSE; other values are a
    ConfigError."""
    from learning.train import LOSS_FEATURES

    pred, target = torch.zeros(1, 2, 24), torch.zeros(1, 2, 24)
    target[..., LOSS_FEATURES] = torch.linspace(-1.0, 2.0, len(LOSS_FEATURES))
    expected = float(target[..., LOSS_FEATURES].abs().mean())
    assert float(masked_mse(pred, target, kind="l1")) == pytest.approx(expected)
    assert float(masked_mse(pred, target)) == pytest.approx(
        float((target[..., LOSS_FEATURES] ** 2).mean())
    )
    base = preset("smoke")
    returned, validation = {}, {}
    for kind in ("mse", "l1"):
        torch.manual_seed(0)
        train = replace(base.train, command_loss=kind, input_noise_var=0.0)
        trainer = Trainer(Config(base.model, train), data, tmp_path / kind, "cpu")
        rows = trainer.epoch_order(0)[: train.batch_size]
        trainer.model.train()
        with torch.no_grad():
            x, image_index, y = trainer._batch(rows, None)
            inputs = TrainingInputs(None, None, None)
            before = trainer._predict(trainer.model, x, image_index, inputs).next_step
        validation[kind] = trainer.validation_loss()
        returned[kind] = trainer.train_step(0, 0)
        assert returned[kind] == pytest.approx(float(masked_mse(before, y, kind=kind)), rel=1e-5)
    assert returned["l1"] != pytest.approx(returned["mse"], rel=1e-2)
    assert validation["l1"] == pytest.approx(validation["mse"], rel=1e-6)  # both the MSE
    with pytest.raises(ConfigError, match="command_loss"):
        replace(base.train, command_loss="huber").validate()


def _encoder_pass(policy, frames, weights, bf16=False, rounded=False, chunk=0, compiled=False):
    """Features and every encoder gradient of one weighted-sum backward pass."""
    policy.set_training_encoder(chunk, compiled, round_bf16=rounded)
    policy.zero_grad()
    z = policy.encode(frames, bf16=bf16)
    (z * weights).sum().backward()
    grads = torch.cat([p.grad.flatten() for p in policy.encoder.parameters()])
    first = policy.encoder.conv[0].weight.grad.clone()
    policy.set_training_encoder()
    return z.detach(), grads, first


@pytest.mark.parametrize("encoder", ["mlp", "spatial-softmax"])
def test_bf16_emulated_encoder_has_bf16_autocasts_numerics(encoder):
    """encoder_bf16_emulated rounds in float32 what bfloat16 autocast computes in bfloat16:
    its features and gradients are much closer to the autocast ones than float32's are, the
    convolution weights' gradients are bfloat16 numbers, and the state dict is unchanged."""
    torch.manual_seed(5)
    policy = Policy(preset("smoke", encoder).model)
    keys = set(policy.state_dict())
    frames = torch.randint(0, 256, (8, 64, 64, 3), dtype=torch.uint8)
    weights = torch.randn(8, IMAGE_FEATURES)
    z32, g32, w32 = _encoder_pass(policy, frames, weights)
    zbf, gbf, _ = _encoder_pass(policy, frames, weights, bf16=True)
    zem, gem, wem = _encoder_pass(policy, frames, weights, rounded=True)
    off_features = float((z32 - zbf).abs().max())
    assert off_features > 1e-6  # bf16 changes the features measurably here
    assert float((zem - zbf).abs().max()) < 0.05 * off_features
    assert float((gem - gbf).norm()) < 0.6 * float((g32 - gbf).norm())
    assert torch.equal(wem, wem.to(torch.bfloat16).float())
    assert not torch.equal(w32, w32.to(torch.bfloat16).float())
    assert policy.encoder.round_bf16 is False  # reset by set_training_encoder()
    assert set(policy.state_dict()) == keys


def test_bf16_emulated_encoder_still_rounds_when_compiled():
    """Under torch.compile (the table1 preset's encoder_compile), chunked, the rounding
    survives: Inductor would otherwise keep the float32 -> bf16 -> float32 casts in float32,
    and the compiled features would equal float32's, not the rounded ones."""
    if not _have_cpp_compiler():
        pytest.skip("no C++ compiler for torch.compile here (encoder_compile needs one)")
    torch.manual_seed(6)
    policy = Policy(preset("smoke", "spatial-softmax").model)
    frames = torch.randint(0, 256, (16, 64, 64, 3), dtype=torch.uint8)
    weights = torch.randn(16, IMAGE_FEATURES)
    z32, _, _ = _encoder_pass(policy, frames, weights)
    zem, gem, _ = _encoder_pass(policy, frames, weights, rounded=True)
    zc, gc, _ = _encoder_pass(policy, frames, weights, rounded=True, chunk=8, compiled=True)
    off = float((z32 - zem).abs().max())
    assert off > 1e-6
    assert float((zc - zem).abs().max()) < 0.05 * off
    assert float((gc - gem).norm()) < 0.05 * float(gem.norm())


def test_bf16_emulated_training_option_reaches_the_encoder(data, tmp_path):
    """[train] encoder_bf16_emulated = true turns the rounding on in the trainer's policy (and
    a training epoch runs); with encoder_bf16 as well it is a ConfigError naming both."""
    base = preset("smoke", "spatial-softmax")
    on = replace(base, train=replace(base.train, encoder_bf16_emulated=True))
    on.validate()
    trainer = Trainer(on, data, tmp_path, torch.device("cpu"))
    assert trainer.policy.encoder.round_bf16 is True
    trainer.run(epochs=1, progress=False)
    assert np.isfinite(float((tmp_path / "log.csv").read_text().splitlines()[1].split(",")[1]))
    assert (
        Trainer(base, data, tmp_path / "b", torch.device("cpu")).policy.encoder.round_bf16 is False
    )
    both = replace(on, train=replace(on.train, encoder_bf16=True))
    with pytest.raises(ConfigError, match="encoder_bf16 and encoder_bf16_emulated"):
        both.validate()
