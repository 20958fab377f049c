"""Stream payloads: versioned, sequenced, validated, and their schemas exported in the repo."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import zmq
from pydantic import ValidationError

from daq.daemon.publisher import Publisher
from daq.payloads import MODELS, VERSIONS, EventMsg, export_schemas, parse


def test_exported_schemas_in_the_repo_are_current(tmp_path):
    for p in export_schemas(tmp_path):
        shipped = Path("schemas") / p.name
        assert shipped.exists(), f"run: python -m daq.payloads schemas  ({p.name} missing)"
        assert json.loads(shipped.read_text()) == json.loads(p.read_text()), p.name


def test_every_schema_requires_schema_and_seq():
    for topic, m in MODELS.items():
        s = m.model_json_schema(by_alias=True)
        assert {"schema", "seq"} <= set(s["properties"]), topic
        assert s["properties"]["schema"]["const"] == f"insd.{topic}/{VERSIONS[topic]}"


def test_a_payload_round_trips_and_rejects_unknown_fields():
    m = EventMsg(seq=3, survey="s", kind="stop", t=12.5, source="software")
    j = m.to_json()
    assert json.loads(j)["schema"] == "insd.event/1"
    assert parse("event", j) == m
    bad = json.loads(j) | {"colour": "red"}
    with pytest.raises(ValidationError):
        parse("event", json.dumps(bad))


def test_a_subscriber_that_stopped_reading_never_blocks_the_publisher():
    ctx = zmq.Context()
    pub = Publisher(["tcp://127.0.0.1:0"], sndhwm=10, context=ctx)
    sub = ctx.socket(zmq.SUB)
    sub.setsockopt(zmq.RCVHWM, 10)
    sub.setsockopt(zmq.SUBSCRIBE, b"")
    sub.connect(pub.endpoints[0])
    import time

    time.sleep(0.2)
    msg = EventMsg(seq=0, survey="s", kind="go").to_json() + b" " * 2000
    t0 = time.perf_counter()
    for _ in range(20000):  # far more than both queues hold; nobody reads
        pub.send("event", msg)
    dt = time.perf_counter() - t0
    assert dt < 2.0
    # the subscriber gets at most what the queues held, the rest was dropped, not waited for
    n = 0
    while sub.poll(100):
        sub.recv_multipart()
        n += 1
    assert 0 < n < 20000
    pub.close()
    sub.close(0)
    ctx.term()


def test_a_pos_built_as_fields_is_the_models_bytes():
    """The daemon builds ``pos`` as a dict (daq.payloads.Fields), not as PosMsg: the same
    keys in the same order, and the bytes PosMsg gives, for numbers of every size, NaN,
    -0.0 and the nullable fields both ways; and PosMsg validates each."""
    import math

    import numpy as np

    from daq.payloads import POS_SCHEMA, Fields, PosMsg

    rng = np.random.default_rng(4)

    def num():
        return float(rng.standard_normal() * 10.0 ** rng.integers(-12, 17))

    for i in range(3000):
        f = {
            "schema": POS_SCHEMA,
            "seq": i,
            "survey": "20240701T120000-lap1",
            "t": num(),
            "counter": int(rng.integers(0, 2**40)),
            "host_time": num(),
            "utc": num(),
            "x": num(),
            "y": num(),
            "z": num(),
            "northing": num(),
            "westing": num(),
            "easting": -0.0,
            "elevation": num(),
            "lat": num() if i % 2 else None,
            "lon": num() if i % 2 else None,
            "h": num() if i % 2 else None,
            "grid_easting": num() if i % 3 else None,
            "grid_northing": None,
            "vx": num(),
            "vy": 0.0,
            "vz": math.nan if i % 7 == 0 else num(),
            "roll": num(),
            "pitch": num(),
            "heading": num(),
            "segment": i % 5,
            "phase": ("align", "moving", "stopped")[i % 3],
            "moving": i % 3 == 1,
            "valid": i % 4 != 0,
            "flags": i % 8,
            "sigma_h": num() if i % 2 else None,
            "sigma_v": None,
        }
        fields = Fields(f)
        model = PosMsg(**f)
        assert list(f) == [PosMsg.model_fields[k].alias or k for k in PosMsg.model_fields]
        assert fields.to_json() == model.to_json(), f
        assert fields.x == f["x"] and fields.schema == POS_SCHEMA
    with pytest.raises(AttributeError):
        fields.colour  # noqa: B018 - the attribute's absence is the point
