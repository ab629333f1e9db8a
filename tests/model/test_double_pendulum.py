"""The test harness on a robot nobody here wrote: example-robot-data's double pendulum.

The URDF's inertial parameters (masses, COMs, inertia tensors, joint origins and axes) are
read from the XML here, the double pendulum's Lagrangian is derived by hand with sympy
(tests/support/lagrangian.py, full 3-D rigid bodies), and Pinocchio's CRBA, RNEA and generalized
gravity must agree with it. This checks that the reference machinery used against softmpc
is itself right on an independent model.
"""

from __future__ import annotations

import importlib.metadata
import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from lagrangian import RevoluteJoint, revolute_chain_reference

_RELATIVE = "robots/double_pendulum_description/urdf/double_pendulum.urdf"


def _find_urdf() -> Path:
    """The double pendulum URDF shipped by example-robot-data (a cmeel package)."""
    dist = importlib.metadata.distribution("example-robot-data")
    candidate = Path(str(dist.locate_file(f"cmeel.prefix/share/example-robot-data/{_RELATIVE}")))
    if candidate.is_file():
        return candidate
    # Another layout: search the distribution's own file list.
    for file in dist.files or []:
        if str(file).replace("\\", "/").endswith(_RELATIVE):
            path = Path(str(dist.locate_file(file)))
            if path.is_file():
                return path
    raise FileNotFoundError(f"{_RELATIVE} not found in example-robot-data {dist.version}")


def _floats(text: str | None, count: int = 3, default: float = 0.0) -> tuple[float, ...]:
    if text is None:
        return (default,) * count
    values = tuple(float(v) for v in text.split())
    if len(values) != count:
        raise ValueError(f"expected {count} numbers, got {text!r}")
    return values


def _inertial(link: ET.Element) -> tuple[float, tuple[float, ...], tuple[float, ...], tuple]:
    inertial = link.find("inertial")
    assert inertial is not None, f"link {link.get('name')} has no <inertial>"
    origin = inertial.find("origin")
    mass = float(inertial.find("mass").get("value"))
    i = {k: float(v) for k, v in inertial.find("inertia").attrib.items()}
    tensor = (
        (i["ixx"], i["ixy"], i["ixz"]),
        (i["ixy"], i["iyy"], i["iyz"]),
        (i["ixz"], i["iyz"], i["izz"]),
    )
    xyz = _floats(origin.get("xyz") if origin is not None else None)
    rpy = _floats(origin.get("rpy") if origin is not None else None)
    return mass, xyz, rpy, tensor


def parse_revolute_chain(path: Path) -> list[RevoluteJoint]:
    """The chain's joints in order from the root, with each child link's inertial data."""
    root = ET.parse(path).getroot()
    links = {link.get("name"): link for link in root.iter("link")}
    joints = {j.find("parent").get("link"): j for j in root.iter("joint")}
    children = {j.find("child").get("link") for j in root.iter("joint")}
    (base,) = [name for name in links if name not in children]
    chain = []
    parent = base
    while parent in joints:
        joint = joints[parent]
        assert joint.get("type") in {"revolute", "continuous"}, joint.get("type")
        origin = joint.find("origin")
        axis = joint.find("axis")
        child = joint.find("child").get("link")
        mass, com_xyz, com_rpy, tensor = _inertial(links[child])
        chain.append(
            RevoluteJoint(
                origin_xyz=_floats(origin.get("xyz") if origin is not None else None),
                origin_rpy=_floats(origin.get("rpy") if origin is not None else None),
                axis=_floats(axis.get("xyz") if axis is not None else None, default=1.0),
                mass=mass,
                com_xyz=com_xyz,
                com_rpy=com_rpy,
                inertia=tensor,
            )
        )
        parent = child
    return chain


@pytest.fixture(scope="module")
def urdf_path() -> Path:
    return _find_urdf()


@pytest.fixture(scope="module")
def pendulum(urdf_path: Path) -> tuple[object, object]:
    model = pin.buildModelFromUrdf(str(urdf_path))
    return model, model.createData()


@pytest.fixture(scope="module")
def chain(urdf_path: Path) -> list[RevoluteJoint]:
    return parse_revolute_chain(urdf_path)


@pytest.fixture(scope="module")
def reference(chain: list[RevoluteJoint], pendulum: tuple) -> object:
    model, _ = pendulum
    return revolute_chain_reference(chain, tuple(model.gravity.linear))


def test_urdf_is_the_two_link_pendulum(chain: list[RevoluteJoint], pendulum: tuple) -> None:
    """The parser sees what Pinocchio sees: two revolute joints with the same inertias."""
    model, _ = pendulum
    assert len(chain) == 2
    assert model.nq == model.nv == 2
    for k, joint in enumerate(chain, start=1):
        body = model.inertias[k]
        np.testing.assert_allclose(body.mass, joint.mass, rtol=1e-15)
        np.testing.assert_allclose(body.lever, joint.com_xyz, rtol=1e-15)
        np.testing.assert_allclose(model.jointPlacements[k].translation, joint.origin_xyz)
    # Both links are real rigid bodies (mass and a full inertia tensor), not point masses.
    assert min(j.mass for j in chain) > 0.2
    assert min(abs(j.inertia[0][2]) for j in chain) > 0.0


def test_crba_rnea_gravity_match_hand_lagrangian(
    rng: np.random.Generator, pendulum: tuple, reference: object
) -> None:
    model, data = pendulum
    for _ in range(20):
        q = rng.uniform(-math.pi, math.pi, 2)
        dq = rng.uniform(-5.0, 5.0, 2)
        ddq = rng.uniform(-10.0, 10.0, 2)
        ref = reference(q, dq)
        # Sizes: M ~ 5e-3 kg·m², torques ~ 0.5 N·m; float64 sums of a few dozen terms are
        # good to ~1e-16 of that, so 1e-13 of each size is a safe absolute floor.
        m_atol, t_atol = 1e-13 * np.abs(ref.mass_matrix).max(), 1e-13 * 0.5
        M = pin.crba(model, data, q)  # pin >= 3 fills the full symmetric matrix
        np.testing.assert_allclose(M, ref.mass_matrix, rtol=1e-10, atol=m_atol)
        np.testing.assert_allclose(
            pin.computeGeneralizedGravity(model, data, q), ref.gravity, rtol=1e-10, atol=t_atol
        )
        np.testing.assert_allclose(
            pin.rnea(model, data, q, dq, np.zeros(2)) - ref.gravity,
            ref.coriolis,
            rtol=1e-10,
            atol=t_atol,
        )
        np.testing.assert_allclose(
            pin.rnea(model, data, q, dq, ddq),
            ref.mass_matrix @ ddq + ref.coriolis + ref.gravity,
            rtol=1e-10,
            atol=t_atol,
        )
        np.testing.assert_allclose(
            pin.computeKineticEnergy(model, data, q, dq), ref.kinetic, rtol=1e-10, atol=1e-15
        )


def test_hand_lagrangian_is_not_degenerate(reference: object) -> None:
    """Guard: gravity and Coriolis terms are of physical size at a generic state."""
    ref = reference(np.array([0.7, -1.1]), np.array([2.0, 3.0]))
    assert np.abs(ref.gravity).min() > 1e-2
    assert np.abs(ref.coriolis).min() > 1e-4
    assert np.linalg.eigvalsh(ref.mass_matrix).min() > 0.0
