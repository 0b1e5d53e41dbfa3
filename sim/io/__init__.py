"""Motion files: AMASS .npz and BVH (retargeted onto the SMPL skeleton)."""

from __future__ import annotations

from pathlib import Path

from sim.errors import MotionFileError
from sim.motion import Motion
from sim.skeleton import BodyShape


def load_motion(path: str | Path, shape: BodyShape | None = None, **options) -> Motion:
    """Load an AMASS `.npz` or a `.bvh` file (options go to the BVH retargeter: rig, units, up_axis)."""
    from sim.io.amass import load_amass
    from sim.io.retarget import load_bvh

    suffix = Path(path).suffix.lower()
    if suffix == ".npz":
        if options:
            raise MotionFileError(f"{path}: options {sorted(options)} apply to BVH files only")
        return load_amass(path, shape=shape)
    if suffix == ".bvh":
        return load_bvh(path, shape=shape, **options)
    raise MotionFileError(f"{path}: unknown motion file type '{suffix}' (expected .npz or .bvh)")
