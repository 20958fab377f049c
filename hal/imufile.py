"""IMU descriptions by name: an IMU TOML file (docs/imu.md) or presets (``ins.imupresets``).

What ``--imu``, ``[navigation.imu] = "..."``, and the simulator's ``--gyro`` / ``--accel``
FILE name is read here, into an ``ins.imu.ImuSpec``; ``ins`` reads no files.
"""

from __future__ import annotations

from pathlib import Path

from pydantic import ValidationError

from hal.tomlfile import read_toml
from ins.imu import ImuSpec
from ins.imupresets import ACCELEROMETERS, GYROS, preset_spec


def is_spec_file(name) -> bool:
    """Whether a sensor name is an IMU TOML file rather than a preset."""
    return isinstance(name, (str, Path)) and str(name).endswith(".toml")


def load_spec(path) -> ImuSpec:
    """An IMU TOML file (docs/imu.md: an ``[imu]`` table with ``[imu.accel]`` and
    ``[imu.gyro]``); ValueError naming the file and the field (``hal.tomlfile``'s
    TomlFileError when it cannot be read)."""
    p = Path(path)
    doc = read_toml(p, "IMU file")
    table = doc.get("imu", doc)
    try:
        return ImuSpec.model_validate(table)
    except ValidationError as e:
        raise ValueError(
            f"{p}: "
            + "; ".join(
                f"imu.{'.'.join(map(str, x['loc']))}: {x['msg'].removeprefix('Value error, ')}"
                for x in e.errors()
            )
        ) from None


def resolve_imu(text: str) -> ImuSpec:
    """An IMU description from a name: an IMU TOML file, a preset both triads have
    ("mems", "tactical", "perfect") or a pair "accel+gyro" ("ja5v+fog");
    ValueError naming what is wrong."""
    if is_spec_file(text):
        return load_spec(text)
    a, plus, g = str(text).partition("+")
    if not plus:
        a = g = a
    if a in ACCELEROMETERS and g in GYROS:
        return preset_spec(a, g)
    both = sorted(set(ACCELEROMETERS) & set(GYROS))
    raise ValueError(
        f"{text!r} is not an IMU .toml file, a preset of both triads "
        f"({', '.join(both)}) or accel+gyro presets (accel: "
        f"{', '.join(sorted(ACCELEROMETERS))}; gyro: "
        f"{', '.join(sorted(GYROS))})"
    )
