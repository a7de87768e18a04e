"""Bearer tokens and roles.

A token is ``socm_`` and 43 URL-safe characters (256 random bits); the
database keeps only its SHA-256 and, to name it by, its first 8 characters after
``socm_`` (:func:`token_prefix`), and a presented token's hash is compared
with every stored one in constant time (:func:`hmac.compare_digest`). Roles
rank ``viewer`` < ``operator`` < ``admin``; a ``robot`` token is bound to one
robot: it reads as a viewer does, and writes only its own state and the
progress of its own tasks.
"""

from __future__ import annotations

import hashlib
import hmac
import secrets
from dataclasses import dataclass
from typing import TypeVar

from ..core.errors import InputError

__all__ = ["PREFIX", "PREFIX_CHARS", "RANKED_ROLES", "ROLES", "Principal", "hash_token",
           "new_token", "token_prefix"]

T = TypeVar("T")

RANKED_ROLES = ("viewer", "operator", "admin")
ROLES = (*RANKED_ROLES, "robot")


@dataclass(frozen=True)
class Principal:
    """Who a request is from: a role, a name, and for a robot token its robot."""

    role: str
    name: str
    robot: str | None = None

    def at_least(self, role: str) -> bool:
        rank = RANKED_ROLES.index
        mine = 0 if self.role == "robot" else rank(self.role)
        return mine >= rank(role)

    def require(self, role: str, what: str) -> None:
        if not self.at_least(role):
            raise InputError(f"{what} needs an {role} token" if role[0] in "aeiou" else
                             f"{what} needs a {role} token", ("authorization",),
                             code="forbidden")

    def is_robot(self, name: str) -> bool:
        return self.role == "robot" and self.robot == name


#: What every token starts with.
PREFIX = "socm_"
#: How many of a token's characters after :data:`PREFIX` are kept in the clear, to name
#: it by (48 of its 256 random bits; the other 208 stay secret).
PREFIX_CHARS = 8


def new_token() -> str:
    return PREFIX + secrets.token_urlsafe(32)


def token_prefix(token: str) -> str:
    """The non-secret start of ``token`` that names it: ``socm_`` and 8 characters."""
    return token[:len(PREFIX) + PREFIX_CHARS]


def hash_token(token: str) -> str:
    return hashlib.sha256(token.encode("utf-8", "surrogatepass")).hexdigest()


def match(token: str, known: dict[str, T]) -> T | None:
    """What ``known`` holds under ``token``'s hash, comparing with every stored hash."""
    digest = hash_token(token).encode()
    found = None
    for stored, principal in known.items():
        if hmac.compare_digest(digest, stored.encode()):
            found = principal
    return found
