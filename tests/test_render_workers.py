"""The renderer inside torch DataLoader workers: pickles as parameters, one context each."""

import os
import pickle

import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset

from hmpo.camera import KINECT_V1_DEPTH_TO_COLOUR, UTKINECT_COLOUR, UTKINECT_DEPTH
from hmpo.renderers import RobotRenderer, TinyRendererReference, sample_arm_in_view
from hmpo.renderers.robot_adapter import default_robot
from hmpo.testing.images import synthetic_colour, synthetic_depth


class RenderedFrames(Dataset):
    """Synthetic frames, robot configurations rendered on demand (what the real Dataset does)."""

    def __init__(self, renderer: RobotRenderer, configs: np.ndarray) -> None:
        self.renderer = renderer
        self.configs = configs
        self.colour = synthetic_colour(UTKINECT_COLOUR)
        self.depth = synthetic_depth(UTKINECT_DEPTH)
        self.skeleton = np.array([[0.0, 0.1, 1.0], [0.1, 0.3, 2.5], [0.0, 0.0, 4.0]])

    def __len__(self) -> int:
        return len(self.configs)

    def __getitem__(self, i: int) -> dict:
        out = self.renderer.render_frame(
            self.configs[i],
            self.colour,
            self.depth,
            UTKINECT_COLOUR,
            UTKINECT_DEPTH,
            KINECT_V1_DEPTH_TO_COLOUR,
            skeleton=self.skeleton,
        )
        return {
            "colour": torch.from_numpy(out.colour),
            "depth": torch.from_numpy(out.depth),
            "occlusion_colour": torch.from_numpy(out.occlusion_colour),
            "occlusion_depth": torch.from_numpy(out.occlusion_depth),
            "link_id": torch.from_numpy(out.link_id),
            "joint_states": torch.from_numpy(out.joint_states),
            "pid": os.getpid(),
            "owner_pid": self.renderer._pid,
        }


def test_renderer_pickles_as_parameters_only():
    renderer = RobotRenderer(detail="low").warmup()
    blob = pickle.dumps(renderer)
    assert len(blob) < 1000  # no meshes, buffers or compiled code travel
    clone = pickle.loads(blob)
    assert clone._rasterizer is None and clone.detail == "low"
    q = sample_arm_in_view(renderer.robot, UTKINECT_COLOUR, 1, seed=2)[0]
    a = renderer.render_layer(q, UTKINECT_COLOUR)
    b = clone.render_layer(q, UTKINECT_COLOUR)
    assert np.array_equal(a.link_id, b.link_id) and np.array_equal(a.depth, b.depth)
    reference = TinyRendererReference()
    assert len(pickle.dumps(reference)) < 1000


def test_dataloader_workers_match_single_process():
    configs = sample_arm_in_view(default_robot(), UTKINECT_COLOUR, 6, seed=4)
    renderer = RobotRenderer()
    renderer.warmup()  # the parent's context exists before the workers fork
    dataset = RenderedFrames(renderer, configs)
    single = [dataset[i] for i in range(len(dataset))]
    loader = DataLoader(dataset, batch_size=None, num_workers=2, shuffle=False)
    pids = set()
    for i, item in enumerate(loader):
        pids.add(item["pid"])
        assert item["owner_pid"] == item["pid"] != os.getpid()  # rebuilt in the worker
        for key in ("colour", "depth", "occlusion_colour", "occlusion_depth", "link_id"):
            assert torch.equal(item[key], single[i][key]), key
        assert torch.equal(item["joint_states"], single[i]["joint_states"])
    assert len(pids) == 2
