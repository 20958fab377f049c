"""The ``[web]`` section: where the live page is served and who may open it.

On loopback (the default, ``127.0.0.1:8080``) the page needs no token: only this
computer reaches it (and through an SSH tunnel). Bound to any other address (the
trailer's Wi-Fi, ``0.0.0.0``) every request must carry the token: ``token`` here, or one
generated at each start and logged with the page's address (``?token=`` once, then a
cookie; or ``Authorization: Bearer TOKEN``).
"""

from __future__ import annotations

import ipaddress
import re
import secrets
from dataclasses import asdict, dataclass, field

from pydantic import BaseModel, ConfigDict, Field, field_validator

from hal.frames import DEFAULT_RATE_HZ

TOKEN_CHARS = re.compile(r"[A-Za-z0-9._~-]+")
MIN_TOKEN = 12


class WebConfig(BaseModel):
    """The ``[web]`` section (see the module doc)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    enabled: bool = Field(True, description="serve the live page and its JSON API")
    address: str = Field(
        "127.0.0.1",
        description="IP address to listen on: 127.0.0.1 this computer only, "
        "0.0.0.0 every interface (the trailer's Wi-Fi; a token is then required)",
    )
    port: int = Field(8080, ge=0, le=65535, description="TCP port (0: any free one, logged)")
    token: str | None = Field(
        None,
        description=f"the page's token ({MIN_TOKEN}+ letters, digits, . _ ~ -); "
        "None: generated at each start when bound beyond loopback",
    )
    update_hz: float = Field(10.0, ge=5.0, le=25.0, description="live updates a second")
    max_clients: int = Field(16, ge=1, le=256, description="pages open at once")

    @field_validator("address")
    @classmethod
    def _ip(cls, v: str) -> str:
        if v == "localhost":
            return "127.0.0.1"
        try:
            return str(ipaddress.ip_address(v.strip("[]")))
        except ValueError:
            raise ValueError(
                f"{v!r} is not an IP address (127.0.0.1, 0.0.0.0, ::, or one of this computer's)"
            ) from None

    @field_validator("token")
    @classmethod
    def _token(cls, v: str | None) -> str | None:
        if v is None:
            return v
        if len(v) < MIN_TOKEN or not TOKEN_CHARS.fullmatch(v):
            raise ValueError(
                f"at least {MIN_TOKEN} characters, only letters, digits and "
                ". _ ~ - (it goes into a URL)"
            )
        return v

    @property
    def loopback(self) -> bool:
        """Whether only this computer can reach the page."""
        return ipaddress.ip_address(self.address).is_loopback

    def resolved_token(self) -> tuple[str | None, bool]:
        """(the token every request must carry or None, whether it was generated now):
        the configured one; else a new random one when bound beyond loopback."""
        if self.token is not None:
            return self.token, False
        if self.loopback:
            return None, False
        return secrets.token_urlsafe(12), True


@dataclass(frozen=True)
class WebSetup:
    """What the page's process is told by the daemon (JSON; see ``daq.web.launcher``).

    ``web``: the ``[web]`` section, its ``token`` the one in force (configured, or
    generated at this start); ``declination``: deg east (magnetic north this far east of
    true north), the plan's axes turned by it onto true north
    (``daq.outputs.geodesy.plan_axes``) when ``true_north``; ``known_points``: name ->
    north, west, up (m, fixed frame) and sigma (m); ``takes_known_points``: the
    strategy's own flag (``ins.strategies.Strategy.takes_known_points``)."""

    stream: str
    control: str
    web: WebConfig = field(default_factory=WebConfig)
    recordings: str | None = None
    declination: float = 0.0
    true_north: bool = False
    origin: list[float] | None = None  # [lat, lon, h] when on the map
    known_points: dict[str, dict[str, float]] = field(default_factory=dict)
    strategy: str = ""
    takes_known_points: bool = True
    source: str = ""
    rate_hz: float = DEFAULT_RATE_HZ
    version: str = ""

    @property
    def token(self) -> str | None:
        return self.web.token

    @classmethod
    def from_config(
        cls,
        cfg,
        stream: str,
        control: str,
        token: str | None,
        known_points: dict | None = None,
        version: str = "",
    ) -> WebSetup:
        """From a ``daq.config.DaemonConfig``, the token in force and the table of its
        known points (``ins.knownpoints.KnownPoint`` by name, placed in the fixed frame)."""
        from ins.strategies import strategy_class

        origin = cfg.navigation.origin
        points = {}
        for name, p in (known_points or {}).items():
            if p.placed:
                n, w, u = (float(v) for v in p.r)
                points[name] = {"north": n, "west": w, "up": u, "sigma": float(p.sigma)}
        strategy = cfg.navigation.strategy
        return cls(
            stream=stream,
            control=control,
            web=cfg.web.model_copy(update={"token": token}),
            recordings=str(cfg.recording.root()) if cfg.recording.enabled else None,
            declination=float(origin.declination),
            true_north=bool(origin.geodetic or "declination" in origin.model_fields_set),
            origin=[origin.latitude, origin.longitude, origin.height] if origin.geodetic else None,
            known_points=points,
            strategy=str(strategy.value),
            takes_known_points=strategy_class(strategy).takes_known_points,
            source=str(getattr(cfg.source, "kind", "")),
            rate_hz=float(cfg.source.rate_hz),
            version=version,
        )

    def to_dict(self) -> dict:
        d = asdict(self)
        d["web"] = self.web.model_dump(mode="json")
        return d

    @classmethod
    def from_dict(cls, d: dict) -> WebSetup:
        kw = {k: v for k, v in d.items() if k in cls.__dataclass_fields__}
        kw["web"] = WebConfig.model_validate(kw.get("web") or {})
        return cls(**kw)
