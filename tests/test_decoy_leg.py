"""Corrective demonstrations in training (TrainConfig.skip_decoy_leg): the builder marks each
detoured sequence's way to the decoy, and the trainer's loss leaves exactly those steps out."""

from dataclasses import replace

import numpy as np
import pytest
import torch

from bilateral.collect import collect
from bilateral.session import BilateralSession
from bilateral.storage import list_episodes, read_episode
from bilateral.task import Detour
from learning.config import ConfigError, preset
from learning.dataset import build_training_set
from learning.train import Trainer, masked_mse


@pytest.fixture(scope="module")
def detoured(tmp_path_factory):
    """Real detoured demonstrations (probability 1): one training at position 1, one
    validation at position 3."""
    out = tmp_path_factory.mktemp("detoured")
    session = BilateralSession()
    detour = Detour(probability=1.0)
    for position, val in ((1.0, 0), (3.0, 1)):
        collect(out, [position], 1, val, seed=5, progress=False, session=session,
                flow_through=("approach",), detour=detour)  # fmt: skip
    return out


def test_the_builder_counts_the_steps_before_the_decoy(detoured):
    ts = build_training_set(detoured)
    episodes = [read_episode(f) for f in list_episodes(detoured / "episodes")]
    for k in range(len(ts.split)):
        ep = episodes[ts.episode[k]]
        until = float(ep.attrs["detour_until_s"])
        assert 1.0 < until < 2.5  # the approach (1.6 s +- 15 %) ends above the decoy
        # Targets are the leader at ticks o + 10 (i + 1): those before the decoy are masked.
        ticks = np.arange(ts.offset[k], ep.n_samples, 10)[1:]
        assert ts.decoy_steps[k] == np.sum(ep.time[ticks] < until)
        assert abs(ts.decoy_steps[k] - until * 50) <= 2  # 50 Hz, the first target at 20 ms


def test_the_loss_ignores_the_way_to_the_decoy_and_nothing_else(detoured, tmp_path):
    ts = build_training_set(detoured)
    cfg = preset("smoke")
    cfg = replace(cfg, train=replace(cfg.train, skip_decoy_leg=True, batch_size=4))

    def first_loss(edit=None) -> float:
        trainer = Trainer(cfg, ts, tmp_path, torch.device("cpu"))
        # A copy: the trainer's tensor shares memory with ts, whose targets also set the next
        # trainer's normalisation; an edit left there would change every later loss.
        trainer.targets = trainer.targets.clone()
        if edit is not None:
            edit(trainer.targets)
        return trainer.train_step(0, 0)

    cut = int(ts.decoy_steps.min())
    base = first_loss()
    # Targets on the way to the decoy: no effect. One step after it: the loss changes.
    assert first_loss(lambda y: y[:, : cut - 1].add_(5.0)) == pytest.approx(base, rel=1e-6)
    after = int(ts.decoy_steps.max())
    assert abs(first_loss(lambda y: y[:, after : after + 1].add_(5.0)) - base) > 1e-3
    # Without the option the same edit on the way to the decoy changes the loss.
    plain = replace(cfg, train=replace(cfg.train, skip_decoy_leg=False))
    trainer = Trainer(plain, ts, tmp_path, torch.device("cpu"))
    loss = trainer.train_step(0, 0)
    trainer = Trainer(plain, ts, tmp_path, torch.device("cpu"))
    trainer.targets = trainer.targets.clone()
    trainer.targets[:, : cut - 1].add_(5.0)
    assert abs(trainer.train_step(0, 0) - loss) > 1e-3


def test_skip_decoy_leg_on_straight_demonstrations_is_an_error(small_dataset, tmp_path):
    cfg = preset("smoke")
    cfg = replace(cfg, train=replace(cfg.train, skip_decoy_leg=True))
    with pytest.raises(ConfigError, match="no detoured demonstrations"):
        Trainer(cfg, build_training_set(small_dataset), tmp_path, torch.device("cpu"))


def test_weighted_mse_is_the_mse_of_the_kept_steps():
    gen = torch.Generator().manual_seed(0)
    pred, target = torch.randn(3, 7, 24, generator=gen), torch.randn(3, 7, 24, generator=gen)
    ones = torch.ones(3, 7)
    assert float(masked_mse(pred, target, ones)) == pytest.approx(float(masked_mse(pred, target)))
    weight = torch.zeros(3, 7)
    weight[1, 4:] = 1.0
    expected = masked_mse(pred[1:2, 4:], target[1:2, 4:])
    assert float(masked_mse(pred, target, weight)) == pytest.approx(float(expected), rel=1e-6)


def test_clipped_windows_keep_the_decoy_mask_on_its_own_steps(detoured, tmp_path):
    """With random temporal clipping the loss mask is cut with the same window as the
    targets: a step's weight follows its absolute time, not its place in the window."""
    ts = build_training_set(detoured)
    cfg = preset("smoke")
    cfg = replace(
        cfg,
        train=replace(cfg.train, skip_decoy_leg=True, batch_size=4, clip_min_steps=ts.seq_len // 2),
    )
    probe = Trainer(cfg, ts, tmp_path, torch.device("cpu"))
    rows = probe.epoch_order(0)[: cfg.train.batch_size]
    (starts, length), _ = probe.augmentation(0, 0, rows)
    assert length < ts.seq_len and starts.max() > 0  # the windows really move

    def first_loss(spans) -> float:
        trainer = Trainer(cfg, ts, tmp_path, torch.device("cpu"))
        trainer.targets = trainer.targets.clone()  # ts itself stays as built
        for row, (a, b) in zip(rows, spans, strict=True):
            trainer.targets[row, a:b].add_(5.0)
        return trainer.train_step(0, 0)

    base = first_loss([(0, 0)] * len(rows))
    decoy = ts.decoy_steps[rows]
    end = starts + length
    # Steps of the window still on the way to the decoy: masked, whatever their window place.
    before = [(s, min(d, e)) for s, d, e in zip(starts, decoy, end, strict=True)]
    assert first_loss(before) == pytest.approx(base, rel=1e-6)
    # Steps past the decoy but within the window's first `decoy` places: a mask cut from the
    # sequence's start instead of the window's would leave these out.
    after = [(max(d, s), min(s + d, e)) for s, d, e in zip(starts, decoy, end, strict=True)]
    assert sum(max(0, b - a) for a, b in after) > 0
    assert abs(first_loss(after) - base) > 1e-3
