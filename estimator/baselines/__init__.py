"""Non-learned baselines (floors for the tables of later issues); importing registers them."""

from estimator.baselines.imu_segments import ImuSegments

__all__ = ["ImuSegments"]
