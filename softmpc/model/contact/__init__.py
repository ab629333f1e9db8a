"""Contact: the environment's shapes, their geometry against the arm's body and free
objects, the contact force law, and free rigid objects' own dynamics (docs/contact.md).

``shapes`` (Plane, Sphere, Cylinder, Box, RigidObject), ``geometry`` (signed distances,
the body's arcs and their deepest points, eqs. (G1)-(G3)), ``force`` (Hunt–Crossley
normal force and regularised Coulomb friction with their derivatives, eqs. (C1)-(C3)),
``body`` (the arm's contact pairs and generalized forces, eq. (C4)), ``free_body`` (free
objects on fixed primitives, Newton–Euler, integrated with SciPy), ``statics`` (the
quasi-static equilibrium of an arm pressed against the environment).
"""

from softmpc.model.contact.shapes import Box, Cylinder, Plane, RigidObject, Sphere

__all__ = ["Box", "Cylinder", "Plane", "RigidObject", "Sphere"]
