"""Command-line flags made from a pydantic model's fields: names, defaults, help, the
allowed values and the checks all come from the model, defined once.

``add_model_arguments(parser, NavConfig)`` gives ``--strategy``, ``--bias-correction``
/ ``--no-bias-correction``, ``--latitude``, ... one per field; a value the model would
refuse is refused at the parser (exit 2, the flag named). ``model_from_args`` builds the
model from the flags given (the others keep the model's defaults).
"""

from __future__ import annotations

import argparse
import enum
import types
import typing

from pydantic import BaseModel, ValidationError

from ins.config import NavConfig


def _base(annotation):
    """``X`` of ``X | None``, and whether None is allowed."""
    args = typing.get_args(annotation)
    if typing.get_origin(annotation) in (typing.Union, types.UnionType) and type(None) in args:
        rest = [a for a in args if a is not type(None)]
        return rest[0], True
    return annotation, False


class OptionError(ValueError):
    """Flags that each pass but do not fit together (the command line exits 2)."""


def _messages(e: ValidationError, prefix: str = "") -> str:
    out = []
    for err in e.errors():
        loc = ".".join(str(p) for p in err["loc"])
        msg = err["msg"].removeprefix("Value error, ")
        out.append(f"{prefix}{loc}: {msg}" if loc else msg)
    return "; ".join(out)


def _checker(model: type[BaseModel], name: str, field):
    """An argparse ``type``: the string through the model's own validation of the field
    (its constraints and validators), the other fields at their defaults; what depends on
    other fields is checked when the model is built (``model_from_args``)."""
    _, optional = _base(field.annotation)

    def check(text: str):
        if optional and text.lower() in ("none", ""):
            return None
        try:
            return getattr(model(**{name: text}), name)
        except ValidationError as e:
            mine = [err for err in e.errors() if tuple(err["loc"]) == (name,)]
            if not mine:
                return text  # the field is fine; the model as a whole is checked later
            msg = "; ".join(err["msg"].removeprefix("Value error, ") for err in mine)
            raise argparse.ArgumentTypeError(f"{text!r}: {msg}") from None

    check.__name__ = name  # argparse names the type in its messages
    return check


def _shown(value) -> str:
    if isinstance(value, enum.Enum):
        return str(value.value)
    return "none" if value is None else str(value)


def add_model_arguments(
    parser,
    model: type[BaseModel],
    skip=(),
    title: str | None = None,
    flatten=(),
    _prefix: str = "",
    _group=None,
):
    """One flag per field of ``model`` (not ``skip``); a nested model's fields only if
    it is in ``flatten``, as flags of their own names (``--latitude`` for
    ``origin.latitude``)."""
    g = _group or (parser.add_argument_group(title) if title else parser)
    for name, field in model.model_fields.items():
        base, _ = _base(field.annotation)
        if name in skip:
            continue
        if isinstance(base, type) and issubclass(base, BaseModel):
            if name in flatten:
                add_model_arguments(parser, base, _prefix=f"{_prefix}{name}.", _group=g)
            continue
        default = field.get_default(call_default_factory=True)
        text = field.description or ""
        kw = {
            "dest": _prefix + name,
            "default": argparse.SUPPRESS,
            "help": f"{text} (default: {_shown(default)})".replace("%", "%%"),
        }
        flag = "--" + name.replace("_", "-")
        if base is bool:
            g.add_argument(flag, action=argparse.BooleanOptionalAction, **kw)
            continue
        if isinstance(base, type) and issubclass(base, enum.Enum):
            kw["choices"] = [m.value for m in base]
        elif typing.get_origin(base) is typing.Literal:
            kw["choices"] = list(typing.get_args(base))
        else:
            kw["type"] = _checker(model, name, field)
            kw["metavar"] = {int: "N", float: "X"}.get(base, "VALUE")
        g.add_argument(flag, **kw)


def given_fields(model: type[BaseModel], args: argparse.Namespace) -> dict:
    """The fields of ``model`` the flags gave, nested ones (``origin.latitude``) as dicts."""
    out: dict = {}
    for k, v in vars(args).items():
        head, _, rest = k.partition(".")
        if head not in model.model_fields:
            continue
        if rest:
            out.setdefault(head, {})[rest] = v
        else:
            out[head] = v
    return out


def model_from_args(model: type[BaseModel], args: argparse.Namespace, **extra):
    """``model`` from the flags given (``extra`` fields too); the rest its defaults.
    OptionError when the flags do not fit together."""
    try:
        return model(**given_fields(model, args), **extra)
    except ValidationError as e:
        raise OptionError(_messages(e, "--")) from None


def add_nav_arguments(p: argparse.ArgumentParser, triads: bool = False) -> None:
    """The navigation flags of ``insd simulate``, ``replay`` and ``run``; ``triads``:
    ``--gyro`` and ``--accel`` too, each triad's description on its own (``simulate``
    has flags of those names for the sensors it simulates)."""
    add_model_arguments(p, NavConfig, title="navigation", flatten=("origin",))
    p.add_argument(
        "--imu",
        metavar="FILE.toml|PRESET",
        type=_imu,
        dest="imu",
        default=argparse.SUPPRESS,
        help="the IMU description (docs/imu.md): an "
        "IMU TOML file, a preset (mems, tactical, perfect) or accel+gyro presets "
        "(ja5v+fog, the default)",
    )
    if not triads:
        return
    from ins.imupresets import PRESETS

    for kind, what in (("gyro", "gyros"), ("accel", "accelerometers")):
        p.add_argument(
            f"--{kind}",
            metavar="PRESET|FILE.toml",
            type=_triad(kind),
            dest=f"{kind}_triad",
            default=argparse.SUPPRESS,
            help=f"the {what}' description alone, over --imu's (or the default's): "
            f"a preset ({', '.join(sorted(PRESETS[kind]))}) or an IMU TOML file "
            f"(its [imu.{kind}])",
        )


def _triad(kind: str):
    """An argparse ``type``: (the name, the ``kind`` triad's SensorSpec) of a preset or
    an IMU TOML file; the presets listed when it is neither."""

    def check(text: str):
        from hal.imufile import is_spec_file, load_spec
        from ins.imupresets import PRESETS

        try:
            if is_spec_file(text):
                return text, getattr(load_spec(text), kind)
            if text in PRESETS[kind]:
                return text, PRESETS[kind][text].spec
        except (OSError, ValueError) as e:
            raise argparse.ArgumentTypeError(str(e)) from None
        raise argparse.ArgumentTypeError(
            f"{text!r} is not a preset: {', '.join(sorted(PRESETS[kind]))}, or an IMU .toml file"
        )

    check.__name__ = kind
    return check


def imu_over(args: argparse.Namespace):
    """What ``--gyro`` / ``--accel`` make of an IMU description: a function of the
    description they go over (``--imu``'s when given, else the config's or the default)
    giving the combined one, named "accel+gyro"; None without either flag."""
    triads = {
        k: getattr(args, f"{k}_triad") for k in ("accel", "gyro") if hasattr(args, f"{k}_triad")
    }
    if not triads:
        return None
    from ins.imu import ImuSpec

    def over(base) -> ImuSpec:
        base = ImuSpec.model_validate(base)
        a, plus, g = base.name.partition("+")
        names = {"accel": a, "gyro": g if plus else a}
        specs = {"accel": base.accel, "gyro": base.gyro}
        for k, (name, spec) in triads.items():
            names[k], specs[k] = name, spec
        rate = None if len(triads) == 2 else base.rate_hz  # informative: the base's
        return ImuSpec(name=f"{names['accel']}+{names['gyro']}", rate_hz=rate, **specs)

    return over


def nav_fields(args: argparse.Namespace) -> dict:
    """``given_fields(NavConfig, args)``, ``imu`` with ``--gyro`` / ``--accel`` over
    ``--imu`` or, without it, a function of the config's (``daq.config.with_navigation``
    applies it)."""
    nav = given_fields(NavConfig, args)
    over = imu_over(args)
    if over is not None:
        nav["imu"] = over(nav["imu"]) if "imu" in nav else over
    return nav


def _imu(text: str):
    from hal.imufile import resolve_imu

    try:
        return resolve_imu(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def nav_config(args: argparse.Namespace) -> NavConfig:
    """The navigation the flags ask for; OptionError (exit 2) when they do not fit, or
    when ``--grid`` is not a grid PROJ knows here or pyproj (the 'grid' extra) is not
    installed: checked at once, as the daemon's config is, not where it is first used."""
    nav = model_from_args(NavConfig, args)
    over = imu_over(args)
    if over is not None:
        nav = nav.replace(imu=over(nav.imu))
    if nav.origin.grid is not None:
        from daq.outputs.geodesy import Origin

        try:
            Origin.model_validate(nav.origin.model_dump(include=nav.origin.model_fields_set))
        except ValidationError as e:
            raise OptionError(_messages(e, "--")) from None
    return nav
