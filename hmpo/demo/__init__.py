"""The embedded demo dataset: a person going about a room -> 25-joint skeletons -> rendered frames.

``build_demo_dataset(root)`` (or ``hmpo demo-data``) writes a small
Watch-n-Patch-layout dataset that ``hmpo.loaders.get_reader("demo", root)`` reads.
One module per step: :mod:`~hmpo.demo.mocap` (clips and forward kinematics),
:mod:`~hmpo.demo.retarget` (humanoid links -> Kinect v2 joints),
:mod:`~hmpo.demo.body` (procedural poses: arm IK, folding legs),
:mod:`~hmpo.demo.activities` (scripted activities at places),
:mod:`~hmpo.demo.choreography` (walks and activities chained into takes),
:mod:`~hmpo.demo.scene` (room, places, camera, the two stages and the view rule),
:mod:`~hmpo.demo.sensor` (Kinect tracking noise on the skeletons),
:mod:`~hmpo.demo.render`
(colour and depth frames) and :mod:`~hmpo.demo.build` (the dataset).

The walk clip and the humanoid model are DeepMimic's, shipped in
pybullet_data under the zlib licence (``LICENSE-DeepMimic.txt``).
"""

from __future__ import annotations

__all__ = ["build_demo_dataset"]


def __getattr__(name: str):
    # Lazy, so that importing hmpo.demo does not load pybullet.
    if name == "build_demo_dataset":
        from hmpo.demo.build import build_demo_dataset

        return build_demo_dataset
    raise AttributeError(name)
