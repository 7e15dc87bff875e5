"""The pipeline's stages, in order."""

from __future__ import annotations

from functools import cache

from hmpo.pipeline.stages import Stage

STAGE_ORDER = ("index", "robot", "occlusion", "folds")


@cache
def get_stage(name: str) -> Stage:
    """The stage object called ``name`` (imports its module on first use)."""
    if name == "index":
        from hmpo.pipeline.stage_index import IndexStage

        return IndexStage()
    if name == "robot":
        from hmpo.pipeline.stage_robot import RobotStage

        return RobotStage()
    if name == "occlusion":
        from hmpo.pipeline.stage_occlusion import OcclusionStage

        return OcclusionStage()
    if name == "folds":
        from hmpo.pipeline.stage_folds import FoldsStage

        return FoldsStage()
    raise KeyError(f"unknown stage {name!r}; known: {STAGE_ORDER}")
