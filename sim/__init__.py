"""Signal synthesis: the humanoid, motions, replay and the Recording it produces."""

import os

# dm_control picks a GL backend at import; these machines have no display, EGL renders off-screen.
os.environ.setdefault("MUJOCO_GL", "egl")
