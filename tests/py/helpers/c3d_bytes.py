"""A C3D file of Intel floats rewritten byte by byte as other systems store theirs: for another processor (DEC:
little-endian integers and DEC floats; SGI/MIPS: big-endian), with integer point data (a positive POINT:SCALE),
and with float parameters changed. Every parameter, the analog data and the header's events are kept (re-encoded),
so that a reader must give the same numbers as from the original."""

import struct

import numpy as np

PROCESSORS = {"intel": 84, "dec": 85, "sgi": 86}


def dec_bytes(values) -> bytes:
    """float32 values as DEC F-floating numbers: the exponent 2 more than IEEE's (DEC's fraction is 0.1f, IEEE's
    1.f, its bias 128), the two 16-bit words high first, each little-endian; 0.0 is all zero bits."""
    values = np.asarray(values, dtype="<f4").ravel()
    bits = np.where(values == 0, np.float32(0), values * np.float32(4)).astype("<f4").view("<u4")
    return np.stack([bits >> 16, bits & 0xFFFF], axis=1).astype("<u2").tobytes()


class _Encoding:
    def __init__(self, processor: str):
        self.processor = processor
        self.order = ">" if processor == "sgi" else "<"

    def ints(self, values, kind="i2") -> bytes:
        return np.asarray(values).astype(self.order + kind).tobytes()

    def floats(self, values) -> bytes:
        if self.processor == "dec":
            return dec_bytes(values)
        return np.asarray(values, dtype=np.float32).astype(self.order + "f4").tobytes()


def _records(raw: bytes, start: int) -> list[dict]:
    """The parameter section's groups and parameters (an Intel file's), in file order."""
    records, at = [], start + 4
    while True:
        length, group = struct.unpack("bb", raw[at:at + 2])
        if length == 0 or group == 0:
            return records
        name = raw[at + 2:at + 2 + abs(length)]
        at_offset = at + 2 + abs(length)
        offset, = struct.unpack("<h", raw[at_offset:at_offset + 2])
        body = at_offset + 2
        record = {"length": length, "group": group, "name": name}
        if group < 0:
            record["description"] = raw[body + 1:body + 1 + raw[body]]
        else:
            kind, dimensions = struct.unpack("bB", raw[body:body + 2])
            shape = list(raw[body + 2:body + 2 + dimensions])
            size = abs(kind) * (int(np.prod(shape)) if dimensions else 1)
            first = body + 2 + dimensions
            record.update(kind=kind, shape=shape, data=raw[first:first + size],
                          description=raw[first + size + 1:first + size + 1 + raw[first + size]])
        records.append(record)
        if offset == 0:
            return records
        at = at_offset + offset


def _encoded(records: list[dict], encoding: _Encoding) -> bytes:
    out = bytearray()
    for k, record in enumerate(records):
        if record["group"] < 0:
            body = bytes([len(record["description"])]) + record["description"]
        else:
            data = record["data"]
            if record["kind"] == 2:
                data = encoding.ints(np.frombuffer(data, "<i2"))
            elif record["kind"] == 4:
                data = encoding.floats(np.frombuffer(data, "<f4"))
            body = (struct.pack("bB", record["kind"], len(record["shape"])) + bytes(record["shape"]) + data
                    + bytes([len(record["description"])]) + record["description"])
        offset = 0 if k == len(records) - 1 else 2 + len(body)
        out += struct.pack("bb", record["length"], record["group"]) + record["name"] + encoding.ints([offset])
        out += body
    return bytes(out)


def _parameter(records, group: str, name: str) -> dict:
    ids = {r["name"].upper(): -r["group"] for r in records if r["group"] < 0}
    return next(r for r in records if r["group"] == ids[group.encode()] and r["name"].upper() == name.encode())


def rewrite(source, target, processor: str = "intel", integer: bool = False, floats: dict | None = None) -> None:
    """The Intel float C3D file `source` written to `target` for `processor` ("intel", "dec", "sgi"), with integer
    point data if `integer` (and the analog samples rounded to integers), and the float parameters `floats`
    {"GROUP:NAME": value} set first (POINT:RATE also sets the header's rate)."""
    raw = open(source, "rb").read()
    start = 512 * (raw[0] - 1)
    assert raw[start + 3] == PROCESSORS["intel"], f"{source}: not an Intel file"
    points, analog_words = struct.unpack("<hh", raw[2:6])
    first, last = struct.unpack("<HH", raw[6:10])
    scale, = struct.unpack("<f", raw[12:16])
    assert scale < 0, f"{source}: not float data"
    data_block, = struct.unpack("<H", raw[16:18])
    rate, = struct.unpack("<f", raw[20:24])
    records = _records(raw, start)
    for key, value in (floats or {}).items():
        _parameter(records, *key.split(":"))["data"] = struct.pack("<f", value)
        if key == "POINT:RATE":
            rate = value
    words = 4 * points + analog_words
    frames = min(last - first + 1, (len(raw) - 512 * (data_block - 1)) // (4 * words))
    data = np.frombuffer(raw, "<f4", count=frames * words, offset=512 * (data_block - 1)).reshape(frames, words)
    encoding = _Encoding(processor)
    header_scale = scale
    if integer:
        xyz = data[:, :4 * points].reshape(frames, points, 4)
        valid = xyz[:, :, 3] >= 0
        header_scale = np.float32(max(float(np.abs(xyz[:, :, :3][valid]).max(initial=1.0)) / 32000.0, 1e-3))
        _parameter(records, "POINT", "SCALE")["data"] = struct.pack("<f", header_scale)
        stored = np.zeros((frames, points, 4), np.int16)
        stored[:, :, :3] = np.where(valid[..., None], np.rint(xyz[:, :, :3] / header_scale), 0)
        stored[:, :, 3] = np.where(valid, xyz[:, :, 3].astype(np.int32) & 0x7FFF, -1)
        analog = np.clip(np.rint(data[:, 4 * points:]), -32768, 32767).astype(np.int16)
        body = np.concatenate([stored.reshape(frames, -1), analog], axis=1).astype(encoding.order + "i2").tobytes()
    else:
        body = encoding.floats(data)
    parameters = _encoded(records, encoding)
    blocks = (4 + len(parameters) + 511) // 512
    new_data_block = raw[0] + blocks
    header = bytearray(raw[:512])
    header[2:10] = encoding.ints([points, analog_words]) + encoding.ints([first, last], "u2")
    header[10:12] = encoding.ints(np.frombuffer(raw[10:12], "<i2"))
    header[12:16] = encoding.floats([header_scale])
    header[16:18] = encoding.ints([new_data_block], "u2")
    header[18:20] = encoding.ints(np.frombuffer(raw[18:20], "<i2"))
    header[20:24] = encoding.floats([rate])
    header[294:302] = encoding.ints(np.frombuffer(raw[294:302], "<i2"))  # event keys and count
    header[304:376] = encoding.floats(np.frombuffer(raw[304:376], "<f4"))  # event times
    section = bytes([0, 0x50, blocks, PROCESSORS[processor]]) + parameters
    out = bytearray(header) + section + bytes(512 * blocks - len(section))
    out += body + bytes(-len(body) % 512)
    # POINT:DATA_START names the first data block: the parameter section's size changed
    at = out.index(b"DATA_START", 512) + len(b"DATA_START") + 2
    out[at + 2 + out[at + 1]:at + 4 + out[at + 1]] = encoding.ints([new_data_block])
    with open(target, "wb") as handle:
        handle.write(bytes(out))


def with_unlabelled_points_first(source, target, extra: int) -> None:
    """The Intel float C3D file `source` (without analog data) written to `target` with `extra` unlabelled points
    (`*0`, `*1`, ..., every sample a gap) before its own, so that a file of more than 255 points has the labels
    beyond the 255th in POINT:LABELS2, as C3D stores them (its own points last: those are the ones there)."""
    raw = open(source, "rb").read()
    points, analog_words = struct.unpack("<hh", raw[2:6])
    first, last = struct.unpack("<HH", raw[6:10])
    data_block, = struct.unpack("<H", raw[16:18])
    assert analog_words == 0 and raw[512 * (raw[0] - 1) + 3] == PROCESSORS["intel"], source
    records = _records(raw, 512 * (raw[0] - 1))
    frames, total = last - first + 1, points + extra
    own = np.frombuffer(raw, "<f4", count=frames * 4 * points, offset=512 * (data_block - 1))
    body = np.zeros((frames, total, 4), "<f4")
    body[:, :extra, 3] = -1.0
    body[:, extra:] = own.reshape(frames, points, 4)
    labels = _parameter(records, "POINT", "LABELS")
    width = labels["shape"][0]
    every = [f"*{k}".ljust(width).encode() for k in range(extra)] + [
        labels["data"][k * width:(k + 1) * width] for k in range(labels["shape"][1])]
    labels["shape"], labels["data"] = [width, min(total, 255)], b"".join(every[:255])
    group = labels["group"]
    more = [{"length": len(f"LABELS{k + 2}"), "group": group, "name": f"LABELS{k + 2}".encode(), "kind": -1,
             "shape": [width, len(every[at:at + 255])], "data": b"".join(every[at:at + 255]), "description": b""}
            for k, at in enumerate(range(255, total, 255))]
    place = records.index(labels) + 1
    records[place:place] = more
    descriptions = _parameter(records, "POINT", "DESCRIPTIONS")
    descriptions["shape"] = [descriptions["shape"][0], min(total, 255)]
    descriptions["data"] = b" " * (descriptions["shape"][0] * min(total, 255))
    _parameter(records, "POINT", "USED")["data"] = struct.pack("<h", total)
    parameters = _encoded(records, _Encoding("intel"))
    blocks = (4 + len(parameters) + 511) // 512
    new_data_block = raw[0] + blocks
    header = bytearray(raw[:512])
    header[2:4] = struct.pack("<h", total)
    header[16:18] = struct.pack("<H", new_data_block)
    section = bytes([0, 0x50, blocks, PROCESSORS["intel"]]) + parameters
    out = bytearray(header) + section + bytes(512 * blocks - len(section))
    out += body.tobytes() + bytes(-body.nbytes % 512)
    at = out.index(b"DATA_START", 512) + len(b"DATA_START") + 2  # POINT:DATA_START names the first data block
    out[at + 2 + out[at + 1]:at + 4 + out[at + 1]] = struct.pack("<h", new_data_block)
    with open(target, "wb") as handle:
        handle.write(bytes(out))
