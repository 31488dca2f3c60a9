"""The paper's prescriptive baseline: LIPM foot-placement MPC + task-space QP (CPU, MuJoCo)."""

from mjx_walk.baseline.agent import LipmAgent, LipmConfig
from mjx_walk.baseline.lipm import MPCConfig
from mjx_walk.baseline.tsc import TSCConfig

__all__ = ["LipmAgent", "LipmConfig", "MPCConfig", "TSCConfig"]
