#!/usr/bin/env python
"""Train the RobustCap networks of one variant on a simulated dataset and write the weights with a manifest.

    python scripts/train.py                                   # data/default (made first if missing), default config
    python scripts/train.py --variant vision_only --out estimator/weights/vision_only.pt
    python scripts/train.py --quick --dataset /tmp/tiny --out /tmp/w.pt    # tiny dataset + tiny networks, seconds
    python scripts/train.py --finetune estimator/weights/robustcap.pt --networks t3 --steps 1500
                                                              # T3 alone again, on top of trained weights

The dataset folder is made first (sim.datasets.build.make_dataset with --spec, on Ray) when it has
no complete manifest. Training reads the train split as a seeded stream of windows
(estimator.robustcap.data.training_batches), validates on a fixed subset of the val split every
`val_every` steps, keeps the best validation weights per network, and writes NAME.pt (configuration,
weights, manifest) and NAME.json (the manifest) atomically at every validation ("complete": false
until the end). Non-commercial clips (the Bandai motions) must not be in the train split: the
dataset spec refuses them and this script checks the dataset's spec again and records every motion
source's licence. Same dataset, seed, config and --threads give the same weights (deterministic
torch on the CPU). Exit status: 0 done; 2 bad input (one line on stderr); 130 interrupted (the last
checkpoint stays). See docs/ESTIMATORS.md, "Training".
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import hashlib
import json
import math
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sim.cli_args import OneLineParser, whole_number  # noqa: E402
from sim.errors import ConfigError, DatasetError, TestbedError  # noqa: E402

EXIT_OK, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 2, 130
DEFAULT_SPEC, QUICK_SPEC = ROOT / "examples/datasets/default.yaml", ROOT / "examples/datasets/tiny.yaml"
VARIANT_NAMES = ("robustcap", "vision_only", "no_dual_coordinate")


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = OneLineParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--dataset", type=Path, default=None,
                   help="dataset folder (default data/default; --quick: data/tiny); made from --spec when incomplete")
    p.add_argument("--spec", type=Path, default=None,
                   help="dataset spec to make it from (default examples/datasets/default.yaml; --quick: tiny.yaml)")
    p.add_argument("--config", default=None,
                   help="default, quick, or a JSON file of RobustCapConfig settings (with --finetune: the "
                        "settings to change in the checkpoint's configuration)")
    p.add_argument("--variant", default="robustcap", choices=VARIANT_NAMES)
    p.add_argument("--out", type=Path, default=None,
                   help="weights file NAME.pt (NAME.json beside it; default estimator/weights/VARIANT.pt, "
                        "--quick: data/quick/VARIANT.pt)")
    p.add_argument("--steps", type=whole_number(1), default=None, help="training steps (default: the config's)")
    p.add_argument("--seed", type=whole_number(0), default=0, help="seed of weights, augmentation and data order")
    p.add_argument("--threads", type=whole_number(1), default=1, help="torch CPU threads (default 1)")
    p.add_argument("--workers", type=whole_number(1), default=None,
                   help="Ray workers when the dataset is made (default 2; --quick: 1)")
    p.add_argument("--val-windows", type=whole_number(1), default=None,
                   help="windows of the fixed validation subset (default 256; --quick: 32)")
    p.add_argument("--time-limit-s", type=float, default=None,
                   help="stop training after this many seconds (validated and saved as at the end)")
    p.add_argument("--finetune", type=Path, default=None,
                   help="start from this checkpoint (its configuration and weights; --variant must match) "
                        "and train only --networks; the output defaults to the same file")
    p.add_argument("--networks", default=None,
                   help="comma-separated networks to train (p1,p2,p3,t1,t2,t3; default all; with --finetune)")
    p.add_argument("--quick", action="store_true", help="tiny dataset (tiny.yaml) and tiny networks: seconds")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    args = p.parse_args(argv)
    if args.out is not None and args.out.suffix != ".pt":
        p.error(f"--out {args.out}: the weights file must end in .pt (its manifest is NAME.json beside it)")
    if args.config not in (None, "default", "quick") and not Path(args.config).is_file():
        p.error(f"--config {args.config}: no such file (give default, quick or a .json file of RobustCapConfig settings)")
    if args.time_limit_s is not None and not (math.isfinite(args.time_limit_s) and args.time_limit_s > 0):
        p.error(f"--time-limit-s {args.time_limit_s}: give a number of seconds > 0")
    if args.networks is not None:
        from estimator.robustcap.config import NETWORKS
        names = tuple(n.strip() for n in args.networks.split(",") if n.strip())
        bad = [n for n in names if n not in NETWORKS]
        if bad or not names:
            p.error(f"--networks {args.networks}: give some of {','.join(NETWORKS)} (comma-separated)")
        if args.finetune is None:
            p.error("--networks: only with --finetune (a first training trains every network)")
        args.networks = names
    if args.finetune is not None and args.config is not None and not args.config.endswith(".json"):
        p.error("--config with --finetune: give a .json file of the settings to change in the checkpoint's configuration")
    if args.finetune is not None and not args.finetune.is_file():
        p.error(f"--finetune {args.finetune}: no such file")
    args.spec_given = args.spec is not None
    args.spec = args.spec or (QUICK_SPEC if args.quick else DEFAULT_SPEC)
    args.dataset = args.dataset or ROOT / ("data/tiny" if args.quick else "data/default")
    args.out = args.out or args.finetune or ROOT / ("data/quick" if args.quick else "estimator/weights") / f"{args.variant}.pt"
    args.workers = args.workers or (1 if args.quick else 2)
    args.val_windows = args.val_windows or (32 if args.quick else 256)
    return args


def load_config(args, base=None):
    """The run's configuration; `base`: the --finetune checkpoint's networks, whose configuration
    --config changes."""
    from estimator.robustcap.config import RobustCapConfig

    if base is not None:
        changes = {} if args.config is None else json.loads(Path(args.config).read_text(encoding="utf-8"))
        if not isinstance(changes, dict):
            raise ConfigError(f"--config {args.config}: expected an object of RobustCapConfig settings")
        cfg = RobustCapConfig.from_dict({**base.config.to_dict(), **changes}, f"--config {args.config}")
        return dataclasses.replace(cfg, seed=args.seed, train_steps=args.steps or cfg.train_steps)
    name = args.config or ("quick" if args.quick else "default")
    if name == "default":
        cfg = RobustCapConfig.default()
    elif name == "quick":
        cfg = RobustCapConfig.quick()
    elif name.endswith(".json"):
        cfg = RobustCapConfig.load(name)
    else:
        raise ConfigError(f"--config {name}: give default, quick or a .json file of RobustCapConfig settings")
    cfg = dataclasses.replace(cfg, seed=args.seed, train_steps=args.steps or cfg.train_steps)
    return cfg.with_variant(args.variant)


def load_base(args):
    """The --finetune checkpoint's (networks, manifest), checked against --variant."""
    from estimator.robustcap.training import load_checkpoint

    model, manifest = load_checkpoint(args.finetune)
    if model.config.variant != args.variant:
        raise ConfigError(f"--finetune {args.finetune}: weights of variant {model.config.variant!r}, "
                          f"not --variant {args.variant}")
    return model, manifest


def carry_over(base, config, trained: tuple[str, ...]):
    """Networks of `config` with the weights of `base`; a network to be trained whose shape differs
    under `config` (e.g. T3 with t3_geometry) starts fresh (its names are returned), and an untrained
    one must keep its shape."""
    import torch

    from estimator.robustcap.networks import RobustCapNetworks

    torch.manual_seed(config.seed)
    model, fresh = RobustCapNetworks(config), []
    for name, net in model.nets.items():
        state = base.nets[name].state_dict()
        if all(state[k].shape == v.shape for k, v in net.state_dict().items()):
            net.load_state_dict(state)
        elif name in trained:
            fresh.append(name)
        else:
            raise ConfigError(f"the configuration change reshapes network {name}, which is not in --networks")
    return model, fresh


def base_record(args, manifest: dict) -> dict:
    """What the output says of the checkpoint it was fine-tuned from."""
    return {"file": str(args.finetune), "sha256": sha256_file(args.finetune),
            **{k: manifest.get(k) for k in ("command", "steps_done", "best_val", "created_by", "finetuned_from")}}


def ensure_dataset(args):
    """The dataset's manifest: the folder's own when complete (and of --spec when --spec was given),
    else made (or resumed) from --spec with make_dataset."""
    from sim.datasets.build import MANIFEST_NAME, load_manifest, make_dataset
    from sim.datasets.spec import load_dataset_spec, spec_hash

    path = args.dataset / MANIFEST_NAME
    if path.is_file():
        manifest = load_manifest(path)
        if manifest.complete and not args.spec_given:
            return manifest
        if manifest.complete and manifest.data["spec_hash"] == spec_hash(load_dataset_spec(args.spec)):
            return manifest
    spec = load_dataset_spec(args.spec)
    print(f"making dataset '{spec.name}' in {args.dataset} from {args.spec} ({args.workers} workers)", file=sys.stderr)
    manifest = make_dataset(spec, args.dataset, workers=args.workers, progress=not args.quiet,
                            command=[sys.executable, *sys.argv])
    if not manifest.complete:
        raise DatasetError(f"dataset '{args.dataset}': incomplete after make_dataset "
                           f"(shard errors: {manifest.totals['shard_errors']}); run the command again")
    return manifest


def source_licences(spec_dict: dict) -> list[dict]:
    """Every motion source of the dataset's spec (the manifest's `spec`, read source by source so
    that a dataset made by an older spec format still reads) with its licence and clips per split;
    a ConfigError when a non-commercial clip (CC BY-NC, e.g. the Bandai motions) is in the train
    split, whatever the spec allows: weights trained here may ship."""
    from sim.datasets.spec import SPLITS, FileSource, clip_licence, source_clips

    motions = spec_dict.get("motions", {})
    fractions = motions.get("split_fractions", {})
    fields = {f.name for f in dataclasses.fields(FileSource)}
    out = []
    for k, raw in enumerate(motions.get("sources", [])):
        if "files" not in raw:
            out.append({"source": k, "kind": "procedural", "licence": "procedural motions of this project",
                        "noncommercial": False, "weight": raw.get("weight", 1.0)})
            continue
        source = FileSource(**{key: value for key, value in raw.items() if key in fields})
        clips, noncommercial, origins = {}, {}, set()
        for split in SPLITS:
            rels = source_clips(source, split, fractions) if source.weight > 0 else ()
            clips[split] = len(rels)
            flags = [clip_licence(source, rel) for rel in rels]
            origins.update(origin for origin, _ in flags)
            noncommercial[split] = sum(nc for _, nc in flags)
        if noncommercial["train"]:
            raise ConfigError(f"dataset spec source {k} ({source.files}): {noncommercial['train']} clip(s) under a "
                              f"non-commercial licence in the train split; train only on commercially usable motions")
        out.append({"source": k, "kind": "files", "files": source.files, "licence": sorted(origins),
                    "noncommercial": any(noncommercial.values()), "clips": clips,
                    "noncommercial_clips": noncommercial, "weight": source.weight})
    return out


def dataset_record(args, manifest) -> dict:
    d = manifest.data
    return {"path": str(args.dataset.resolve()), "name": d["name"], "spec_hash": d["spec_hash"],
            "spec": d["spec"], "created_by": d.get("created_by"),
            "totals": {k: d["totals"][k] for k in ("sessions", "frames", "camera_frames", "duration_s", "bytes",
                                                    "failed_sessions", "per_split") if k in d["totals"]},
            "shards": [{"file": s["file"], "split": s["split"], "sha256": s["sha256"], "sessions": s["sessions"],
                        "frames": s["frames"]} for s in d["shards"]]}


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def save(args, trainer, manifest: dict) -> None:
    """The best weights so far (per network) into NAME.pt, then NAME.json, both atomically."""
    from estimator.robustcap.training import save_checkpoint
    from sim.atomic import write_text_atomic

    best = copy.deepcopy(trainer.model)
    for name, state in trainer.best_state.items():
        best.nets[name].load_state_dict(state)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    save_checkpoint(args.out, best, manifest)
    record = dict(manifest, weights={"file": args.out.name, "sha256": sha256_file(args.out),
                                     "bytes": args.out.stat().st_size})
    write_text_atomic(args.out.with_suffix(".json"), json.dumps(record, indent=2) + "\n")


def train(args) -> dict:
    import torch
    from tqdm import tqdm

    from estimator.robustcap.data import training_batches, validation_batches
    from estimator.robustcap.training import Trainer, net_losses, training_manifest

    start = time.perf_counter()
    torch.set_num_threads(args.threads)
    torch.use_deterministic_algorithms(True)
    base_model, base_manifest = load_base(args) if args.finetune is not None else (None, None)
    cfg = load_config(args, base_model)
    dataset = ensure_dataset(args)
    licences = source_licences(dataset.data["spec"])
    data_start = time.perf_counter()
    batches = training_batches(args.dataset, "train", cfg, seed=args.seed)
    val = validation_batches(args.dataset, cfg, args.val_windows)
    from estimator.robustcap.config import NETWORKS
    finetuned_from = None
    if base_model is not None:
        base_model, fresh = carry_over(base_model, cfg, args.networks or NETWORKS)
        finetuned_from = dict(base_record(args, base_manifest), fresh_networks=fresh)
    trainer = Trainer(cfg, model=base_model, networks=args.networks or NETWORKS)
    from sim.datasets.build import created_by

    who = created_by([sys.executable, *sys.argv])  # at the start: the commit the run was made from
    base = dict(variant=args.variant, seeds={"seed": args.seed, "config_seed": cfg.seed, "reader_seed": args.seed},
                threads=args.threads, licences=licences, validation={"split": "val", "windows": sum(
                    len(b["time_s"]) for b in val)}, steps_planned=cfg.train_steps,
                networks_trained=list(trainer.networks), finetuned_from=finetuned_from)
    dataset_info = dataset_record(args, dataset)
    log: list[dict] = []
    acc, n, frames = {}, 0, 0
    train_start = time.perf_counter()
    stopped = None
    bar = tqdm(total=cfg.train_steps, disable=args.quiet, unit="step", dynamic_ncols=True, file=sys.stderr)
    try:
        for step in range(1, cfg.train_steps + 1):
            window = next(batches)
            loss = trainer.train_step(window)
            frames += int(window["time_s"].numel())
            for k, v in loss.items():
                acc[k] = acc.get(k, 0.0) + v
            n += 1
            bar.update(1)
            bar.set_postfix({k: f"{v:.3g}" for k, v in net_losses(loss).items()}, refresh=False)
            over_time = args.time_limit_s is not None and time.perf_counter() - start > args.time_limit_s
            if step % cfg.val_every == 0 or step == cfg.train_steps or over_time:
                v = trainer.evaluate(val)
                elapsed = time.perf_counter() - train_start
                entry = {"step": step, "train": {k: a / n for k, a in acc.items()}, "val": v,
                         "improved": trainer.keep_best(v), "elapsed_s": round(elapsed, 2),
                         "frames_per_s": round(frames / max(elapsed, 1e-9), 1)}
                log.append(entry)
                acc, n = {}, 0
                bar.write(f"step {step} ({elapsed:.0f} s, {entry['frames_per_s']:.0f} frames/s): "
                          + "train " + " ".join(f"{k} {x:.4g}" for k, x in net_losses(entry["train"]).items())
                          + " | val " + " ".join(f"{k} {x:.4g}" for k, x in net_losses(v).items()), file=sys.stderr)
                done = step == cfg.train_steps or over_time
                if over_time and step < cfg.train_steps:
                    stopped = f"time limit of {args.time_limit_s} s reached after {step} steps"
                info = training_manifest(cfg, None, command=[sys.executable, *sys.argv], **base,
                                         complete=done, stopped=stopped, steps_done=step, log=log,
                                         best_val=trainer.best_val, final_train=log[-1]["train"],
                                         final_val=v, wall_s=round(time.perf_counter() - start, 2),
                                         data_setup_s=round(train_start - data_start, 2),
                                         train_s=round(elapsed, 2), frames_trained=frames,
                                         frames_per_s=entry["frames_per_s"])
                info["dataset_manifest"], info["created_by"] = dataset_info, who
                save(args, trainer, info)
                if done:
                    break
    finally:
        bar.close()
    trainer.load_best()
    return info


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    os.environ.setdefault("MUJOCO_GL", "egl")
    try:
        info = train(args)
    except TestbedError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"interrupted: the last checkpoint (best weights at the last validation) is {args.out}", file=sys.stderr)
        return EXIT_INTERRUPTED
    print(json.dumps({"out": str(args.out), "manifest": str(args.out.with_suffix(".json")),
                      "variant": info["variant"], "steps": info["steps_done"], "complete": info["complete"],
                      "stopped": info["stopped"], "wall_s": info["wall_s"], "frames_per_s": info["frames_per_s"],
                      "best_val": info["best_val"]}, indent=2))
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
