"""Pydantic's validation errors in the core's terms (:class:`~socm.core.errors.InputError`):
a request's (the app's handler) and the settings' (:mod:`socm.service.settings`)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from ..core.errors import CODES as CORE_CODES
from ..core.errors import InputError

__all__ = ["CODES", "from_pydantic"]

#: pydantic's error types -> the core's codes (any other: ``wrong_type``)
CODES = {"missing": "missing_field", "extra_forbidden": "unknown_field",
         "json_invalid": "malformed_request", "literal_error": "invalid_choice",
         "enum": "invalid_choice", "too_long": "too_large", "too_short": "empty",
         "greater_than_equal": "out_of_range", "less_than_equal": "out_of_range",
         "greater_than": "out_of_range", "less_than": "out_of_range",
         "finite_number": "out_of_range", "string_too_long": "invalid_name",
         "string_too_short": "invalid_name"}


def from_pydantic(error: Mapping[str, Any], loc: Sequence[str | int],
                  about: str = "") -> InputError:
    """One of pydantic's errors (an item of ``ValidationError.errors()``) at ``loc``, in
    pydantic's words, and ``about`` the value in parentheses when given."""
    message = error.get("msg", "invalid input")
    message = message[:1].lower() + message[1:] + (f" ({about})" if about else "")
    kind = error.get("type", "")  # pydantic's, or one of the core's codes (a validator's)
    return InputError(message, tuple(loc), code=CODES.get(kind, kind if kind in CORE_CODES
                                                   else "wrong_type"))
