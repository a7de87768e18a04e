"""What the service is configured with: one :class:`Settings`, filled by ``socm serve``'s
options or read from ``SOCM_*`` environment variables (a worker of ``socm serve
--workers N``, or a process started by hand).

A field ``name`` is read from ``SOCM_NAME``; a new setting is one line here.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Literal

from pydantic import Field, ValidationError, field_validator
from pydantic_core import PydanticCustomError
from pydantic_settings import BaseSettings, SettingsConfigDict

from ..planners import PLANNERS, live_planners
from . import streams
from .errors import from_pydantic

__all__ = ["PREFIX", "Settings"]

PREFIX = "SOCM_"


class Settings(BaseSettings):
    """The settings of one service process."""

    model_config = SettingsConfigDict(env_prefix=PREFIX, frozen=True)

    db: str = Field(description="database URL: sqlite:///PATH or "
                                "postgresql+psycopg://USER@HOST/DB")
    model: Path | None = Field(None, description="model file (.npz) a new database is "
                                                 "seeded with")
    host: str = Field("127.0.0.1", description="address to listen on")
    port: int = Field(8750, ge=1, le=65535, description="port to listen on")
    heartbeat_timeout: float = Field(30.0, ge=0.1, description="seconds without a report "
                                                               "after which a robot is stale")
    workers: int = Field(1, ge=1, le=64, description="service processes")
    planner: str | None = Field(None, description="the planner that decides: one of "
                                + ", ".join(live_planners()) + " (unset: the fleet's own, "
                                "ranked on a new database)")
    speed: float = Field(1.0, gt=0, le=1e6, allow_inf_nan=False,
                         description="robots' speed in m/s, for the planners' travel times")
    mqtt: str | None = Field(None, description="the MQTT broker of the fleet's VDA 5050 "
                                               "vehicles: mqtt://HOST[:PORT]")
    mqtt_username: str | None = Field(None, max_length=200, description="socm's MQTT user")
    mqtt_password_file: Path | None = Field(None, description="a file holding its password")
    vda_interface: str = Field("uagv", pattern=r"^[A-Za-z0-9_.:-]{1,100}$",
                               description="the topics' interfaceName")
    vda_version: Literal["2.0.0", "2.1.0"] = Field("2.0.0", description="VDA 5050's version")
    vda_capabilities: Path | None = Field(None, description="rules that onboard a vehicle no "
                                                            "robot is by its factsheet")
    stream_auth_timeout: float = Field(streams.AUTH_TIMEOUT, gt=0, le=3600,
                                       allow_inf_nan=False,
                                       description="seconds a WebSocket on /events has to "
                                                   "present its token")
    max_unauthenticated_sockets: int = Field(streams.MAX_UNAUTHENTICATED, ge=1, le=100_000,
                                             description="WebSockets waiting for their "
                                                         "token at once")
    max_streams_per_token: int = Field(streams.MAX_PER_TOKEN, ge=1, le=100_000,
                                       description="open event streams of one token")
    max_streams: int = Field(streams.MAX_STREAMS, ge=1, le=100_000,
                             description="open event streams in all")

    def stream_limits(self) -> streams.StreamLimits:
        """The bounds on this process's event streams."""
        return streams.StreamLimits(self.stream_auth_timeout, self.max_unauthenticated_sockets,
                                    self.max_streams_per_token, self.max_streams)

    @field_validator("planner")
    @classmethod
    def _live_planner(cls, name: str | None) -> str | None:
        if name is not None and not (name in PLANNERS and PLANNERS[name].live):
            raise PydanticCustomError("invalid_choice", "'{name}' is not a planner that runs a "
                                      "live fleet", {"name": name})
        return name

    @classmethod
    def load(cls, **given: Any) -> Settings:
        """Settings from ``given`` (the command line's options) and, for the rest, the
        ``SOCM_*`` environment: one :class:`~socm.core.errors.InputError`, naming the
        variable, when a setting is missing or invalid."""
        try:
            return cls(**given)
        except ValidationError as exc:
            first = exc.errors(include_url=False)[0]
            name = str(first["loc"][0])
            raise from_pydantic(first, (PREFIX + name.upper(),),
                                cls.model_fields[name].description or "") from None

    def environ(self) -> dict[str, str | None]:
        """These settings as the ``SOCM_*`` variables :meth:`load` reads (``None``: unset,
        the default); a value that is not text as JSON, as pydantic-settings reads it."""
        return {PREFIX + name.upper(): value if value is None or isinstance(value, str)
                else json.dumps(value)
                for name, value in self.model_dump(mode="json").items()}
