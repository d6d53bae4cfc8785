"""The compiled byte passes (trajgen.gcode.fastscan) against the parser's numpy passes.

``clean_text`` and ``read_words`` are short cuts of ``_Parser._cleaned`` and ``_Parser.words``:
where they read a program they must give the same bytes and the same arrays bit for bit (values
as ``strtod`` rounds them), where they do not they must say so (None), and a program parsed with
them must be the same Program, or fail with the same error, as without them.
"""

from __future__ import annotations

import os
import sys
from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from trajgen import GCodeError
from trajgen import ngc
from trajgen.gcode import fastscan, parse
from trajgen.gcode import parser as g
from trajgen.gcode.scan import _byte_classes, _first_bad_line

from conftest import corpus_dir

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
from gen_program import cam_like_program  # noqa: E402

pytestmark = pytest.mark.skipif(fastscan._compiled() is None, reason="numba not installed")
NEVER = 1 << 62  # a MIN_BYTES that keeps every program on the numpy passes


@pytest.fixture
def compiled(monkeypatch):
    """The compiled passes on every program, however short."""
    monkeypatch.setattr(fastscan, "MIN_BYTES", 0)


def _numpy_words(data: bytes):
    """The words of a cleaned chunk by the parser's passes, None where a line is malformed."""
    if _first_bad_line(data, _byte_classes(data)) is not None:
        return None
    letters, values, line, n_lines = g._Parser("").words(data)
    if not letters.size:  # fromstring reads a lone blank as [-1.0]; no word reads it
        values = values[:0]
    return letters, values, line, n_lines


def _assert_same_words(a, b):
    for x, y in zip(a[:3], b[:3]):
        assert x.dtype == y.dtype and x.shape == y.shape
        assert np.array_equal(x.view(np.uint8), y.view(np.uint8))  # bits, -0.0 included
    assert a[3] == b[3]


def _in_fast_path(number: str) -> bool:
    """Whether Clinger's fast path reads ``number`` (else it goes to strtod in one batch)."""
    digits = number.lstrip("+-")
    whole, _, decimals = digits.partition(".")
    return int(whole + decimals or "0") <= 1 << 53 and len(decimals) <= 22


numbers = st.builds(
    lambda sign, whole, dot, decimals: sign + whole + dot + decimals,
    st.sampled_from(["", "-", "+"]),
    st.text("0123456789", max_size=18),
    st.sampled_from(["", "."]),
    st.text("0123456789", max_size=24),
).filter(lambda s: any(c.isdigit() for c in s))


def _settings(n: int):
    return settings(max_examples=n, deadline=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture])


@_settings(400)
@given(st.lists(numbers, min_size=1, max_size=12))
def test_values_are_bit_for_bit_what_strtod_gives(compiled, nums):
    data = "\n".join(f"X{n}" for n in nums).encode()
    fast = fastscan.read_words(data)
    assert fast is not None  # every well-formed number is read, in the fast path or not
    expected = np.array([float(n) for n in nums])
    assert np.array_equal(fast[1].view(np.int64), expected.view(np.int64))
    _assert_same_words(fast, _numpy_words(data))


def test_values_at_the_edges_of_the_fast_path(compiled):
    edge = ["9007199254740992", "9007199254740993", "0.0000000000000000000001",
            "0.00000000000000000000001", "-0", "-0.0", "+.5", "1.", "0.1", "0.3", "123456.789012",
            "4503599627370497.5", "000000000000000000000000012.5", "46.406499999999994",
            "-1.8119999999999994", "9" * 400, "-" + "9" * 400 + ".5"]
    assert {_in_fast_path(n) for n in edge} == {True, False}
    data = "".join(f"X{n}" for n in edge).encode()
    fast = fastscan.read_words(data)
    expected = np.array([float(n) for n in edge])  # the last two: inf, -inf
    assert np.array_equal(fast[1].view(np.int64), expected.view(np.int64))
    _assert_same_words(fast, _numpy_words(data))


_LINE_BYTES = st.sampled_from(list("GXYZIJFMN0123456789.+-") + ["\n", "e", "#", " ", "\xff"])


@_settings(400)
@given(st.lists(_LINE_BYTES, max_size=60).map("".join))
def test_words_agree_with_the_numpy_passes_or_hand_back(compiled, text):
    data = text.encode("latin-1")
    fast, slow = fastscan.read_words(data), _numpy_words(data)
    if slow is None:
        assert fast is None  # a malformed line is left to the passes that explain it
    else:
        _assert_same_words(fast, slow)


_WORD_LINES = st.lists(st.lists(st.tuples(st.sampled_from("GXYZIJKFPQNSMT"),
                                           st.integers(-5000, 5000)), max_size=6), max_size=30)


@_settings(300)
@given(_WORD_LINES)
def test_spreading_words_over_lines_agrees_with_the_numpy_passes(compiled, lines):
    data = "\n".join("".join(f"{c}{v / 100}" for c, v in ln) for ln in lines).encode()
    words = fastscan.read_words(data)
    letters, values, wline, n_lines = words
    lidx = g._LETTER_LUT[letters]
    single = ~((letters == ord("G")) | (letters == ord("M"))) & g._KNOWN_LETTER[letters]
    parser = g._Parser("")
    P1, V1, first1 = parser._spread(lidx, single, wline, values, n_lines)
    P2, V2, first2 = parser._spread_compiled(lidx, single, wline, values, n_lines)
    assert first1 == first2
    assert P1.keys() == P2.keys()
    for c in P1:
        assert np.array_equal(P1[c], P2[c]) and P1[c].dtype == P2[c].dtype, c
        if first1 < 0:  # with a repeat the parser raises before reading any value
            assert np.array_equal(V1[c].view(np.int64), V2[c].view(np.int64)), c


_TEXT_BYTES = st.sampled_from(list("G1X-2.5Y(;)%/ \t\fOo[#\n") + ["ab", "\n%", "\n/", "é"])


@_settings(600)
@given(st.lists(_TEXT_BYTES, max_size=50).map("".join))
def test_cleaning_agrees_with_the_numpy_passes_or_hands_back(compiled, text):
    fast = g._Parser(text)
    with pytest.MonkeyPatch.context() as m:
        m.setattr(fastscan, "MIN_BYTES", NEVER)
        slow = g._Parser(text)
        slow_clean = slow.clean()
    plain = fast.plain()
    if fast._clean is not None:  # the compiled pass read it
        assert fast.clean() == slow_clean
        assert fast.notes == slow.notes
        assert fast._newlines == slow._newlines == text.count("\n")
    if plain:
        assert not ngc.needs_interpreter(fast.text)
    if not any(c in text for c in "([Oo"):
        assert fast._clean is not None


def _assert_same_program(a, b):
    assert not isinstance(a, str) and not isinstance(b, str), (a, b)
    for f in fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and x.shape == y.shape, f.name
            assert np.array_equal(x.view(np.uint8), y.view(np.uint8)), f.name  # bits, NaN too
        else:
            assert x == y, f.name


def _both(source, monkeypatch, **kw):
    """(Program or error text) with the compiled passes on every chunk, and without them."""
    out = []
    for min_bytes in (0, NEVER):
        with monkeypatch.context() as m:
            m.setattr(fastscan, "MIN_BYTES", min_bytes)
            try:
                out.append(parse(source, **kw))
            except GCodeError as err:
                out.append(str(err))
    return out


@pytest.mark.parametrize("bad", [
    "G1 X1.2.3 F10", "G1 X. F10", "G1 X- F10", "G1 X--1 F10", "G1 X1 (unclosed\n",
    "G1 X1 (a (b) c)", "G1 X1 F10 Y1e5", "G1 X1 F10\nG1 X99999999999999999999999", "G1 X1 F10 #1",
    "G1 X1 F10 ]", "G1 X1 F10 Q", "G1 Y1 X2 Y3 X4 F1", "G1 X1 F1\nM3 S1 S2 T1 T2", "G1 X+", "G1 X1 F\xe9", "G1 X1 F10\nG1 X2 X3", "G5 X1",
    "G1 X0.00000000000000000000000001 F10", "G1 X9007199254740993 F1", "O100\nG1 X1 F1",
])
def test_malformed_programs_fail_with_the_same_error(bad, monkeypatch):
    text = f"G21 G90\nG0 X0 Y0\n{bad}\nM2\n"
    fast, slow = _both(text, monkeypatch)
    if isinstance(slow, str):
        assert fast == slow
    else:
        _assert_same_program(fast, slow)


@pytest.mark.parametrize("chunk", [1 << 20, 4096])
def test_generated_program_is_the_same_with_and_without_the_compiled_passes(chunk, monkeypatch):
    monkeypatch.setattr(g, "_CHUNK_BYTES", chunk)
    text = cam_like_program(20_000, seed=5)
    text = text.replace("G1 Z-1.0", "g1 z-1.0\t").replace("G0 Z5.0 (retract",
                                                                "/G0 X5\nG0 Z5.0 (retract")
    fast, slow = _both(text, monkeypatch)
    _assert_same_program(fast, slow)
    assert fast.notes == slow.notes and "block-deleted lines ('/') skipped" in fast.notes


CORPUS = corpus_dir()


def _corpus():
    if CORPUS is None:
        return []
    return sorted(p for p in CORPUS.rglob("*")
                  if p.suffix.lower() in (".ngc", ".nc", ".tap", ".gcode"))


@pytest.mark.skipif(CORPUS is None, reason="shared corpus not found")
@pytest.mark.parametrize("path", _corpus(), ids=lambda p: p.name)
def test_corpus_program_is_the_same_with_and_without_the_compiled_passes(path, monkeypatch):
    fast, slow = _both(os.fspath(path), monkeypatch)
    if isinstance(slow, str) or isinstance(fast, str):
        assert fast == slow
    else:
        _assert_same_program(fast, slow)


def test_move_arrays_grow_when_later_chunks_are_denser(monkeypatch):
    """The first chunk (comments) predicts few moves; the arrays grow and the moves stay."""
    text = "G21 G90\n" + "(setup comment line)\n" * 2000 + cam_like_program(6000, seed=7)
    whole = parse(text)
    monkeypatch.setattr(g, "_CHUNK_BYTES", 2048)
    rooms = []
    add = g._Moves.add

    def spy(self, part, chunk_bytes):
        add(self, part, chunk_bytes)
        rooms.append(len(self.out["kind"]))

    monkeypatch.setattr(g._Moves, "add", spy)
    chunked = parse(text)
    assert rooms[-1] > rooms[0]  # it grew
    _assert_same_program(whole, chunked)


def test_a_cold_process_loads_the_compiled_passes_only_for_a_long_program(monkeypatch):
    monkeypatch.setattr(fastscan, "_COMPILED", [])  # as in a process that has not loaded them
    data = b"G1X1.5\n" * 100_000
    assert fastscan.read_words(data) is None and fastscan.clean_text(data) is None
    assert fastscan._COMPILED == []  # numba not even imported for it
    assert fastscan.read_words(data, program_bytes=fastscan.COLD_MIN_BYTES) is not None
    assert fastscan.clean_text(data) is not None  # loaded now: the short threshold holds


def test_lowered_program_with_language_in_a_dropped_line_is_read_by_the_compiled_passes(
        compiled, monkeypatch):
    # the lowered text of canon keeps a '%' line with an 'o' in it (dropped as framing, flagged
    # as language: not plain); the compiled cleaning's bytes are still the ones to read
    text = "G21 G90 G0 X0 Y0 Z5\n% spindle on\nG92 X1\nG1 X2 Y1 F100\nX3\nM2\n"
    fast = parse(text)
    monkeypatch.setattr(fastscan, "MIN_BYTES", NEVER)
    slow = parse(text)
    np.testing.assert_array_equal(fast.end, slow.end)
    assert fast.notes == slow.notes and len(fast) == 3
