"""Fuzzing ``parse_bvh``: whatever the text, it returns a Motion or raises BVHError."""

from __future__ import annotations

import os

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from retargetkit.formats.bvh import parse_bvh
from retargetkit.errors import BVHError
from retargetkit.kinematics.motion import Motion

from conftest import bvh_text

# Hips -> Spine -> Head (position channels too, another rotation order) -> End Site; Hips -> Leg (one channel)
VALID = bvh_text(("Hips", "0.0 90.0 0.0", "Xposition Yposition Zposition Zrotation Xrotation Yrotation", [
    ("Spine", "0 10 0", "Zrotation Xrotation Yrotation", [
        ("Head", "0 5 1", "Xposition Yposition Zposition Yrotation Xrotation Zrotation", "0 3 0")]),
    ("Leg", "5 -10 0", "Xrotation", []),
]), "0.0333333", ["0 90 0 0 0 0 1 2 3 0 5 1 10 20 30 45", "1 91 0 10 0 0 1 2 3 0 5 1 10 20 30 -45",
                  "2 92 0 20 0 90 1 2 3 0 5 1 10 20 30 90"])
VALID_LINES = VALID.splitlines()
VALID_TOKENS = VALID.split()

KEYWORDS = ["HIERARCHY", "ROOT", "JOINT", "End", "Site", "{", "}", "OFFSET", "CHANNELS", "MOTION", "Frames:",
            "Frame", "Time:", "Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation"]
NUMBERS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(min_value=-10**30, max_value=10**30).map(str),
    st.sampled_from(["nan", "-nan", "inf", "-inf", "Infinity", "1e308", "1e309", "-1e400", "1e-320", "0", "-0",
                     "3", "6", "0x10", "1_000", "1e", ".", "-", "+", "٣", "9" * 400]),
)
TOKENS = st.one_of(NUMBERS, st.sampled_from(KEYWORDS + VALID_TOKENS),
                   st.text(alphabet=st.characters(blacklist_categories=("Cs",)), min_size=1, max_size=6))
SEPARATORS = st.sampled_from([" ", "\t", "\n", "\r\n", "\r", "  ", "\x0c", "\x85", "\u2028", "\x00", ""])

#: examples per test; raise for a longer hunt, e.g. ``RETARGETKIT_FUZZ_EXAMPLES=20000 pytest tests/test_bvh_fuzz.py``
MAX_EXAMPLES = int(os.environ.get("RETARGETKIT_FUZZ_EXAMPLES", "300"))
SETTINGS = settings(max_examples=MAX_EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def physical_lines(text: str) -> int:
    """Lines as an editor counts them (LF or CRLF; CR only in a file without LF)."""
    text = text.replace("\r\n", "\n")
    sep = "\n" if "\n" in text or "\r" not in text else "\r"
    return max(1, len(text.split(sep)) - (1 if text.endswith(sep) else 0))


def mutations(data, items: list, most: int, kinds: list[str]):
    """1 to ``most`` mutations to make to ``items`` (changed in place between them): ``(index, kind)``
    pairs drawn by hypothesis, until ``items`` is empty."""
    for _ in range(data.draw(st.integers(1, most), label="n_mutations")):
        if not items:
            return
        yield data.draw(st.integers(0, len(items) - 1), label="index"), data.draw(st.sampled_from(kinds), label="kind")


def check(text: str) -> None:
    try:
        out = parse_bvh(text, "fuzz.bvh")
    except BVHError as e:
        assert str(e).startswith("fuzz.bvh"), str(e)
        assert "\n" not in str(e)
        # the line exists (form feeds, U+0085, U+2028 ... do not end lines)
        assert e.line is None or 1 <= e.line <= physical_lines(text), (e.line, physical_lines(text))
        return
    assert isinstance(out, Motion)
    assert np.isfinite(out.fps) and out.fps > 0
    assert np.isfinite(out.rotations).all() and np.isfinite(out.root_translation).all()
    assert np.isfinite(out.skeleton.offsets).all()
    with np.errstate(over="ignore", invalid="ignore"):
        out.positions()  # a parsed motion can be used (huge values may overflow to inf here)


def test_valid_file_parses():
    m = parse_bvh(VALID)
    assert m.skeleton.names == ("Hips", "Spine", "Head", "Leg") and m.n_frames == 3


@SETTINGS
@given(st.text(max_size=400))
def test_random_text(text):
    check(text)


@SETTINGS
@given(st.lists(st.tuples(TOKENS, SEPARATORS), max_size=80))
def test_random_token_soup(parts):
    check("".join(t + s for t, s in parts))


@SETTINGS
@given(st.data())
def test_token_mutations(data):
    tokens = list(VALID_TOKENS)
    seps = [" "] * len(tokens)
    # keep the line structure: a token's separator is what followed it in the file
    pos = 0
    for i, tok in enumerate(tokens):
        pos = VALID.index(tok, pos) + len(tok)
        seps[i] = "\n" if VALID[pos:pos + 1] == "\n" else " "
    for i, kind in mutations(data, tokens, 6, ["delete", "duplicate", "insert", "replace", "number"]):
        if kind == "delete":
            del tokens[i], seps[i]
        elif kind == "duplicate":
            tokens.insert(i, tokens[i])
            seps.insert(i, data.draw(SEPARATORS, label="sep"))
        elif kind == "insert":
            tokens.insert(i, data.draw(TOKENS, label="token"))
            seps.insert(i, data.draw(SEPARATORS, label="sep"))
        elif kind == "replace":
            tokens[i] = data.draw(TOKENS, label="token")
        else:
            tokens[i] = data.draw(NUMBERS, label="number")
    check("".join(t + s for t, s in zip(tokens, seps)))


@SETTINGS
@given(st.data())
def test_line_mutations(data):
    lines = list(VALID_LINES)
    for i, kind in mutations(data, lines, 4, ["delete", "duplicate", "swap", "insert", "truncate"]):
        if kind == "delete":
            del lines[i]
        elif kind == "duplicate":
            lines.insert(i, lines[i])
        elif kind == "swap":
            j = data.draw(st.integers(0, len(lines) - 1), label="other")
            lines[i], lines[j] = lines[j], lines[i]
        elif kind == "insert":
            lines.insert(i, data.draw(st.sampled_from(VALID_LINES) | st.text(max_size=30), label="line"))
        else:
            lines[i] = lines[i][: data.draw(st.integers(0, len(lines[i])), label="cut")]
            del lines[i + 1:]
    check("\n".join(lines) + data.draw(st.sampled_from(["", "\n", "\r\n"]), label="end"))


@SETTINGS
@given(st.lists(NUMBERS, min_size=16, max_size=16), st.sampled_from(["3", "1", "0", "4", "-1", "99999999999999999999"]),
       NUMBERS)
def test_random_numbers_in_motion_and_header(values, frames, frame_time):
    text = VALID.replace("Frames: 3", f"Frames: {frames}").replace("Frame Time: 0.0333333", f"Frame Time: {frame_time}")
    lines = text.splitlines()
    lines[-2] = " ".join(values)
    check("\n".join(lines) + "\n")


@SETTINGS
@given(st.lists(NUMBERS, min_size=3, max_size=3), st.integers(0, 40))
def test_random_offsets(values, line):
    lines = list(VALID_LINES)
    offset_lines = [i for i, l in enumerate(lines) if "OFFSET" in l]
    i = offset_lines[line % len(offset_lines)]
    lines[i] = "OFFSET " + " ".join(values)
    check("\n".join(lines))


@SETTINGS
@given(st.binary(max_size=300))
def test_random_bytes_decoded(raw):
    check(raw.decode("latin-1"))
    check(raw.decode("utf-8", errors="replace"))


@SETTINGS
@given(st.integers(-5, 10**18), st.integers(0, 5), st.sampled_from(["\n", "\r\n", " \n"]))
def test_zero_channel_files(frames, blank, newline):
    text = VALID.replace("CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation", "CHANNELS 0")
    text = text.replace("CHANNELS 3 Zrotation Xrotation Yrotation", "CHANNELS 0")
    text = text.replace("CHANNELS 6 Xposition Yposition Zposition Yrotation Xrotation Zrotation", "CHANNELS 0")
    text = text.replace("CHANNELS 1 Xrotation", "CHANNELS 0").replace("Frames: 3", f"Frames: {frames}")
    text = text[: text.index("Frame Time: 0.0333333") + len("Frame Time: 0.0333333")] + newline * (blank + 1)
    check(text.replace("\n", newline) if newline == "\r\n" else text)
