"""Malformed GLB heads: every one is a single InputError naming the file and the fault.

Each case starts from a valid file (a small head written with write_glb, or the
bundled sample head), corrupts its JSON or its bytes, and reads it the way a
user's head is read, through load_mesh_visemes.
"""

import json
import math
import struct

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from imagehead.errors import InputError
from imagehead.mesh import gltf, load_mesh_visemes, read_glb, sample_head_path, write_glb

JSON_CHUNK, BIN_CHUNK = 0x4E4F534A, 0x004E4942

# A tetrahedron whose "open" target moves vertex 3: the smallest valid viseme head.
VERTICES = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=float)
FACES = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
TARGETS = np.zeros((2, 4, 3))
TARGETS[1, 3] = [0, -0.5, 0]
# Accessors write_glb makes for it: 0 POSITION, 1 COLOR_0, 2 indices, 3-4 targets, 5-6 animation, then the
# normals: 7 the base's, 8-9 the targets'.
POSITION, COLOUR, INDICES, TARGET0, TARGET1, TIMES, WEIGHTS, NORMAL, NORMAL0, NORMAL1 = range(10)


def split(data):
    """Return the JSON document and the binary chunk of GLB bytes."""
    (json_length,) = struct.unpack_from("<I", data, 12)
    doc = json.loads(data[20:20 + json_length])
    start = 20 + json_length
    (bin_length,) = struct.unpack_from("<I", data, start)
    return doc, bytearray(data[start + 8:start + 8 + bin_length])


def pack(doc, blob=b"", *, text=None):
    """Return GLB bytes holding `doc` (or the raw JSON `text`) and the binary chunk `blob`."""
    text = json.dumps(doc).encode() if text is None else text
    text += b" " * (-len(text) % 4)
    blob = bytes(blob) + b"\0" * (-len(blob) % 4)
    body = struct.pack("<II", len(text), JSON_CHUNK) + text
    if blob:
        body += struct.pack("<II", len(blob), BIN_CHUNK) + blob
    return b"glTF" + struct.pack("<II", 2, 12 + len(body)) + body


@pytest.fixture
def small(tmp_path):
    """A valid small head with colours, two targets and an animation, as (path, doc, blob)."""
    path = tmp_path / "small.glb"
    write_glb(path, VERTICES, FACES, colours=np.full((4, 3), 0.5), targets=TARGETS, target_names=["rest", "open"],
              animation=(np.array([0.0, 0.5, 1.0]), np.array([[1.0, 0], [0, 1], [1, 0]])))
    doc, blob = split(path.read_bytes())
    return path, doc, blob


def view_bytes(doc, accessor):
    """Return the byte offset of `accessor`'s first element in the binary chunk."""
    a = doc["accessors"][accessor]
    return doc["bufferViews"][a["bufferView"]].get("byteOffset", 0) + a.get("byteOffset", 0)


def test_the_small_head_and_the_sample_head_load(small):
    path, doc, _ = small
    v = load_mesh_visemes(path)
    assert v.labels == ("rest", "open") and v.moving.tolist() == [3]
    assert np.allclose(v.geometry("open"), [[0, -0.5, 1]])
    assert len(read_glb(sample_head_path())["targets"]) == 11  # ten visemes and a blink
    assert [a["type"] for a in doc["accessors"]] == ["VEC3", "VEC3", "SCALAR", "VEC3", "VEC3", "SCALAR", "SCALAR",
                                                      "VEC3", "VEC3", "VEC3"]


def set_in(doc, path, value):
    *parents, last = path
    for key in parents:
        doc = doc[key]
    doc[last] = value


def delete(doc, path):
    *parents, last = path
    for key in parents:
        doc = doc[key]
    del doc[last]


MESH0 = ("meshes", 0, "primitives", 0)
JSON_CASES = [
    # Accessors out of range of their buffer view, buffer views out of range of the buffer.
    (("accessors", POSITION, "count"), 10**6, r"accessor 0 \(POSITION\): 1000000 elements of 12 bytes every 12 "
                                              r"from byte 0 need 12000000 bytes; bufferView 0 has 48"),
    (("accessors", POSITION, "byteOffset"), 4, r"accessor 0 \(POSITION\).* need 52 bytes; bufferView 0 has 48"),
    (("accessors", POSITION, "byteOffset"), -4, r"accessor 0 \(POSITION\): 'byteOffset' is -4, not an integer >= 0"),
    (("accessors", INDICES, "count"), 13, r"accessor 2 \(indices\).* need 52 bytes; bufferView 2 has 48"),
    (("bufferViews", 0, "byteOffset"), -8, r"bufferView 0: 'byteOffset' is -8, not an integer >= 0"),
    (("bufferViews", 0, "byteLength"), 10**9, r"bufferView 0 \(bytes 0 to 1000000000\) runs past the end of its "
                                              r"buffer \(\d+ bytes\)"),
    (("bufferViews", 6, "byteOffset"), 10**6, r"bufferView 6 \(bytes 1000000 to \d+\) runs past the end"),
    (("bufferViews", 0, "byteStride"), 2, r"bufferView 0: 'byteStride' is 2, not an integer >= 4"),
    (("bufferViews", 0, "byteStride"), 8, r"bufferView 0: byteStride 8 does not fit .*12-byte elements"),
    (("bufferViews", 0, "buffer"), 1, r"bufferView 0 refers to buffer 1; there are 1"),
    (("buffers", 0, "byteLength"), 10**7, r"buffer 0 declares 10000000 bytes, the binary chunk holds \d+"),
    (("buffers", 0, "uri"), "head.bin", r"buffer 0 is stored outside the file \('head.bin'\); export a self"),
    (("accessors", POSITION, "bufferView"), 99, r"accessor 0 \(POSITION\) refers to bufferView 99; there are 10"),
    ((*MESH0, "attributes", "POSITION"), 42, r"POSITION refers to accessor 42; there are 10"),
    ((*MESH0, "attributes", "POSITION"), "0", r"POSITION refers to accessor \"0\"; there are 10"),
    # Unknown or unsuitable component types and types.
    (("accessors", POSITION, "componentType"), 9999, r"accessor 0 \(POSITION\) has componentType 9999; known: "
                                                     r"5120 \(BYTE\), .*5126 \(FLOAT\)"),
    (("accessors", TARGET1, "componentType"), None, r"accessor 4 \(POSITION of morph target 1\) has "
                                                    r"componentType null"),
    (("accessors", POSITION, "type"), "VEC7", r"accessor 0 \(POSITION\) has type \"VEC7\"; known: SCALAR, VEC2"),
    (("accessors", POSITION, "type"), "SCALAR", r"accessor 0 \(POSITION\) is SCALAR of FLOAT; expected VEC3 of FLOAT"),
    (("accessors", INDICES, "componentType"), 5126, r"accessor 2 \(indices\) is SCALAR of FLOAT; expected SCALAR of "
                                                    r"UNSIGNED_BYTE or UNSIGNED_SHORT or UNSIGNED_INT"),
    # Counts: zero, not an integer, over the limits, unequal.
    (("accessors", POSITION, "count"), 0, r"accessor 0 \(POSITION\): 'count' is 0, not an integer >= 1"),
    (("accessors", POSITION, "count"), True, r"'count' is true, not an integer"),
    (("accessors", POSITION, "count"), 4.0, r"'count' is 4.0, not an integer"),
    (("accessors", POSITION, "count"), 2_000_001, r"accessor 0 \(POSITION\) has 2,000,001 elements, more than the "
                                                  r"2,000,000 imagehead reads \(MAX_VERTICES\)"),
    (("accessors", INDICES, "count"), 12_000_003, r"more than the 12,000,000 imagehead reads \(3 x MAX_FACES\)"),
    (("accessors", TARGET1, "count"), 3, r"morph target 1 has 3 vertices, the mesh 4"),
    (("accessors", COLOUR, "count"), 3, r"COLOR_0 has 3 colours, the mesh 4 vertices"),
    (("accessors", INDICES, "count"), 11, r"11 indices, not a multiple of 3"),
    (("accessors", WEIGHTS, "count"), 5, r"animation 0 sampler 0: 5 weights for 3 keyframes, not a multiple"),
    # Missing or malformed structure.
    (("meshes",), [], r"the file has no meshes"),
    (("meshes", 0, "primitives"), [], r"mesh 0 has no primitives"),
    (("meshes", 0, "primitives"), {"0": 1}, r"mesh 0: 'primitives' is an object, not a JSON array"),
    (("accessors",), {}, r"'accessors' is an object, not a JSON array"),
    (("accessors", POSITION), [1, 2], r"accessor 0 is an array of 2, not a JSON object"),
    ((*MESH0, "mode"), 1, r"primitive 0 of mesh 0 has mode 1; imagehead reads triangles \(mode 4\)"),
    ((*MESH0, "targets"), [{"POSITION": TARGET0}] * 300, r"300 morph targets, more than the 256 imagehead reads"),
    (("meshes", 0, "extras", "targetNames"), ["rest", 7], r"extras.targetNames is an array of 2, not a list of str"),
    (("extensionsRequired",), ["KHR_draco_mesh_compression"], r"compressed with KHR_draco_mesh_compression, which "
                                                              r"imagehead does not decode; export the GLB without"),
    (("animations", 0, "channels", 0, "sampler"), 5, r"animation 0 channel 0 refers to sampler 5; there are 1"),
    (("animations", 0, "samplers", 0, "input"), POSITION, r"accessor 0 \(animation 0 sampler 0 input\) is VEC3 of "
                                                          r"FLOAT; expected SCALAR of FLOAT"),
]


@pytest.mark.parametrize(("where", "value", "message"), JSON_CASES,
                         ids=[f"{'.'.join(map(str, w))}={str(v)[:20]}" for w, v, _ in JSON_CASES])
def test_malformed_json_fields(small, tmp_path, where, value, message):
    path, doc, blob = small
    set_in(doc, where, value)
    bad = tmp_path / "bad.glb"
    bad.write_bytes(pack(doc, blob))
    with pytest.raises(InputError, match=r"^'" + str(bad).replace("\\", "\\\\") + r"': .*" + message):
        load_mesh_visemes(bad)


@pytest.mark.parametrize(("where", "message"), [
    ((*MESH0, "attributes", "POSITION"), r"primitive 0 of mesh 0 has no POSITION attribute"),
    ((*MESH0, "attributes"), r"primitive 0 of mesh 0 has no 'attributes'"),
    (("meshes",), r"the file has no meshes"),
    (("accessors", POSITION, "count"), r"accessor 0 \(POSITION\): 'count' is null, not an integer >= 1"),
    (("bufferViews", 0, "byteLength"), r"bufferView 0: 'byteLength' is null"),
    (("buffers",), r"bufferView 0 refers to buffer 0; there are 0|the file has no buffers"),
])
def test_missing_json_fields(small, tmp_path, where, message):
    path, doc, blob = small
    delete(doc, where)
    bad = tmp_path / "bad.glb"
    bad.write_bytes(pack(doc, blob))
    with pytest.raises(InputError, match=message):
        load_mesh_visemes(bad)


def test_indices_outside_the_vertices(small, tmp_path):
    path, doc, blob = small
    struct.pack_into("<I", blob, view_bytes(doc, INDICES) + 4 * 5, 99)
    (tmp_path / "bad.glb").write_bytes(pack(doc, blob))
    with pytest.raises(InputError, match=r"bad.glb': index 99 \(at position 5\) is out of range for 4 vertices"):
        load_mesh_visemes(tmp_path / "bad.glb")


def test_indices_outside_the_sample_head(tmp_path):
    doc, blob = split(sample_head_path().read_bytes())
    indices = doc["meshes"][0]["primitives"][0]["indices"]
    struct.pack_into("<I", blob, view_bytes(doc, indices), 2**32 - 1)
    (tmp_path / "head.glb").write_bytes(pack(doc, blob))
    n = len(read_glb(sample_head_path())["vertices"])
    with pytest.raises(InputError, match=rf"index 4294967295 \(at position 0\) is out of range for {n} vertices"):
        load_mesh_visemes(tmp_path / "head.glb")


@pytest.mark.parametrize(("accessor", "value", "message"), [
    (POSITION, math.nan, r"accessor 0 \(POSITION\) holds NaN or infinite values \(element 0 is \[nan, 0.0, 0.0\]\)"),
    (TARGET1, math.inf, r"accessor 4 \(POSITION of morph target 1\) holds NaN or infinite values"),
    (TIMES, -math.inf, r"accessor 5 \(animation 0 sampler 0 input\) holds NaN or infinite"),
])
def test_nan_and_infinite_values(small, tmp_path, accessor, value, message):
    path, doc, blob = small
    struct.pack_into("<f", blob, view_bytes(doc, accessor), value)
    (tmp_path / "bad.glb").write_bytes(pack(doc, blob))
    with pytest.raises(InputError, match=message):
        load_mesh_visemes(tmp_path / "bad.glb")


def test_truncated_sample_head(tmp_path):
    data = sample_head_path().read_bytes()
    for keep in (len(data) // 2, len(data) - 1, 100, 13):
        (tmp_path / "cut.glb").write_bytes(data[:keep])
        with pytest.raises(InputError, match=rf"cannot read '.*cut.glb' as GLB: truncated: the header gives "
                                             rf"{len(data)} bytes, the file has {keep}$"):
            load_mesh_visemes(tmp_path / "cut.glb")


def container_cases():
    small_doc = {"asset": {"version": "2.0"}}
    return [
        (b"", r"it does not start with 'glTF' \(it starts with b''\)"),
        (b"PK\x03\x04" + b"\0" * 40, r"it does not start with 'glTF' \(it starts with b'PK\\x03\\x04'\)"),
        (b'{"asset": {"version": "2.0"}}', r"it is a JSON \(.gltf\) file; export the mesh as binary glTF \(.glb\)"),
        (b"glTF\x02\x00", r"truncated: 6 bytes, shorter than the 12-byte header"),
        (b"glTF" + struct.pack("<II", 1, 12), r"container version 1; imagehead reads glTF 2"),
        (pack(small_doc) + b"junk", r"trailing bytes: the header gives \d+ bytes, the file has \d+"),
        (b"glTF" + struct.pack("<IIII", 2, 24, 99, JSON_CHUNK) + b"{}  ", r"truncated: a 99-byte chunk at byte 12 runs past the end \(24 bytes\)"),
        (b"glTF" + struct.pack("<III", 2, 16, 4), r"truncated: chunk header at byte 12 runs past the end \(16 bytes\)"),
        (b"glTF" + struct.pack("<IIII", 2, 24, 4, BIN_CHUNK) + b"\0" * 4, r"the first chunk is not the JSON chunk"),
        (b"glTF" + struct.pack("<II", 2, 12), r"the first chunk is not the JSON chunk"),
        (pack(None, text=b"{not json"), r"the JSON chunk is not valid JSON \(Expecting property name"),
        (pack(None, text=b"[" * 100_000 + b"]" * 100_000), r"the JSON chunk is nested too deeply$"),
        (pack(None, text=b'{"a": {"b": ' * 100_000 + b"1" + b"}" * 200_000), r"the JSON chunk is nested too deeply"),
        (pack(None, text=b'{"count": ' + b"9" * 5000 + b"}"), r"the JSON chunk holds a number of thousands of digits"),
        (pack(None, text=b"\xff\xfe{}"), r"the JSON chunk is not UTF-8 \(invalid start byte at byte 0\)"),
        (pack(None, text=b"[]"), r"the JSON chunk holds a list, not an object"),
    ]


@pytest.mark.parametrize(("data", "message"), container_cases(), ids=range(len(container_cases())))
def test_not_a_glb(tmp_path, data, message):
    (tmp_path / "bad.glb").write_bytes(data)
    with pytest.raises(InputError, match=r"cannot read '.*bad.glb' as GLB: " + message):
        load_mesh_visemes(tmp_path / "bad.glb")


def test_no_binary_chunk_and_a_directory(small, tmp_path):
    path, doc, _ = small
    (tmp_path / "bad.glb").write_bytes(pack(doc))
    with pytest.raises(InputError, match=r"bad.glb': buffer 0 has no binary chunk to refer to"):
        load_mesh_visemes(tmp_path / "bad.glb")
    (tmp_path / "dir.glb").mkdir()
    with pytest.raises(InputError, match=r"mesh '.*dir.glb' is not a file"):
        load_mesh_visemes(tmp_path / "dir.glb")


def test_repeated_viseme_names(small, tmp_path):
    path, doc, blob = small
    doc["meshes"][0]["extras"]["targetNames"] = ["open", "open"]
    (tmp_path / "bad.glb").write_bytes(pack(doc, blob))
    with pytest.raises(InputError, match=r"bad.glb': morph targets named \['open'\] more than once"):
        load_mesh_visemes(tmp_path / "bad.glb")


def test_strided_sparse_and_quantised_data_read_as_the_spec_says(small, tmp_path):
    """Valid files other writers make: interleaved views, sparse targets, normalised colours, no indices."""
    path, doc, blob = small
    # Interleave POSITION with padding: 16-byte stride over a new view.
    strided = np.zeros((4, 4), dtype="<f4")
    strided[:, :3] = VERTICES
    sparse_index = np.array([3], dtype="<u2").tobytes() + b"\0\0"
    sparse_value = np.array([[0, -0.5, 0]], dtype="<f4").tobytes()
    colours = np.array([[255, 0, 0, 255]] * 4, dtype="<u1").tobytes()
    start = len(blob)
    blob += strided.tobytes() + sparse_index + sparse_value + colours
    doc["bufferViews"] += [{"buffer": 0, "byteOffset": start, "byteLength": 64, "byteStride": 16},
                           {"buffer": 0, "byteOffset": start + 64, "byteLength": 4},
                           {"buffer": 0, "byteOffset": start + 68, "byteLength": 12},
                           {"buffer": 0, "byteOffset": start + 80, "byteLength": 16}]
    doc["buffers"][0]["byteLength"] = len(blob)
    n = len(doc["bufferViews"])
    doc["accessors"] += [{"bufferView": n - 4, "componentType": 5126, "count": 4, "type": "VEC3"},
                         {"componentType": 5126, "count": 4, "type": "VEC3", "sparse": {
                             "count": 1, "indices": {"bufferView": n - 3, "componentType": 5123},
                             "values": {"bufferView": n - 2}}},
                         {"bufferView": n - 1, "componentType": 5121, "normalized": True, "count": 4, "type": "VEC4"}]
    m = len(doc["accessors"])
    primitive = doc["meshes"][0]["primitives"][0]
    primitive["attributes"] = {"POSITION": m - 3, "COLOR_0": m - 1}
    primitive["targets"][1] = {"POSITION": m - 2}
    (tmp_path / "other.glb").write_bytes(pack(doc, blob))
    data = read_glb(tmp_path / "other.glb")
    assert np.array_equal(data["vertices"], VERTICES) and np.array_equal(data["targets"], TARGETS)
    assert np.array_equal(data["colours"], [[1, 0, 0]] * 4)
    # No indices: consecutive vertices are triangles; a count not a multiple of 3 has none.
    del primitive["indices"]
    (tmp_path / "soup.glb").write_bytes(pack(doc, blob))
    with pytest.raises(InputError, match=r"no indices and 4 vertices, not a multiple of 3"):
        read_glb(tmp_path / "soup.glb")
    # Sparse indices out of range.
    primitive["indices"] = INDICES
    struct.pack_into("<H", blob, start + 64, 7)
    (tmp_path / "sparse.glb").write_bytes(pack(doc, blob))
    with pytest.raises(InputError, match=r"accessor 11 \(POSITION of morph target 1\): sparse index 7 is out of "
                                         r"range for 4 elements"):
        read_glb(tmp_path / "sparse.glb")


@pytest.mark.parametrize(("changes", "message"), [
    ({"vertices": np.full((4, 3), np.nan)}, r"vertices hold NaN or infinite values"),
    ({"vertices": np.full((4, 3), 1e39)}, r"vertices hold NaN or infinite values"),
    ({"vertices": np.zeros((4, 2))}, r"vertices have shape \(4, 2\), expected \(n, 3\)"),
    ({"faces": FACES + 1}, r"faces index vertices 1 to 4; there are 4"),
    ({"faces": np.zeros((0, 3), dtype=int)}, r"faces have shape \(0, 3\)"),
    ({"faces": FACES.astype(float)}, r"expected \(m, 3\) integers"),
    ({"targets": TARGETS[:, :3]}, r"targets have shape \(2, 3, 3\), expected \(k, \*\(4, 3\)\)"),
    ({"target_names": ["rest"]}, r"1 target names for 2 targets"),
    ({"colours": np.ones((3, 3))}, r"colours have shape \(3, 3\), expected \(4, 3\)"),
])
def test_write_glb_refuses_what_read_glb_would(tmp_path, changes, message):
    args = {"vertices": VERTICES, "faces": FACES, "targets": TARGETS, "target_names": ["rest", "open"]} | changes
    with pytest.raises(InputError, match=message):
        write_glb(tmp_path / "out.glb", **args)
    assert not list(tmp_path.iterdir())


finite = st.floats(-1e6, 1e6, allow_nan=False, width=32)


@st.composite
def meshes(draw):
    n = draw(st.integers(3, 12))
    k = draw(st.integers(0, 3))
    f = draw(st.integers(0, 6))
    return {
        "vertices": np.array(draw(st.lists(st.tuples(finite, finite, finite), min_size=n, max_size=n))),
        "faces": np.array(draw(st.lists(st.tuples(*[st.integers(0, n - 1)] * 3), min_size=1, max_size=8))),
        "colours": draw(st.none() | st.just(np.linspace(0, 1, 3 * n).reshape(n, 3))),
        "targets": np.array(draw(st.lists(st.tuples(finite, finite, finite), min_size=k * n, max_size=k * n)))
        .reshape(k, n, 3),
        "target_names": [f"t{i}" for i in range(k)],
        "animation": None if f == 0 or k == 0 else (np.arange(f) / 25.0, np.linspace(0, 1, f * k).reshape(f, k)),
    }


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(mesh=meshes())
def test_write_then_read_round_trips(tmp_path, mesh):
    path = tmp_path / "round.glb"
    write_glb(path, **mesh)
    data = read_glb(path)
    assert np.array_equal(data["vertices"], mesh["vertices"].astype(np.float32))
    assert np.array_equal(data["faces"], mesh["faces"])
    assert np.array_equal(data["targets"], mesh["targets"].astype(np.float32))
    assert data["target_names"] == mesh["target_names"]
    if mesh["colours"] is None:
        assert data["colours"] is None
    else:
        assert np.array_equal(data["colours"], mesh["colours"].astype(np.float32))
    if mesh["animation"] is None:
        assert data["animation"] is None
    else:
        for read, written in zip(data["animation"], mesh["animation"], strict=True):
            assert np.array_equal(read, written.astype(np.float32))


def paths(doc, prefix=()):
    """Every path to a value inside the JSON document."""
    items = doc.items() if isinstance(doc, dict) else enumerate(doc) if isinstance(doc, list) else ()
    for key, value in items:
        yield (*prefix, key)
        yield from paths(value, (*prefix, key))


json_values = st.one_of(st.integers(-2, 10), st.integers(-(2**64), 2**64), st.sampled_from([5126, 5125, 5121, 9999]),
                        st.none(), st.booleans(), st.floats(), st.text(max_size=5),
                        st.sampled_from(["VEC3", "SCALAR", "MAT4", "weights"]), st.just([]), st.just({}),
                        st.lists(st.integers(-1, 8), max_size=3))


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_any_corrupted_field_or_byte_is_an_input_error_or_reads(small, tmp_path, data):
    """Fuzz: replace up to three JSON values and flip up to three binary bytes; never another exception."""
    path, doc, blob = small
    doc, blob = json.loads(json.dumps(doc)), bytearray(blob)
    for _ in range(data.draw(st.integers(1, 3))):
        where = data.draw(st.sampled_from(list(paths(doc))))
        set_in(doc, where, data.draw(json_values))
    for _ in range(data.draw(st.integers(0, 3))):
        blob[data.draw(st.integers(0, len(blob) - 1))] = data.draw(st.integers(0, 255))
    raw = pack(doc, blob)
    if data.draw(st.booleans()):
        raw = raw[:data.draw(st.integers(0, len(raw)))]
    bad = tmp_path / "fuzz.glb"
    bad.write_bytes(raw)
    try:
        read_glb(bad)
    except InputError as exc:
        assert "fuzz.glb" in str(exc) and "\n" not in str(exc)


def test_decoding_budget(small, monkeypatch):
    """Accessors can share bytes, so what one file may decode in all is bounded too."""
    monkeypatch.setattr(gltf, "MAX_VALUES", 40)
    with pytest.raises(InputError, match=r"small.glb': accessor 3 \(POSITION of morph target 0\) would take the "
                                         r"numbers decoded from the file past 40 \(MAX_VALUES\)"):
        load_mesh_visemes(small[0])


def test_limits_are_documented():
    assert (gltf.MAX_VERTICES, gltf.MAX_FACES, gltf.MAX_TARGETS) == (2_000_000, 4_000_000, 256)
    assert "MAX_VERTICES" in read_glb.__doc__ and "MAX_KEYFRAMES" in gltf.__doc__
