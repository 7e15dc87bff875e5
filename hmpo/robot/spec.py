"""Robot specs: the small TOML file that turns a URDF (or xacro) description into hmpo's robot.

A spec names the description and says what hmpo needs that a URDF does not: which frame is the
dataset camera, which joints make the joint vector ``q`` and which of them the planner moves,
the values of every other joint, the links whose boxes the planner and the occlusion cost use,
and the render mesh detail. ``docs/robots.md`` documents every field; the built-in specs
(``fetch``, ``pr2``, ``panda``) live in ``hmpo/robot/specs/``.

This module reads and checks the file's *structure* (types, unknown keys, required fields); the
checks against the description (does the camera link exist, is the chain a chain) are made
when the model is built (:class:`hmpo.robot.kinematics.RobotModel`), and fail the same way: a
:class:`SpecError` naming the spec file and the field.
"""

from __future__ import annotations

import fnmatch
import os
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib  # type: ignore[no-redef]

BUILTIN_ROBOTS: tuple[str, ...] = ("fetch", "pr2", "panda")
CAMERA_AXES = ("optical", "body")
RENDER_DETAILS = ("low", "fine", "full")
_NAME = re.compile(r"^[a-z0-9][a-z0-9_-]*$")


class SpecError(ValueError):
    """A robot spec that cannot be used; the message starts ``<spec file>: <field>: ``."""

    def __init__(self, source: str, field_name: str, message: str) -> None:
        super().__init__(f"{source}: {field_name}: {message}")
        self.source = source
        self.field = field_name


@dataclass(frozen=True)
class CameraMount:
    """A camera fixed to the robot's root link: its position and either the roll-pitch-yaw of
    its frame or a point it looks at (``up`` the root frame's +z), in the root frame."""

    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float] | None = None
    look_at: tuple[float, float, float] | None = None


@dataclass(frozen=True)
class RobotSpec:
    """A parsed robot spec (see ``docs/robots.md`` for each field's meaning)."""

    name: str
    source: str  # the spec file as named in messages
    folder: Path | None  # relative description paths resolve against it (None: built in)
    files: tuple[str, ...]
    package_root: str | None  # None: rtb-data 1.1.0's rtbdata/xacro folder
    root: str | None
    note: str | None
    camera_link: str | None
    camera_mount: CameraMount | None
    camera_axes: str
    camera_streams: dict[str, tuple[float, float, float]]
    moving: tuple[str, ...]
    chain: tuple[str, ...]
    held: dict[str, float]  # joint name or glob pattern -> value
    default: dict[str, float]
    continuous_bound: float
    planner_links: tuple[str, ...]
    end_effector: str
    render_detail: str
    # Pairs of link names or glob patterns (a planner link, another link) whose boxes the
    # planner lets touch, as a MoveIt SRDF's disable_collisions.
    allowed_contacts: tuple[tuple[str, str], ...] = ()
    # The clustering cell of the "fine" render meshes (m); None: the renderer's default.
    render_cell_m: float | None = None
    text: str = field(repr=False, default="")  # the file's bytes as text (hashed into info)

    def error(self, field_name: str, message: str) -> SpecError:
        """A :class:`SpecError` for ``field_name`` of this spec."""
        return SpecError(self.source, field_name, message)

    def contact_allowed(
        self, link: str, other: str, pairs: Sequence[tuple[str, str]] | None = None
    ) -> bool:
        """Whether ``links.allowed_contacts`` (or its subset ``pairs``) lets the two links
        touch, in either order."""
        match = fnmatch.fnmatchcase
        return any(
            (match(link, a) and match(other, b)) or (match(link, b) and match(other, a))
            for a, b in (self.allowed_contacts if pairs is None else pairs)
        )

    def held_value(self, joint: str) -> tuple[float, str] | None:
        """(value, the key that matched) for a joint the spec holds, exact names first."""
        if joint in self.held:
            return self.held[joint], joint
        for pattern, value in self.held.items():
            if fnmatch.fnmatchcase(joint, pattern):
                return value, pattern
        return None


_ALLOWED: dict[str, tuple[str, ...]] = {
    "": ("name", "description", "camera", "joints", "links", "render"),
    "description": ("files", "package_root", "root", "note"),
    "camera": ("link", "mount", "axes", "streams"),
    "camera.mount": ("xyz", "rpy", "look_at"),
    "joints": ("moving", "chain", "held", "default", "continuous_bound"),
    "links": ("planner", "end_effector", "allowed_contacts"),
    "render": ("detail", "cell_m"),
}


def _table(data: Any, key: str, source: str) -> dict:
    if not isinstance(data, dict):
        raise SpecError(source, key, f"must be a table, not {type(data).__name__}")
    unknown = sorted(set(data) - set(_ALLOWED[key]))
    if unknown:
        where = f"{key}.{unknown[0]}" if key else unknown[0]
        raise SpecError(source, where, f"unknown field (allowed: {', '.join(_ALLOWED[key])})")
    return data


def _need(table: dict, key: str, prefix: str, source: str) -> Any:
    if key not in table:
        raise SpecError(source, f"{prefix}.{key}" if prefix else key, "missing")
    return table[key]


def _names(value: Any, where: str, source: str, allow_empty: bool = False) -> tuple[str, ...]:
    if not isinstance(value, list) or not all(isinstance(v, str) and v for v in value):
        raise SpecError(source, where, "must be a list of names")
    if not value and not allow_empty:
        raise SpecError(source, where, "must not be empty")
    dupes = sorted({v for v in value if value.count(v) > 1})
    if dupes:
        raise SpecError(source, where, f"lists {dupes[0]!r} twice")
    return tuple(value)


def _number(value: Any, where: str, source: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise SpecError(source, where, f"must be a number, not {value!r}")
    return float(value)


def _vector(value: Any, where: str, source: str) -> tuple[float, float, float]:
    if not isinstance(value, list) or len(value) != 3:
        raise SpecError(source, where, f"must be three numbers, not {value!r}")
    x, y, z = (_number(v, where, source) for v in value)
    return (x, y, z)


def _values(value: Any, where: str, source: str) -> dict[str, float]:
    if not isinstance(value, dict):
        raise SpecError(source, where, "must be a table of joint = value")
    return {str(k): _number(v, f"{where}.{k}", source) for k, v in value.items()}


def parse_spec(text: str, source: str, folder: Path | None = None) -> RobotSpec:
    """Parse and structurally check a spec's TOML ``text``; ``source`` names it in errors."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SpecError(source, "(file)", f"not valid TOML: {exc}") from None
    top = _table(data, "", source)
    name = _need(top, "name", "", source)
    if not isinstance(name, str) or not _NAME.match(name):
        raise SpecError(source, "name", f"must be lower-case letters, digits, - or _, not {name!r}")

    desc = _table(_need(top, "description", "", source), "description", source)
    files = _names(_need(desc, "files", "description", source), "description.files", source)
    package_root = desc.get("package_root")
    if package_root is not None and not isinstance(package_root, str):
        raise SpecError(source, "description.package_root", "must be a path")
    root = desc.get("root")
    note = desc.get("note")
    for key, value in (("root", root), ("note", note)):
        if value is not None and not isinstance(value, str):
            raise SpecError(source, f"description.{key}", "must be a string")

    cam = _table(_need(top, "camera", "", source), "camera", source)
    link, mount_data = cam.get("link"), cam.get("mount")
    if (link is None) == (mount_data is None):
        raise SpecError(
            source, "camera", "give exactly one of camera.link (a link on the robot) or "
            "camera.mount (a camera fixed relative to the root link)",
        )  # fmt: skip
    if link is not None and (not isinstance(link, str) or not link):
        raise SpecError(source, "camera.link", "must be a link name")
    mount = None
    if mount_data is not None:
        m = _table(mount_data, "camera.mount", source)
        xyz = _vector(_need(m, "xyz", "camera.mount", source), "camera.mount.xyz", source)
        rpy = m.get("rpy")
        look_at = m.get("look_at")
        if (rpy is None) == (look_at is None):
            raise SpecError(source, "camera.mount", "give exactly one of rpy or look_at")
        mount = CameraMount(
            xyz,
            None if rpy is None else _vector(rpy, "camera.mount.rpy", source),
            None if look_at is None else _vector(look_at, "camera.mount.look_at", source),
        )
        if mount.look_at is not None and mount.look_at == mount.xyz:
            raise SpecError(source, "camera.mount.look_at", "is the camera's own position")
    axes = cam.get("axes", "optical")
    if axes not in CAMERA_AXES:
        raise SpecError(source, "camera.axes", f"must be one of {CAMERA_AXES}, not {axes!r}")
    streams_data = cam.get("streams", {"link": [0.0, 0.0, 0.0]})
    if not isinstance(streams_data, dict) or "link" not in streams_data:
        raise SpecError(source, "camera.streams", "must be a table with at least 'link'")
    streams = {str(k): _vector(v, f"camera.streams.{k}", source) for k, v in streams_data.items()}

    joints = _table(_need(top, "joints", "", source), "joints", source)
    moving = _names(_need(joints, "moving", "joints", source), "joints.moving", source)
    chain = _names(_need(joints, "chain", "joints", source), "joints.chain", source)
    held = _values(joints.get("held", {}), "joints.held", source)
    default = _values(joints.get("default", {}), "joints.default", source)
    bound = _number(joints.get("continuous_bound", 3.141592653589793), "joints.continuous_bound",
                    source)  # fmt: skip
    if not bound > 0:
        raise SpecError(source, "joints.continuous_bound", "must be positive")

    links = _table(_need(top, "links", "", source), "links", source)
    planner = _names(_need(links, "planner", "links", source), "links.planner", source)
    end_effector = _need(links, "end_effector", "links", source)
    if not isinstance(end_effector, str) or not end_effector:
        raise SpecError(source, "links.end_effector", "must be a link name")
    contacts = links.get("allowed_contacts", [])
    if not isinstance(contacts, list) or not all(
        isinstance(p, list) and len(p) == 2 and all(isinstance(n, str) and n for n in p)
        for p in contacts
    ):
        raise SpecError(
            source, "links.allowed_contacts", "must be a list of [link, link] pairs (names or "
            "glob patterns such as 'l_*')",
        )  # fmt: skip

    render = _table(top.get("render", {}), "render", source)
    detail = render.get("detail", "fine")
    if detail not in RENDER_DETAILS:
        raise SpecError(source, "render.detail", f"must be one of {RENDER_DETAILS}")
    cell_m = render.get("cell_m")
    if cell_m is not None:
        cell_m = _number(cell_m, "render.cell_m", source)
        if not 0 < cell_m <= 0.05:
            raise SpecError(source, "render.cell_m", "must be a length in (0, 0.05] m")

    return RobotSpec(
        name=name, source=source, folder=folder, files=files, package_root=package_root,
        root=root, note=note, camera_link=link, camera_mount=mount, camera_axes=axes,
        camera_streams=streams, moving=moving, chain=chain, held=held, default=default,
        continuous_bound=bound, planner_links=planner, end_effector=end_effector,
        allowed_contacts=tuple((a, b) for a, b in contacts), render_detail=detail,
        render_cell_m=cell_m, text=text,
    )  # fmt: skip


def builtin_spec_text(name: str) -> str:
    """The TOML text of a built-in spec (``fetch``, ``pr2``, ``panda``)."""
    return resources.files("hmpo.robot").joinpath("specs", f"{name}.toml").read_text()


def load_spec(name_or_path: str | os.PathLike[str]) -> RobotSpec:
    """A built-in spec by name, or a spec file by path (``robots/mine.toml``)."""
    text_name = os.fspath(name_or_path)
    if text_name in BUILTIN_ROBOTS:
        return parse_spec(builtin_spec_text(text_name), f"hmpo/robot/specs/{text_name}.toml")
    path = Path(text_name)
    if path.suffix != ".toml":
        raise SpecError(
            text_name, "(robot)",
            f"not a built-in robot ({', '.join(BUILTIN_ROBOTS)}) nor a .toml spec file",
        )  # fmt: skip
    try:
        text = path.read_text()
    except OSError as exc:
        raise SpecError(text_name, "(file)", f"cannot read: {exc.strerror or exc}") from None
    return parse_spec(text, text_name, path.resolve().parent)
