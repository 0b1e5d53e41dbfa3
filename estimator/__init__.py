"""Estimators: consumers of a recording's causal stream (docs/ESTIMATORS.md).

    from estimator import make, names, run_estimator, check_estimator
    est = make("imu_segments")
    seq = run_estimator(est, recording)      # stacked estimates on the IMU clock
"""

from estimator.interface import CameraFrame, Diagnostics, Estimate, Estimator, ImuSample, RigInfo
from estimator.registry import make, names, register, unregister
from estimator.run import EstimateSequence, causal_steps, run_estimator
from estimator.check import EstimatorCheckError, check_estimator
from estimator import baselines  # noqa: F401  (registers the baselines)
from estimator import robustcap  # noqa: F401,E402  (registers robustcap and its variants)

__all__ = ["CameraFrame", "Diagnostics", "Estimate", "EstimateSequence", "Estimator", "EstimatorCheckError",
           "ImuSample", "RigInfo", "causal_steps", "check_estimator", "make", "names", "register",
           "run_estimator", "unregister"]
