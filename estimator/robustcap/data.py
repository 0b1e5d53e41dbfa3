"""Batches of dataset windows for training the RobustCap networks (sim.datasets.reader).

Training reads the train split as a `WindowStream` (shards shuffled per epoch from the seed, windows
shuffled within groups of `mix_shards` shards), so memory stays flat however large the dataset;
windows are collected into full batches of `config.batch_size` across epoch boundaries (a tiny
dataset with fewer windows than a batch still gives full batches), so every step sees the same
batch size. Validation is a FIXED subset of the val split's windows (`WindowDataset`, evenly spaced
over its sessions, the same every evaluation), batched once and kept in memory, so evaluations are
comparable and cheap.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import DataLoader
from torch.utils.data._utils.collate import default_collate

from estimator.robustcap.config import RobustCapConfig
from sim.datasets.reader import WindowDataset, WindowStream
from sim.errors import ConfigError, DatasetError


def _window_stream(dataset_dir: str | Path, split: str, config: RobustCapConfig, seed: int,
                   mix_shards: int) -> WindowStream:
    stream = WindowStream(dataset_dir, split=split, window_frames=config.window_frames, seed=seed,
                          mix_shards=mix_shards)
    if stream.count_windows() == 0:
        raise DatasetError(f"dataset '{dataset_dir}': split '{split}' has no window of {config.window_frames} "
                           f"frames (sessions too short or none)")
    return stream


def training_batches(dataset_dir: str | Path, split: str, config: RobustCapConfig, seed: int,
                     num_workers: int = 0, mix_shards: int = 8, start_epoch: int = 0) -> Iterator[dict[str, torch.Tensor]]:
    """An endless iterator of collated batches (dicts of (B, W, ...) tensors, B = config.batch_size)
    of `split`'s windows: epoch after epoch of a WindowStream seeded by `seed`, through a DataLoader
    with `num_workers` (0 or 1) reading processes. The same seed gives the same batches, with 0 or 1
    worker alike (one worker reads the same shards in the same order)."""
    if num_workers not in (0, 1):
        raise ConfigError(f"training_batches: num_workers={num_workers!r}: give 0 or 1")
    stream = _window_stream(dataset_dir, split, config, seed, mix_shards)

    def generate() -> Iterator[dict[str, torch.Tensor]]:
        pending: list[dict[str, torch.Tensor]] = []
        epoch = start_epoch
        while True:
            stream.set_epoch(epoch)
            loader = DataLoader(stream, batch_size=None, num_workers=num_workers, persistent_workers=False)
            for window in loader:
                pending.append(window)
                if len(pending) == config.batch_size:
                    yield default_collate(pending)
                    pending = []
            epoch += 1

    return generate()


def validation_subset(windows: int, max_windows: int = 256) -> np.ndarray:
    """Indices of the fixed validation subset among `windows` windows: all of them when there are at
    most `max_windows`, else `max_windows` evenly spaced (WindowDataset lists windows session by
    session, so every session contributes)."""
    if windows <= max_windows:
        return np.arange(windows)
    return np.unique(np.linspace(0, windows - 1, max_windows).round().astype(np.int64))


def validation_batches(dataset_dir: str | Path, config: RobustCapConfig, max_windows: int = 256,
                       split: str = "val") -> list[dict[str, torch.Tensor]]:
    """The fixed validation subset of `split` (`validation_subset` of its WindowDataset), collated
    into batches of config.batch_size (the last one may be smaller), in memory."""
    if isinstance(max_windows, bool) or not isinstance(max_windows, int) or max_windows < 1:
        raise ConfigError(f"validation_batches: max_windows={max_windows!r}: give a whole number >= 1")
    ds = WindowDataset(dataset_dir, split=split, window_frames=config.window_frames)
    if len(ds) == 0:
        raise DatasetError(f"dataset '{dataset_dir}': split '{split}' has no window of {config.window_frames} frames")
    items = [ds[int(i)] for i in validation_subset(len(ds), max_windows)]
    return [default_collate(items[i:i + config.batch_size]) for i in range(0, len(items), config.batch_size)]
