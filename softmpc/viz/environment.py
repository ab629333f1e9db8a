"""The obstacles of a run among obstacles and its contact forces, in the meshcat scene.

What is drawn (under the scene's root, in the arm's frame: x right, y up, so the root's
transform turns it like the arm):

- each obstacle of ``result.contacts.environment`` in a neutral translucent grey
  (:data:`OBSTACLE_COLOR`, :data:`OBSTACLE_OPACITY`), fixed unless a free object: a
  :class:`~softmpc.model.contact.shapes.Plane` as a thin slab on its solid side, sized
  from the scene's framing (it is infinite): :data:`SLAB_WIDTH` views long along the
  arm's plane, :data:`SLAB_DEPTH` of a view across it (the camera sees the arm's plane
  face on, so a wall or a floor is seen nearly edge on, as a band this deep in
  perspective); a Sphere; a Cylinder (an infinite one as one :data:`SLAB_WIDTH` views
  long); a Box with its rotation; the last ``n_moving`` items are free objects' shapes
  where they started, which move with the poses of the run: a planar world's (x, y, θ),
  centre (x, y) with its start's z, rotation R_z(θ) R_0; a spatial world's (x, y, z and
  the quaternion of R), centre x, rotation R (:meth:`ContactDrawing.object_poses`);
- each contact pair's force on the arm as an arrow (a cylinder shaft and a cone head, in
  :data:`FORCE_COLOR`) along the force with its head at the contact point (the obstacle
  pushing the arm there; the tail lies in the translucent obstacle, not hidden in the
  arm's tube), of length eq. (A1); hidden where the pair is not in contact:

      L = FORCE_SCALE · min(|f|, FORCE_CLIP),   tail = x − L f/|f|              (A1)

An arrow is a unit arrow along its node's +y ending at the node's origin (shaft from −1
to −(1 − :data:`HEAD_FRACTION`), head from there to 0) whose node's transform scales y by
L: one transform (and a visibility) per arrow and frame.

The constants and :func:`arrow_length` are shared with the matplotlib frames
(:mod:`softmpc.viz.frames`), so both renderers draw the same arrows; meshcat is imported
only by what sends meshcat objects.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from softmpc.errors import SoftMPCTypeError
from softmpc.model.contact.free_body import quaternion_to_matrix
from softmpc.model.contact.shapes import (
    Box,
    Cylinder,
    Plane,
    Sphere,
    placement,
    rotation_about,
)

__all__ = [
    "FORCE_CLIP",
    "FORCE_COLOR",
    "FORCE_SCALE",
    "HEAD_FRACTION",
    "OBSTACLE_COLOR",
    "OBSTACLE_OPACITY",
    "SLAB_DEPTH",
    "SLAB_WIDTH",
    "ContactDrawing",
    "arrow_length",
    "check_obstacles",
    "force_legend",
    "stretched",
]

OBSTACLE_COLOR = 0xA8A8A8
"""The obstacles' colour (neutral grey, RGB 168/168/168)."""

OBSTACLE_OPACITY = 0.45
"""Opacity of the obstacles, so the arm and the arrows show through them."""

FORCE_COLOR = 0x00C853
"""The contact force arrows' colour (green, RGB 0/200/83): distinct from the arm's orange,
the ghost's pale blue and the trace's yellow."""

FORCE_SCALE = 0.1
"""Length of a force arrow per newton of force [m/N] (eq. (A1))."""

FORCE_CLIP = 1.5
"""Forces above this are drawn at its length [N] (eq. (A1)): 0.15 m at :data:`FORCE_SCALE`."""

HEAD_FRACTION = 0.3
"""The arrow's head, as a fraction of its length."""

SLAB_WIDTH = 3.0
"""Extent of a plane's slab (and of an infinite cylinder) along the arm's plane, in views."""

SLAB_DEPTH = 0.25
"""Extent of a plane's slab across the arm's plane (along its z), in views."""

_SLAB_THICKNESS = 0.04  # a plane's slab is this thick (into the solid), in views
_MIN_LENGTH = 1e-6  # [m] a hidden arrow's length: three.js cannot decompose a zero scale
_Y = np.array([0.0, 1.0, 0.0])


def arrow_length(force: np.ndarray) -> np.ndarray:
    """Eq. (A1): the drawn length of force arrows, shape (...), [m], of forces (..., 3) [N]."""
    out: np.ndarray = FORCE_SCALE * np.minimum(np.linalg.norm(force, axis=-1), FORCE_CLIP)
    return out


def check_obstacles(environment: Any, name: str) -> tuple[Any, ...]:
    """``environment`` as a tuple of fixed obstacles.

    Raises:
        SoftMPCTypeError: it is not a sequence, or an item is not a Plane, Sphere,
            Cylinder or Box (named as ``name[j]``).
    """
    if isinstance(environment, str) or not hasattr(environment, "__iter__"):
        raise SoftMPCTypeError(
            f"{name} must be a sequence of obstacles, got {type(environment).__name__}"
        )
    items = tuple(environment)
    for j, item in enumerate(items):
        if not isinstance(item, Plane | Sphere | Cylinder | Box):
            raise SoftMPCTypeError(
                f"{name}[{j}] must be a Plane, Sphere, Cylinder or Box, got {type(item).__name__}"
            )
    return items


def force_legend() -> str:
    """The arrows' scale in words, for a legend."""
    return f"contact force on the arm: {FORCE_SCALE * 100:g} cm per N (clipped at {FORCE_CLIP:g} N)"


def _pose(rotation: np.ndarray, position: np.ndarray) -> np.ndarray:
    pose = np.eye(4)
    pose[:3, :3] = rotation
    pose[:3, 3] = position
    return pose


def _turn_y_to(direction: np.ndarray) -> np.ndarray:
    """The shortest rotation that turns +y onto the unit vector ``direction``."""
    axis = np.cross(_Y, direction)
    s, c = float(np.linalg.norm(axis)), float(direction @ _Y)
    if s < 1e-12:
        return np.eye(3) if c > 0.0 else np.diag([-1.0, -1.0, 1.0])
    return rotation_about(axis, math.atan2(s, c))


def _plane_axes(normal: np.ndarray) -> np.ndarray:
    """Axes (u, w, n) of a plane's slab: u in the arm's plane, w across it, n the normal."""
    u = np.cross([0.0, 0.0, 1.0], normal)
    if np.linalg.norm(u) < 1e-9:  # the plane is parallel to the arm's plane
        u = np.array([1.0, 0.0, 0.0])
    u /= np.linalg.norm(u)
    return np.column_stack((u, np.cross(normal, u), normal))


def _obstacle(item: Any, centre: np.ndarray, view: float) -> tuple[Any, np.ndarray]:
    """(meshcat geometry, 4x4 pose in the arm's frame) of one obstacle, for a view of
    ``view`` [m] across centred at ``centre`` (3,) [m]."""
    import meshcat.geometry as mg

    if isinstance(item, Plane):
        normal, point = np.array(item.normal), np.array(item.point)
        foot = centre - ((centre - point) @ normal) * normal
        thickness = _SLAB_THICKNESS * view
        slab = mg.Box([SLAB_WIDTH * view, SLAB_DEPTH * view, thickness])
        return slab, _pose(_plane_axes(normal), foot - 0.5 * thickness * normal)
    if isinstance(item, Sphere):
        return mg.Sphere(item.radius), _pose(np.eye(3), item.position)
    if isinstance(item, Cylinder):
        axis = np.array(item.axis)
        middle = item.position
        length = item.length
        if length is None:  # the stretch of the infinite axis nearest the view
            middle = middle + ((centre - middle) @ axis) * axis
            length = SLAB_WIDTH * view
        # meshcat's cylinder lies along its +y; the shape's frame has the axis as z.
        turn = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # y -> z
        return mg.Cylinder(length, item.radius), _pose(item.rotation @ turn, middle)
    return mg.Box([2.0 * h for h in item.half_extents]), _pose(item.axes, item.position)


class ContactDrawing:
    """The obstacles and the force arrows of one scene, under its root.

    Args:
        root: the meshcat path the scene hangs under (its transform turns the arm's frame).
        environment: the obstacles (Plane, Sphere, Cylinder, Box), the last ``n_moving``
            of them free objects' shapes where they started.
        n_pairs: the contact pairs k, one arrow each.
        radius: the arm's largest tube radius [m], which sizes the arrows' thickness.
        n_moving: how many of the last items of ``environment`` move (free objects).

    Raises:
        SoftMPCTypeError: an item of ``environment`` is not one of the four obstacles.
    """

    def __init__(
        self,
        root: str,
        environment: tuple[Any, ...],
        n_pairs: int,
        radius: float,
        n_moving: int = 0,
    ) -> None:
        self.root = root
        self.environment = check_obstacles(environment, "environment")
        self.n_moving = int(n_moving)
        self.n_pairs = int(n_pairs)
        self.radius = float(radius)
        self._held = [np.eye(4) for _ in range(self.n_pairs)]  # each arrow's last shown pose

    def obstacle_paths(self) -> list[str]:
        """Paths of the obstacles, in the order of ``environment``."""
        return [f"{self.root}/environment/obstacle{j}" for j in range(len(self.environment))]

    def arrow_paths(self) -> list[str]:
        """Paths of the arrows, one per contact pair, in the order of the pairs."""
        return [f"{self.root}/contact/force{p:02d}" for p in range(self.n_pairs)]

    def draw(self, vis: Any, centre: np.ndarray, view: float) -> None:
        """Send the obstacles (fixed) and the arrows' shapes, hidden until posed.

        Args:
            vis: the ``meshcat.Visualizer`` to draw into.
            centre: the middle of the scene's view in the arm's plane, shape (2,), [m].
            view: the width of the view [m], which sizes a plane's slab.
        """
        import meshcat.geometry as mg

        middle = np.array([centre[0], centre[1], 0.0])
        material = mg.MeshPhongMaterial(
            color=OBSTACLE_COLOR, opacity=OBSTACLE_OPACITY, depthWrite=False, side=0
        )
        for path, item in zip(self.obstacle_paths(), self.environment, strict=True):
            geometry, pose = _obstacle(item, middle, view)
            vis[path].set_object(geometry, material)
            vis[path].set_transform(pose)
        shaft, head = 0.3 * self.radius, 0.75 * self.radius
        paint = mg.MeshPhongMaterial(color=FORCE_COLOR)
        length = 1.0 - HEAD_FRACTION
        for path in self.arrow_paths():
            vis[f"{path}/shaft"].set_object(mg.Cylinder(length, shaft), paint)
            vis[f"{path}/shaft"].set_transform(_pose(np.eye(3), -(1.0 - 0.5 * length) * _Y))
            cone = mg.Cylinder(HEAD_FRACTION, radiusTop=0.0, radiusBottom=head)
            vis[f"{path}/head"].set_object(cone, paint)
            vis[f"{path}/head"].set_transform(_pose(np.eye(3), -0.5 * HEAD_FRACTION * _Y))
            vis[path].set_property("visible", False)

    def object_poses(self, poses: np.ndarray) -> list[tuple[str, np.ndarray]]:
        """The moving obstacles' node poses for free objects' poses.

        Args:
            poses: each free object's pose, shape (n_moving, 3) in a planar world (its
                centre in the arm's plane and its turn about z from its start, [m], [m],
                [rad]) or (n_moving, 7) in a spatial one (its centre [m] and the unit
                quaternion (w, x, y, z) of its rotation R).

        Returns:
            (meshcat path, 4x4 pose in the arm's frame) per free object: planar, its
            start's pose turned by R_z(θ) about its centre, the centre moved to (x, y);
            spatial, its shape's canonical form turned by R, the centre at x.
        """
        out = []
        paths = self.obstacle_paths()[len(self.environment) - self.n_moving :]
        items = self.environment[len(self.environment) - self.n_moving :]
        for path, item, pose in zip(paths, items, np.asarray(poses, dtype=float), strict=True):
            start = _obstacle(item, np.zeros(3), 1.0)[1]  # a free shape is finite
            if pose.shape[0] == 7:
                # The start's node rotation is the shape's R_0 times its canonical turn.
                canonical = placement(item)[1].T @ start[:3, :3]
                out.append((path, _pose(quaternion_to_matrix(pose[3:]) @ canonical, pose[:3])))
                continue
            x, y, theta = pose
            turned = rotation_about((0.0, 0.0, 1.0), float(theta)) @ start[:3, :3]
            out.append((path, _pose(turned, np.array([x, y, start[2, 3]]))))
        return out

    def delete(self, vis: Any) -> None:
        """Delete what :meth:`draw` sent (the obstacles and the arrows)."""
        vis[f"{self.root}/environment"].delete()
        vis[f"{self.root}/contact"].delete()

    def arrows(
        self, force: np.ndarray, point: np.ndarray, active: np.ndarray
    ) -> list[tuple[str, np.ndarray, float, bool]]:
        """Each arrow's pose, length and visibility at one instant.

        Args:
            force: each pair's force on the arm, shape (k, 3), [N].
            point: each pair's contact point, shape (k, 3), [m].
            active: whether each pair touches, shape (k,).

        Returns:
            (meshcat path, 4x4 pose (rotation and head, unscaled) in the arm's frame,
            length L of eq. (A1) [m], visible) per pair. A hidden arrow (inactive, or a
            zero force) keeps the pose it last had when shown, at length 1e-6 m, so an
            animation that interpolates between frames shrinks it in place instead of
            moving it to a point that means nothing.
        """
        lengths = arrow_length(force)
        out = []
        for p, path in enumerate(self.arrow_paths()):
            f = force[p]
            shown = bool(active[p]) and float(np.linalg.norm(f)) > 0.0
            if shown:
                self._held[p] = _pose(_turn_y_to(f / np.linalg.norm(f)), point[p])
            length = float(lengths[p]) if shown else _MIN_LENGTH
            out.append((path, self._held[p].copy(), length, shown))
        return out


def stretched(pose: np.ndarray, length: float) -> np.ndarray:
    """``pose`` with its y axis stretched by ``length`` [m]: an arrow node's transform."""
    out = pose.copy()
    out[:3, 1] *= length
    return out
