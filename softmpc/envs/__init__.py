"""Gymnasium environments of the soft arm (layer 7, beside the studies and the bench).

``import softmpc.envs`` registers

- ``softmpc/SoftArm-v0``: :class:`~softmpc.envs.soft_arm.SoftArmEnv`, bending angles
  tracking a target (or a reference q_d(t));
- ``softmpc/SoftArmReach-v0``: :class:`~softmpc.envs.reach.SoftArmReachEnv`, the tip
  reaching a point;

each with a vector entry point, ``gymnasium.make_vec(id, num_envs=N,
vectorization_mode="vector_entry_point")``: N envs stepped together by the compiled core
(:class:`~softmpc.envs.vector.SoftArmVectorEnv`);

so ``gymnasium.make("softmpc/SoftArm-v0", arm="models/pneumatic_finger.toml")`` builds one
from any arm file. It needs gymnasium (``pip install 'softmpc[gym]'``); ``import softmpc``
does not import it.
"""

from __future__ import annotations

from softmpc.errors import MissingDependencyError

try:
    import gymnasium
except ImportError as exc:
    raise MissingDependencyError(
        "the Gymnasium environments need gymnasium: pip install 'softmpc[gym]'"
    ) from exc

from softmpc.envs.reach import SoftArmReachEnv
from softmpc.envs.soft_arm import SoftArmEnv

__all__ = ["ENVIRONMENTS", "VECTOR_ENVIRONMENTS", "SoftArmEnv", "SoftArmReachEnv"]

ENVIRONMENTS = {
    "softmpc/SoftArm-v0": "softmpc.envs.soft_arm:SoftArmEnv",
    "softmpc/SoftArmReach-v0": "softmpc.envs.reach:SoftArmReachEnv",
}
"""Registered id -> entry point."""

VECTOR_ENVIRONMENTS = {
    "softmpc/SoftArm-v0": "softmpc.envs.vector:SoftArmVectorEnv",
    "softmpc/SoftArmReach-v0": "softmpc.envs.vector:SoftArmReachVectorEnv",
}
"""Registered id -> vector entry point (``gymnasium.make_vec(id, num_envs=N,
vectorization_mode="vector_entry_point")``: :mod:`softmpc.envs.vector`)."""

for _id, _entry in ENVIRONMENTS.items():
    if _id not in gymnasium.registry:
        gymnasium.register(id=_id, entry_point=_entry, vector_entry_point=VECTOR_ENVIRONMENTS[_id])
