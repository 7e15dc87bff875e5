"""The embedded demo dataset: DeepMimic clips -> 25-joint skeletons -> a person rendered in a room.

``build_demo_dataset(root)`` (or ``hmpo demo-data``) writes a small
Watch-n-Patch-layout dataset that ``loaders.get_reader("demo", root)`` reads.
One module per step: :mod:`~hmpo.demo.mocap` (clips and forward kinematics),
:mod:`~hmpo.demo.retarget` (humanoid links -> Kinect v2 joints),
:mod:`~hmpo.demo.choreography` (clips chained into takes),
:mod:`~hmpo.demo.scene` (room, camera, the two stages and the view rule),
:mod:`~hmpo.demo.render`
(colour and depth frames) and :mod:`~hmpo.demo.build` (the dataset).

The motion clips and the humanoid model are DeepMimic's, shipped in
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
