"""`trackan.io._limits`: log text made safe, bounded decompression, the reading budget."""

from __future__ import annotations

import bz2
from pathlib import Path

import lz4.frame
import pytest
import zstandard

import trackan as ta
from trackan.io._limits import SMALL, Budget, clean_text, cut_error, inflate


def test_clean_text_escapes_control_characters_and_cuts_with_the_length() -> None:
    assert clean_text("/\x1b[31mred\x1b[0m\n") == "/\\x1b[31mred\\x1b[0m\\x0a"
    assert clean_text("a\u202eb") == "a\\u202eb"  # a right-to-left override
    long = clean_text("x" * 10_000, 50)
    assert long.startswith("x" * 50) and long.endswith("(10000 characters)")
    assert clean_text("日本語 ログ") == "日本語 ログ"


def test_cut_error_keeps_one_line_and_the_full_text() -> None:
    line, full = cut_error(ValueError("first line\n" + "more\n" * 30))
    assert "\n" not in line and line.startswith("ValueError: first line")
    assert full.count("\n") >= 30


@pytest.mark.parametrize("comp", ["zstd", "lz4", "bz2", "none"])
def test_inflate_gives_exactly_the_declared_bytes(comp: str) -> None:
    data = bytes(range(256)) * 400
    packed = {"zstd": zstandard.ZstdCompressor().compress, "lz4": lz4.frame.compress,
              "bz2": bz2.compress, "none": bytes}[comp](data)
    b = Budget()
    assert inflate(Path("x"), "chunk", packed, comp, len(data), b) == data
    assert b.inflated == len(data)
    with pytest.raises(ta.LogReadError, match="inflates beyond its declared"):
        inflate(Path("x"), "chunk", packed, comp, len(data) - 1, b)
    if comp != "none":
        with pytest.raises(ta.LogReadError, match=r"does not decompress|inflates to"):
            inflate(Path("x"), "chunk", packed[: len(packed) // 2] + b"\x00" * 9, comp,
                    len(data), b)


def test_the_budget_refuses_what_it_cannot_hold_and_bomb_ratios() -> None:
    b = Budget(64 << 20)
    with pytest.raises(ta.LogReadError, match=r"declares .* beyond the reading budget"):
        b.check(Path("f.mcap"), "chunk at byte 8", 65 << 20, 1 << 20)
    b = Budget()
    b.check(Path("f"), "small", SMALL, 1)  # small blocks pass whatever their ratio
    with pytest.raises(ta.LogReadError, match=r"ratio 9216:1.*decompression bomb"):
        b.check(Path("f"), "chunk", 900 << 20, 100 << 10)
    with pytest.raises(ta.ConfigError, match="max_memory"):
        Budget(1000)
