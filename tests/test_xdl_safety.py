"""Hostile and broken XDL input: clear errors at a place, never a crash, never a blow-up."""

import random

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from chembt.errors import InputError
from chembt.resources import tree_file
from chembt.xdl import STEP_TYPES, Experiment, parse_file, parse_string

VALID = tree_file("solubility_nacl.xdl").read_bytes()


def refuse(data, source="f.xdl"):
    with pytest.raises(InputError) as info:
        parse_string(data, source=source)
    return info.value.diagnostics


def test_entity_bomb_is_refused_before_parsing():
    bomb = b'<?xml version="1.0"?>\n<!DOCTYPE z [\n <!ENTITY a "aaaaaaaaaa">\n'
    bomb += b"".join(b' <!ENTITY a%d "%s">\n' % (i + 1, (b"&a%d;" % i if i else b"&a;") * 10) for i in range(12))
    bomb += b"]>\n<Synthesis>&a12;</Synthesis>\n"
    (diagnostic,) = refuse(bomb)
    assert (diagnostic.location.line, diagnostic.location.column) == (2, 1)
    assert "<!DOCTYPE> is not allowed in XDL" in diagnostic.message


def test_external_entity_is_not_fetched(tmp_path):
    secret = tmp_path / "secret.txt"
    secret.write_text("TOPSECRET")
    xxe = f'<!DOCTYPE s [<!ENTITY x SYSTEM "file://{secret}">]><Synthesis>&x;</Synthesis>'
    (diagnostic,) = refuse(xxe)
    assert "TOPSECRET" not in diagnostic.message and "not allowed" in diagnostic.message


def test_deep_nesting_is_bounded():
    for depth in (100, 5000):
        text = "<Synthesis><Procedure>" + "<Repeat>" * depth + "</Repeat>" * depth + "</Procedure></Synthesis>"
        (diagnostic,) = refuse(text)
        assert "nested too deeply" in diagnostic.message and diagnostic.location.line == 1


@pytest.mark.parametrize(
    "data, message, line",
    [
        (b"", "empty file", 1),
        (b"  \n\t\n", "empty file", 1),
        (b"<Synthesis>\x00</Synthesis>", "binary data (a NUL byte)", 1),
        ('<Synthesis>\n<Metadata d="café"/></Synthesis>'.encode("latin-1"), "byte 0xe9 is not valid UTF-8", 2),
        (VALID[: len(VALID) // 2], "truncated?", None),
        (b"<Synthesis><Hardware></Synthesis>", "malformed XML: Opening and ending tag mismatch", 1),
        (b'<?xml version="1.0" encoding="klingon"?><Synthesis/>', "unknown encoding", 1),
    ],
)
def test_broken_input_names_the_place(data, message, line):
    (diagnostic,) = refuse(data)
    assert message in diagnostic.message
    assert diagnostic.location.file == "f.xdl"
    if line is not None:
        assert diagnostic.location.line == line


def test_declared_encodings_and_utf16_are_read():
    latin = '<?xml version="1.0" encoding="ISO-8859-1"?><Synthesis><Metadata d="café"/><Procedure><Wait time="1"/></Procedure></Synthesis>'
    assert parse_string(latin.encode("latin-1")).metadata["d"] == "café"
    utf16 = "\ufeff" + VALID.decode("utf-8")
    assert len(parse_string(utf16.encode("utf-16-le")).steps) == 2


def test_file_level_errors(tmp_path):
    huge = tmp_path / "huge.xdl"
    huge.write_bytes(b"<Synthesis>" + b" " * (5 * 1024 * 1024) + b"</Synthesis>")
    with pytest.raises(InputError, match="an XDL file is at most"):
        parse_file(huge)
    with pytest.raises(InputError, match="is a directory"):
        parse_file(tmp_path)
    with pytest.raises(InputError, match="no such file"):
        parse_file(tmp_path / "missing.xdl")


def _outcome(data) -> None:
    try:
        result = parse_string(data, source="fuzz.xdl")
    except InputError as exc:
        assert exc.diagnostics and all(d.location.file == "fuzz.xdl" and d.message for d in exc.diagnostics)
    else:
        assert isinstance(result, Experiment)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.binary(max_size=400))
def test_fuzz_random_bytes(data):
    _outcome(data)


@settings(max_examples=150, deadline=None)
@given(
    st.lists(st.tuples(st.integers(0, len(VALID)), st.integers(0, 40), st.binary(max_size=12)), min_size=1, max_size=6)
)
def test_fuzz_mutations_of_a_valid_file(edits):
    data = bytearray(VALID)
    for position, cut, insert in edits:
        position = min(position, len(data))
        data[position : position + cut] = insert
    _outcome(bytes(data))


_TAGS = sorted(STEP_TYPES) + ["Prep", "Banana"]
_ATTRS = [
    "vessel",
    "reagent",
    "volume",
    "mass",
    "time",
    "temp",
    "repeats",
    "pid",
    "quantity",
    "x.role",
    "param.time",
    "stir",
]
_VALUES = ["dish", "water", "10 mL", "-1", "5 g", "60°C", "all", "true", "", "2h", "1e999", "NaN", "t", "solvent"]


@st.composite
def _procedures(draw, depth=0):
    items = []
    for _ in range(draw(st.integers(0, 4))):
        tag = draw(st.sampled_from(_TAGS))
        attrs = draw(st.dictionaries(st.sampled_from(_ATTRS), st.sampled_from(_VALUES), max_size=4))
        text = " ".join(f'{k}="{v}"' for k, v in attrs.items())
        inner = draw(_procedures(depth + 1)) if depth < 2 and draw(st.booleans()) else ""
        items.append(f"<{tag} {text}>{inner}</{tag}>")
    return "".join(items)


@settings(max_examples=120, deadline=None)
@given(_procedures())
def test_fuzz_structured_procedures(procedure):
    text = (
        '<Synthesis><Hardware><Component id="dish"/></Hardware><Reagents><Reagent name="water" role="solvent"/></Reagents>'
        '<Parameters><Parameter id="t" type="time" value="5 s"/></Parameters>'
        f"<Procedure>{procedure}</Procedure></Synthesis>"
    )
    _outcome(text)


def test_random_truncations_never_crash():
    rng = random.Random(7)
    for _ in range(60):
        _outcome(VALID[: rng.randrange(len(VALID))])
