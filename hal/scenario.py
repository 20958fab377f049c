"""A simulated survey's scenario, defined once: the route, the motion, the sensors and
the random seed.

``hal.sim.simulate`` takes its keywords from it, the fake board's ``[source]``
section (``hal.config.FakeSourceConfig``) extends it, and ``insd simulate``'s flags
are made from its fields (``daq.cli.options``): a default changed here changes
everywhere.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

from hal.frames import DEFAULT_RATE_HZ


class Scenario(BaseModel):
    """A simulated survey (frozen; unknown keys are errors)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    route: str = Field("paper", description="built-in route name or a route TOML file")
    motion: Literal["cart", "foot"] = Field(
        "cart",
        description="the platform: the trailer's cart (speed, interval, stay), or a "
        "walking foot (hal.sim.gait: short stances, 4 g, 500 deg/s; speed, interval, stay "
        "and the road's vibration do not apply)",
    )
    speed: float = Field(1.4, gt=0, le=20.0, description="cruise speed, m/s")
    interval: float | None = Field(10.0, gt=0, description="metres between stops (none: nonstop)")
    stay: float = Field(5.0, ge=0, le=3600.0, description="seconds at each stop")
    align: float = Field(10.0, ge=0, le=3600.0, description="standstill before the first go, s")
    final_stay: float = Field(5.0, ge=0, le=3600.0, description="standstill at the end, s")
    gyro: str = Field(
        "fog", description="gyro preset (ins.imupresets) or an IMU TOML file (its [imu.gyro])"
    )
    accel: str = Field(
        "ja5v",
        description="accelerometer preset (ins.imupresets) or an IMU TOML file (its [imu.accel])",
    )
    seed: int = Field(1, ge=0, description="keys every random draw of the simulation")
    rate_hz: float = Field(DEFAULT_RATE_HZ, gt=0, le=10000.0, description="sample rate, Hz")
    vibration: bool = Field(True, description="the road's vibration (off: a perfectly smooth road)")
    a_peak: float = Field(0.8, gt=0, le=10.0, description="peak acceleration of the ramps, m/s^2")
    residuals: Literal["fixed", "drawn"] = Field(
        "fixed",
        description="the sensors' scale-factor and misalignment residuals: the "
        "presets' values (one instrument) or drawn per seed within their bounds",
    )
    warm_up: float = Field(
        0.0,
        ge=0,
        le=100.0,
        description="kelvin the sensors warm by after switch-on at the survey's start "
        "(first order over 600 s; each bias drifts by its preset's tempco; 0: warmed up)",
    )

    @field_validator("gyro", "accel")
    @classmethod
    def _preset(cls, v, info):
        from hal.imufile import is_spec_file, load_spec
        from ins.imupresets import PRESETS

        if is_spec_file(v):
            load_spec(v)  # a file that cannot be read fails here, named
            return v
        presets = PRESETS[info.field_name]
        if v not in presets:
            raise ValueError(
                f"{v!r} is not a preset: {', '.join(sorted(presets))}, or an IMU .toml file"
            )
        return v

    @field_validator("route")
    @classmethod
    def _route(cls, v):
        from hal.sim.route import ROUTES_DIR, RouteError, load_route

        if not v.endswith(".toml"):
            if not (ROUTES_DIR / f"{v}.toml").exists():
                known = sorted(p.stem for p in ROUTES_DIR.glob("*.toml"))
                raise ValueError(
                    f"{v!r} is not a built-in route ({', '.join(known)}) or a .toml file"
                )
            return v
        try:
            load_route(v)  # a route file that cannot be built fails here, named
        except RouteError as e:
            raise ValueError(str(e)) from None
        return v
