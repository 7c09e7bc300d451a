"""Settings files, property-based (hypothesis): any TOML a user writes is either taken or refused with a
ConfigError naming what is wrong, never another exception; what a run writes to config.toml reads back as the
same settings; the bytes of a file (encodings, a byte-order mark) are refused or read, never crash."""

from __future__ import annotations

import dataclasses

import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from wmr_sim.settings import SECTIONS, ConfigError, build, dump_toml, load_toml  # noqa: E402

FIELDS = {s: [f.name for f in dataclasses.fields(cls)] for s, cls in SECTIONS.items()}
VALUES = st.one_of(
    st.booleans(),
    st.integers(-(10**6), 10**6),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=8),
    st.lists(st.floats(-10, 10), max_size=6),
    st.lists(st.text(max_size=4), max_size=3),
)
TABLES = st.dictionaries(
    st.sampled_from(sorted(SECTIONS) + ["vcn", "controllers"]),
    st.dictionaries(
        st.one_of(st.sampled_from(sorted({k for ks in FIELDS.values() for k in ks})), st.text(max_size=6)),
        VALUES,
        max_size=4,
    ),
    max_size=3,
)
FAST = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@FAST
@given(TABLES)
def test_any_tables_are_taken_or_refused_with_a_config_error(tables):
    try:
        s = build(tables)
    except ConfigError as exc:
        assert str(exc)  # a message, naming the table or field
        return
    assert build(_reread(dump_toml(s.to_dict()))) == s  # what config.toml holds reads back as the same
    _immutable_and_copied(s)


def _immutable_and_copied(s) -> None:
    """Every field of every section of `s` is hashable (numbers, strings, tuples of them: `Settings.to_dict` reads
    them without a deep copy on that ground), and its table is a copy: emptying each list of it changes nothing."""
    for name in SECTIONS:
        section = getattr(s, name)
        for f in dataclasses.fields(section):
            hash(getattr(section, f.name))
    before, d = s.to_dict(), s.to_dict()
    for table in d.values():
        for v in table.values():
            if isinstance(v, list | dict):
                v.clear()
    assert s.to_dict() == before


def _reread(text: str) -> dict:
    import tomllib

    return tomllib.loads(text)


@FAST
@given(st.binary(max_size=200))
def test_any_bytes_of_a_settings_file_are_read_or_refused(tmp_path_factory, data):
    p = tmp_path_factory.mktemp("f") / "s.toml"
    p.write_bytes(data)
    try:
        build(load_toml(p))
    except ConfigError:
        pass


def test_a_settings_file_with_a_byte_order_mark_is_read(tmp_path):
    p = tmp_path / "s.toml"
    p.write_bytes(b"\xef\xbb\xbf[train]\ncycles = 7\n")
    assert build(load_toml(p)).train.cycles == 7
