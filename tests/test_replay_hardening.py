"""``insd replay DIR`` of a damaged recording: what it skipped is counted in --json and
warned of, --strict makes damage an error; a meta.json or config.json that is empty,
not JSON or missing a key is a clear error (exit 2), never a traceback."""

from __future__ import annotations

import json

import pytest

from daq.cli import main
from daq.config import DaemonConfig
from daq.record.recorder import Recorder
from tests.test_daq_ring import block
from tests.test_hardening_recorder import spans


@pytest.fixture
def recording(tmp_path):
    # (60 frames whose button goes at the second: no alignment to speak of, which
    # replay refuses unless the snapshot asks for none)
    cfg = DaemonConfig.model_validate({"navigation": {"align_min": 0.0}})
    snap = {
        "daemon": cfg.model_dump(mode="json"),
        "calibration": cfg.calibration_config().model_dump(mode="json"),
    }
    d = tmp_path / "s1"
    rec = Recorder(d, {"survey": "s1", "rate_hz": 500.0}, snap)
    for k in range(6):
        rec.frames_block(block(10 * k, 10))
    rec.close()
    return d


def damage(d):
    data = bytearray((d / "stream.rec").read_bytes())
    a, _, _ = spans(bytes(data))[1]  # the second frames record
    data[a + 40] ^= 0x10
    (d / "stream.rec").write_bytes(bytes(data))
    return a


def test_a_damaged_record_is_counted_in_json_and_warned_of(recording, capsys):
    assert main(["replay", str(recording), "--json"]) == 0
    clean = json.loads(capsys.readouterr().out)
    assert clean["skipped_records"] == 0 and clean["skipped_bytes"] == 0
    assert clean["lost_frames"] == 0 and clean["truncated"] is None
    at = damage(recording)
    assert main(["replay", str(recording), "--json"]) == 0
    cap = capsys.readouterr()
    out = json.loads(cap.out)
    # 10 frames went with it (the end record counts what was written)
    assert out["skipped_records"] == 1 and out["skipped_bytes"] > 40 and out["lost_frames"] == 10
    assert "warning" in cap.err and f"byte {at}" in cap.err
    assert out["pos_messages"] < clean["pos_messages"]


def test_strict_makes_damage_an_error_naming_where(recording, capsys):
    assert main(["replay", str(recording), "--strict"]) == 0
    capsys.readouterr()
    at = damage(recording)
    assert main(["replay", str(recording), "--strict", "--json"]) == 2
    cap = capsys.readouterr()
    assert cap.out == "" and f"byte {at}" in cap.err and "corrupt record" in cap.err


def test_strict_is_for_recordings(tmp_path, capsys):
    csv = tmp_path / "s.csv"
    csv.write_text("t,ax,ay,az,gx,gy,gz\n0,0,0,9.8,0,0,0\n0.002,0,0,9.8,0,0,0\n")
    assert main(["replay", str(csv), "--strict"]) == 2
    assert "--strict" in capsys.readouterr().err


@pytest.mark.parametrize(
    "name,content,says",
    [
        ("meta.json", "{}", "meta.json: no 'survey'"),
        ("meta.json", '{"survey": "s1", "rate_hz": "fast"}', "meta.json: rate_hz 'fast'"),
        ("meta.json", '{"survey": "s1", "rate_hz": 0}', "meta.json: rate_hz 0"),
        ("meta.json", '{"survey": "s1", "seq_start": {"pos": -1}}', "meta.json: seq_start"),
        ("meta.json", '{"survey": "s1", "utc_offset": null}', "meta.json: utc_offset"),
        ("meta.json", "[1, 2]", "meta.json: not a JSON object"),
        ("meta.json", "not json", "meta.json: not JSON"),
        ("meta.json", b"\xff\xfe{", "meta.json: not JSON"),
        ("meta.json", None, "meta.json: missing"),
        ("config.json", "{}", "config.json: no 'daemon' table"),
        ("config.json", '{"daemon": {}}', "config.json: no 'calibration' table"),
        (
            "config.json",
            '{"daemon": {"stream": {"pos_rate_hz": -5}}, "calibration": {}}',
            "config.json: stream.pos_rate_hz",
        ),
        ("config.json", "{", "config.json: not JSON"),
    ],
)
def test_a_broken_snapshot_is_a_clear_error(recording, capsys, name, content, says):
    p = recording / name
    if content is None:
        p.unlink()
    elif isinstance(content, bytes):
        p.write_bytes(content)
    else:
        p.write_text(content)
    assert main(["replay", str(recording), "--json"]) == 2
    cap = capsys.readouterr()
    assert says in cap.err and "Traceback" not in cap.err, cap.err
    assert str(recording) in cap.err
