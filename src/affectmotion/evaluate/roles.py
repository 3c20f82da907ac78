"""Semantic body roles for any skeleton: a re-export of :mod:`affectmotion.mocap.roles`, where
role finding lives (foot contacts in ``mocap`` and the leg IK in ``generate`` need it too)."""

from __future__ import annotations

from affectmotion.mocap.roles import (
    ECU3_PARENTS,
    REQUIRED_ROLES,
    ROLES,
    SIDES,
    SUBSTITUTABLE_ROLES,
    RoleMap,
    RoleNotFoundError,
    find_roles,
    roles_for,
)

__all__ = [
    "ECU3_PARENTS",
    "REQUIRED_ROLES",
    "ROLES",
    "SIDES",
    "SUBSTITUTABLE_ROLES",
    "RoleMap",
    "RoleNotFoundError",
    "find_roles",
    "roles_for",
]
