"""Sizes and speeds of the RobustCap networks: parameter counts, the single-frame streaming step of
each network and of all six on one CPU thread, and the training throughput (frames per second
of one training step over a batch of windows), for the quick and default configurations.

    .venv/bin/python scripts/benchmark_robustcap.py [--threads-train 2] [--repeats 3]

The training hour is then arithmetic: frames per hour = throughput x 3600.
"""

from __future__ import annotations

import argparse
import itertools
import statistics
import time

import torch

from estimator.robustcap.config import NETWORKS, RobustCapConfig
from estimator.robustcap.features import windows_from_recording
from estimator.robustcap.networks import RobustCapNetworks, network_shapes
from estimator.robustcap.training import Trainer
from sim.capture.session import simulate
from sim.capture.spec import MotionSpec, SessionSpec


def step_times_ms(model: RobustCapNetworks, frames: int = 300) -> dict[str, float]:
    """Median time (ms) of one streaming step of each network, batch 1, no gradients."""
    out = {}
    with torch.inference_mode():
        for name in NETWORKS:
            net = model.nets[name].eval()
            n_in, _, n_init = network_shapes(model.config)[name]
            state = net.initial_state(1, torch.zeros(1, n_init))
            x = torch.randn(1, n_in)
            for _ in range(20):
                _, state = net.step(x, state)
            times = []
            for _ in range(frames):
                t0 = time.perf_counter()
                _, state = net.step(x, state)
                times.append(time.perf_counter() - t0)
            out[name] = 1e3 * statistics.median(times)
    return out


def train_throughput(cfg: RobustCapConfig, windows: list, steps: int = 3) -> float:
    """IMU frames per second of training steps (all six networks) over batches of `cfg.batch_size`
    windows of `cfg.window_frames`."""
    trainer = Trainer(cfg)
    batches = itertools.cycle([torch.utils.data.default_collate(windows[i:i + cfg.batch_size])
                               for i in range(0, len(windows) - cfg.batch_size + 1, cfg.batch_size)])
    trainer.train_step(next(batches))  # warm-up
    t0 = time.perf_counter()
    for _ in range(steps):
        trainer.train_step(next(batches))
    return steps * cfg.batch_size * cfg.window_frames / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads-train", type=int, default=2, help="torch threads for the training throughput")
    ap.add_argument("--repeats", type=int, default=3, help="repeats of each timing (ranges are printed)")
    args = ap.parse_args()
    rec = simulate(SessionSpec(motion=MotionSpec(procedural="walk 30 s", seed=1), seed=1))
    for cfg_name, cfg in (("quick", RobustCapConfig.quick()), ("default", RobustCapConfig.default())):
        torch.manual_seed(0)
        model = RobustCapNetworks(cfg)
        counts = model.parameter_counts()
        print(f"== {cfg_name}: parameters " + ", ".join(f"{k} {v:,}" for k, v in counts.items())
              + f"; total {sum(counts.values()):,}")
        torch.set_num_threads(1)
        runs = [step_times_ms(model) for _ in range(args.repeats)]
        for name in NETWORKS:
            vals = [r[name] for r in runs]
            print(f"  step {name}: {min(vals):.3f}-{max(vals):.3f} ms (1 thread, batch 1)")
        totals = [sum(r.values()) for r in runs]
        print(f"  all six networks: {min(totals):.2f}-{max(totals):.2f} ms per frame = "
              f"{1e3 / max(totals):.0f}-{1e3 / min(totals):.0f} frames/s on one thread")
        torch.set_num_threads(args.threads_train)
        windows = windows_from_recording(rec, cfg.window_frames, stride=max(1, cfg.window_frames // 4))
        tput = [train_throughput(cfg, windows) for _ in range(args.repeats)]
        print(f"  training: {min(tput):.0f}-{max(tput):.0f} frames/s ({args.threads_train} threads, batch "
              f"{cfg.batch_size} x {cfg.window_frames} frames); one hour = "
              f"{min(tput) * 3600 / 1e6:.2f}-{max(tput) * 3600 / 1e6:.2f} M frames = "
              f"{min(tput) * 3600 / 216000:.1f}-{max(tput) * 3600 / 216000:.1f} h of 60 Hz data seen once")


if __name__ == "__main__":
    main()
