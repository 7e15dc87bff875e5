"""The Fetch description: find it in rtb-data, merge arm and head URDFs, resolve mesh paths.

rtb-data 1.1.0 ships the Fetch as two URDFs that share base and torso: ``fetch.urdf`` (arm,
gripper, body parts) and ``fetch_camera.urdf`` (head pan/tilt and ``head_camera_link``). hmpo
uses one robot, the union of both. The two planar base joints (``base_joint1`` revolute,
``base_joint2`` prismatic, with their empty parent links ``base0``/``base1``) are dropped, which
is the same as holding them at zero: ``base_link`` becomes the root, so the robot's frame is the
``base_link`` frame and pybullet's ``useFixedBase`` pins exactly that frame.

Two texts of the merged URDF exist:

* the *canonical* text keeps ``package://`` URIs, so it is identical on every machine; its
  sha256 is :attr:`FetchDescription.description_hash` (what manifests record);
* the *resolved* text has absolute mesh paths (pybullet cannot resolve ``package://``); it is
  written to ``<cache>/robot/fetch-<sha256(resolved)[:16]>/fetch.urdf``.
"""

from __future__ import annotations

import importlib.util
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from hmpo.atomic import atomic_write_bytes

from .cache import cache_root, sha256_bytes
from .transforms import make_transform

ARM_URDF = "fetch_description/robots/fetch.urdf"
HEAD_URDF = "fetch_description/robots/fetch_camera.urdf"
# Planar base joints and the empty links above base_link: held at zero by removing them.
DROPPED_LINKS = ("base0", "base1")
DROPPED_JOINTS = ("base_joint1", "base_joint2")
MERGE_COMMENT = (
    " hmpo merged Fetch: rtb-data 1.1.0 fetch.urdf + fetch_camera.urdf (head);"
    " base_joint1/base_joint2 and links base0/base1 removed, base_link is the root. "
)


def rtbdata_xacro_dir() -> Path:
    """The ``rtbdata/xacro`` folder of the installed rtb-data wheel (the ROS package root)."""
    spec = importlib.util.find_spec("rtbdata")
    if spec is None or not spec.submodule_search_locations:
        raise ModuleNotFoundError("rtb-data==1.1.0 is required for the Fetch description")
    root = Path(next(iter(spec.submodule_search_locations))) / "xacro"
    if not (root / ARM_URDF).is_file() or not (root / HEAD_URDF).is_file():
        raise FileNotFoundError(
            f"Fetch URDFs not found under {root}; rtb-data 1.1.0 is needed (2.x dropped Fetch)"
        )
    return root


def resolve_package_uri(uri: str, package_root: str | os.PathLike[str] | None = None) -> str:
    """Map ``package://<pkg>/<rest>`` to ``<package_root>/<pkg>/<rest>``; other paths unchanged."""
    if not uri.startswith("package://"):
        return uri
    root = Path(package_root) if package_root is not None else rtbdata_xacro_dir()
    return str(root / uri[len("package://") :])


@dataclass(frozen=True)
class Geometry:
    """One ``<visual>`` or ``<collision>`` mesh of a link."""

    uri: str
    filename: str
    origin: np.ndarray
    scale: tuple[float, float, float]
    rgba: tuple[float, float, float, float] | None = None


@dataclass(frozen=True)
class Link:
    """A URDF link with its mesh geometry (the Fetch only uses meshes)."""

    name: str
    visuals: tuple[Geometry, ...]
    collisions: tuple[Geometry, ...]


@dataclass(frozen=True)
class Joint:
    """A URDF joint; ``lower``/``upper`` are None where the URDF gives none (continuous)."""

    name: str
    type: str
    parent: str
    child: str
    origin: np.ndarray
    axis: np.ndarray
    lower: float | None
    upper: float | None
    velocity: float | None
    effort: float | None


def _floats(text: str | None, default: tuple[float, ...]) -> tuple[float, ...]:
    if text is None:
        return default
    return tuple(float(v) for v in text.split())


def _origin(el: ET.Element | None) -> np.ndarray:
    if el is None:
        return np.eye(4)
    return make_transform(
        _floats(el.get("xyz"), (0.0, 0.0, 0.0)), _floats(el.get("rpy"), (0.0, 0.0, 0.0))
    )


def _geometry(el: ET.Element, package_root: Path, visual: bool) -> Geometry:
    mesh = el.find("geometry/mesh")
    if mesh is None:
        raise NotImplementedError("only <mesh> geometry is supported (all the Fetch uses)")
    uri = mesh.get("filename", "")
    rgba = None
    if visual:
        color = el.find("material/color")
        if color is not None and color.get("rgba"):
            rgba = tuple(float(v) for v in color.get("rgba", "").split())
    return Geometry(
        uri=uri,
        filename=resolve_package_uri(uri, package_root),
        origin=_origin(el.find("origin")),
        scale=_floats(mesh.get("scale"), (1.0, 1.0, 1.0)),  # type: ignore[arg-type]
        rgba=rgba,  # type: ignore[arg-type]
    )


def _same_element(a: ET.Element, b: ET.Element) -> bool:
    def canon(e: ET.Element) -> str:
        e = ET.fromstring(ET.tostring(e))
        for sub in e.iter():
            sub.text = (sub.text or "").strip() or None
            sub.tail = None
        return ET.tostring(e, encoding="unicode")

    return canon(a) == canon(b)


def merge_urdfs(arm_text: str, head_text: str) -> str:
    """Union of the two Fetch URDFs as canonical text (``package://`` URIs kept).

    Elements present in both files must be identical (they are in rtb-data 1.1.0); a
    difference would mean the two halves disagree about base or torso, so it is an error.
    """
    arm = ET.fromstring(arm_text)
    head = ET.fromstring(head_text)
    merged = ET.Element("robot", {"name": arm.get("name", "fetch")})
    merged.append(ET.Comment(MERGE_COMMENT))
    seen: dict[tuple[str, str], ET.Element] = {}
    for src in (arm, head):
        for el in src:
            if el.tag not in ("link", "joint", "material"):
                continue
            name = el.get("name", "")
            if name in (DROPPED_LINKS if el.tag == "link" else DROPPED_JOINTS):
                continue
            key = (el.tag, name)
            if key in seen:
                if not _same_element(seen[key], el):
                    raise ValueError(f"fetch URDFs disagree about {el.tag} {name!r}")
                continue
            seen[key] = el
            merged.append(ET.fromstring(ET.tostring(el)))
    for el in merged.iter():
        el.tail = None
        if el.text is not None and not el.text.strip():
            el.text = None
    ET.indent(merged, space="  ")
    return ET.tostring(merged, encoding="unicode") + "\n"


def resolve_urdf_text(text: str, package_root: str | os.PathLike[str]) -> str:
    """Rewrite every ``package://`` mesh URI to an absolute path (pybullet needs real paths)."""
    root = ET.fromstring(text)
    for mesh in root.iter("mesh"):
        mesh.set("filename", resolve_package_uri(mesh.get("filename", ""), package_root))
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="unicode") + "\n"


class FetchDescription:
    """The merged Fetch description: parsed links and joints plus both URDF texts.

    Links are ordered depth-first from ``base_link``, children in document order, so a parent
    always comes before its children (what a forward-kinematics pass needs).
    """

    def __init__(self, package_root: str | os.PathLike[str] | None = None) -> None:
        self.package_root = Path(package_root) if package_root else rtbdata_xacro_dir()
        arm_text = (self.package_root / ARM_URDF).read_text()
        head_text = (self.package_root / HEAD_URDF).read_text()
        self.canonical_urdf: str = merge_urdfs(arm_text, head_text)
        self.resolved_urdf: str = resolve_urdf_text(self.canonical_urdf, self.package_root)
        self.description_hash: str = sha256_bytes(self.canonical_urdf.encode())
        self._parse(ET.fromstring(self.canonical_urdf))

    def _parse(self, root: ET.Element) -> None:
        links: dict[str, Link] = {}
        for el in root.findall("link"):
            links[el.get("name", "")] = Link(
                name=el.get("name", ""),
                visuals=tuple(_geometry(v, self.package_root, True) for v in el.findall("visual")),
                collisions=tuple(
                    _geometry(c, self.package_root, False) for c in el.findall("collision")
                ),
            )
        joints: dict[str, Joint] = {}
        for el in root.findall("joint"):
            lim = el.find("limit")

            def lim_get(key: str, lim: ET.Element | None = lim) -> float | None:
                return None if lim is None or lim.get(key) is None else float(lim.get(key, ""))

            jtype = el.get("type", "fixed")
            joints[el.get("name", "")] = Joint(
                name=el.get("name", ""),
                type=jtype,
                parent=el.find("parent").get("link", ""),  # type: ignore[union-attr]
                child=el.find("child").get("link", ""),  # type: ignore[union-attr]
                origin=_origin(el.find("origin")),
                axis=np.array(
                    _floats(getattr(el.find("axis"), "attrib", {}).get("xyz"), (1, 0, 0))
                ),
                lower=None if jtype == "continuous" else lim_get("lower"),
                upper=None if jtype == "continuous" else lim_get("upper"),
                velocity=lim_get("velocity"),
                effort=lim_get("effort"),
            )
        children = {j.child for j in joints.values()}
        roots = [n for n in links if n not in children]
        if len(roots) != 1:
            raise ValueError(f"merged Fetch must have one root link, found {roots}")
        self.root: str = roots[0]
        order: list[str] = []
        stack = [self.root]
        while stack:
            name = stack.pop()
            order.append(name)
            kids = [j.child for j in joints.values() if j.parent == name]
            stack.extend(reversed(kids))
        if len(order) != len(links):
            raise ValueError("merged Fetch has links not connected to the root")
        self.links: dict[str, Link] = {n: links[n] for n in order}
        self.joints: dict[str, Joint] = joints
        self.parent_joint: dict[str, Joint] = {j.child: j for j in joints.values()}

    @cached_property
    def urdf_dir_name(self) -> str:
        """Content-addressed folder name for the resolved URDF."""
        return "fetch-" + sha256_bytes(self.resolved_urdf.encode())[:16]

    def write_urdf(self, cache_dir: str | os.PathLike[str] | None = None) -> Path:
        """Write the resolved URDF into the cache (once) and return its path."""
        path = cache_root(cache_dir) / "robot" / self.urdf_dir_name / "fetch.urdf"
        data = self.resolved_urdf.encode()
        if not path.is_file() or path.read_bytes() != data:
            atomic_write_bytes(path, data)
        return path
