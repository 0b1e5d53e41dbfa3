"""Datasets at scale: declarative dataset specs (`spec`), the pure session sampler (`sampling`),
sharded synthesis on Ray (`build`), the shard format (`shards`) and PyTorch readers (`reader`).

The main entry points are importable from here; they load lazily, so `import sim.datasets` pulls in
neither Ray nor torch. docs/DATASET.md describes the files, the shard format and the manifest.
"""

from __future__ import annotations

import importlib

_ENTRY_POINTS = {
    "DatasetSpec": "spec", "load_dataset_spec": "spec", "spec_hash": "spec",
    "sample_session": "sampling",
    "plan": "build", "make_shard": "build", "make_dataset": "build", "load_manifest": "build",
    "Manifest": "build", "ShardTask": "build",
    "read_shard": "shards", "write_shard": "shards",
    "WindowDataset": "reader", "WindowStream": "reader",
}

__all__ = sorted(_ENTRY_POINTS)


def __getattr__(name: str):
    module = _ENTRY_POINTS.get(name)
    if module is None:
        raise AttributeError(f"module 'sim.datasets' has no attribute '{name}'")
    return getattr(importlib.import_module(f"sim.datasets.{module}"), name)


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
