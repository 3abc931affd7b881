"""jaxnav's own TensorBoard event files, read back with tensorboardX's protocol-buffer classes and
record framing (tensorboardX comes with brax) as the oracle."""
import struct

from jaxnav.trainer import tensorboard as tb


def test_crc32c_check_value_and_tensorboardx_agree():
    assert tb.crc32c(b"123456789") == 0xE3069283  # the CRC-32C check value (RFC 3720, B.4)
    from tensorboardX import record_writer as rw
    for data in (b"", b"a", bytes(range(256)), b"\xff" * 37):
        assert tb.masked_crc32c(data) == rw.masked_crc32c(data)


def _records(path):
    """The TFRecords of an event file, each frame's CRCs checked."""
    with open(path, "rb") as f:
        raw = f.read()
    out, i = [], 0
    while i < len(raw):
        header = raw[i:i + 8]
        (n,) = struct.unpack("<Q", header)
        assert struct.unpack("<I", raw[i + 8:i + 12])[0] == tb.masked_crc32c(header)
        payload = raw[i + 12:i + 12 + n]
        assert struct.unpack("<I", raw[i + 12 + n:i + 16 + n])[0] == tb.masked_crc32c(payload)
        out.append(payload)
        i += 16 + n
    return out


def test_event_file_reads_back_as_tensorboard_events(tmp_path):
    from tensorboardX.proto import event_pb2
    w = tb.ScalarWriter(str(tmp_path / "tb"))
    scalars = [("train/ep_return", -1480.25, 49152), ("train/success_rate", 0.75, 98304),
               ("eval/success", 20.0, 2 ** 40), ("train/q_mean", float("-inf"), 0)]
    for tag, value, step in scalars:
        w.add_scalar(tag, value, step)
    w.close()
    assert w.path.split("/")[-1].startswith("events.out.tfevents.")
    events = []
    for payload in _records(w.path):
        e = event_pb2.Event()
        e.ParseFromString(payload)
        events.append(e)
    assert events[0].file_version == "brain.Event:2"
    assert len(events) == 1 + len(scalars)
    for e, (tag, value, step) in zip(events[1:], scalars):
        assert e.step == step and e.wall_time >= events[0].wall_time > 1.7e9
        (v,) = e.summary.value
        assert v.tag == tag and v.simple_value == struct.unpack("<f", struct.pack("<f", value))[0]


def test_negative_step_is_encoded_as_protobuf_int64():
    from tensorboardX.proto import event_pb2
    e = event_pb2.Event()
    e.ParseFromString(tb.scalar_event("x", 1.0, -3, 1.0))
    assert e.step == -3
