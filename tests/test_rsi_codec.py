"""The RSI codec fed raw bytes: golden datagrams, tolerated variants, refusals, fragments, fuzz."""

from __future__ import annotations

import contextlib
import math
import re

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dlod.drivers.kuka_rsi.codec import (
    AXES,
    MAX_ROB_BYTES,
    MAX_SEN_BYTES,
    RobState,
    SenFormat,
    fixed_point,
    parse_rob,
)
from dlod.errors import ProtocolError, SafetyLimitError
from fakes.robot.wire import parse_sen

# protocols.md section 1, byte for byte
CONTROLLER_ROB = (
    b'<Rob Type="KUKA"><RIst X="445.0" Y="0.0" Z="890.0" A="180.0" B="0.0" C="180.0"/>'
    b'<RSol X="445.0" Y="0.0" Z="890.0" A="180.0" B="0.0" C="180.0"/>'
    b'<AIPos A1="0.0" A2="-90.0" A3="90.0" A4="0.0" A5="90.0" A6="0.0"/>'
    b'<ASPos A1="0.0" A2="-90.0" A3="90.0" A4="0.0" A5="90.0" A6="0.0"/>'
    b'<Delay D="0"/><IPOC>4208236</IPOC></Rob>'
)
GOLDEN_SEN = (
    b'<Sen Type="ImFree"><EStr>dlod</EStr><RKorr X="0.0100" Y="0.0000" Z="-0.0150" A="0.0000"'
    b' B="0.0000" C="0.0000"/><IPOC>4208236</IPOC></Sen>'
)
# shared/reference/kuka_rsi.md 1.1: the ROS 1 simulator's output
SIMULATOR_ROB = (
    b'<Rob TYPE="KUKA"><RIst X="0.0" Y="0.0" Z="0.0" A="0.0" B="0.0" C="0.0" />'
    b'<RSol X="0.0" Y="0.0" Z="0.0" A="0.0" B="0.0" C="0.0" />'
    b'<AIPos A1="0.0" A2="-90.0" A3="90.0" A4="0.0" A5="90.0" A6="0.0" />'
    b'<ASPos A1="0.0" A2="-90.0" A3="90.0" A4="0.0" A5="90.0" A6="0.0" />'
    b'<Delay D="0" /><IPOC>0</IPOC></Rob>'
)
# the KUKA example config's extra signals, pretty-printed (KukaMatlabConnector README)
EXAMPLE_ROB = b"""<?xml version="1.0"?>
<Rob Type="KUKA">
  <RIst X="1" Y="2" Z="3" A="4" B="5" C="6"/>
  <RSol X="7" Y="8" Z="9" A="10" B="11" C="12"/>
  <AIPos A1="13" A2="14" A3="15" A4="16" A5="17" A6="18"/>
  <ASPos A1="19" A2="19" A3="20" A4="21" A5="22" A6="23"/>
  <MACur A1="24" A2="25" A3="26" A4="27" A5="28" A6="29"/>
  <Delay D="30"/>
  <Tech C11="31" C12="32" C110="39.000"/>
  <DIL>40</DIL>
  <Digout o1="41" o2="42" o3="43"/>
  <ST_Source>44.0000</ST_Source>
  <IPOC>0000000000</IPOC>
</Rob>
"""
HOME_AXES = (0.0, -90.0, 90.0, 0.0, 90.0, 0.0)
START_POSE = (445.0, 0.0, 890.0, 180.0, 0.0, 180.0)


def test_golden_controller_datagram():
    assert parse_rob(CONTROLLER_ROB) == RobState(
        ipoc="4208236",
        rist_mm_deg=START_POSE,
        rsol_mm_deg=START_POSE,
        aipos_deg=HOME_AXES,
        aspos_deg=HOME_AXES,
        delay=0,
    )


def test_golden_reply_with_four_decimals_and_no_stop():
    sen = SenFormat(stop_tag=None, decimals=4)
    assert sen.build("4208236", (0.01, 0.0, -0.015, 0.0, 0.0, 0.0)) == GOLDEN_SEN


def test_simulator_formatting_type_upper_case_and_space_before_slash():
    state = parse_rob(SIMULATOR_ROB)
    assert state.ipoc == "0"
    assert state.aipos_deg == HOME_AXES
    assert state.rist_mm_deg == (0.0,) * 6


def test_example_config_extra_signals_whitespace_and_declaration():
    state = parse_rob(EXAMPLE_ROB)
    assert state.ipoc == "0000000000"  # verbatim: leading zeros kept
    assert state.delay == 30
    assert state.rist_mm_deg == (1.0, 2.0, 3.0, 4.0, 5.0, 6.0)
    assert state.aspos_deg == (19.0, 19.0, 20.0, 21.0, 22.0, 23.0)


def test_rsi2_first_frame_holds_only_the_ipoc():
    state = parse_rob(b'<Rob Type="KUKA"><IPOC>0000000001</IPOC></Rob>')
    assert state == RobState(ipoc="0000000001")
    assert not state.has_positions
    assert state.ipoc_number == 1


@pytest.mark.parametrize(
    "datagram",
    [
        # any order, IPOC first
        b'<Rob Type="KUKA"><IPOC>7</IPOC><Delay D="2"/>'
        b'<AIPos A1="1" A2="2" A3="3" A4="4" A5="5" A6="6"/></Rob>',
        # whitespace everywhere it may be, single quotes, attributes in any order
        b"  <Rob  TYPE = 'KUKA' >\n\t<AIPos A6='6' A5='5' A4='4' A3='3' A2='2' A1='1' />\r\n"
        b'<Delay D = "2"/> <IPOC> 7 </IPOC>\n</Rob>\n',
        # unknown elements, nested and with text, skipped
        b'<Rob Type="KUKA"><EIPos E1="0"/><Tech><C1 x="1"><y/></C1></Tech>'
        b'<AIPos A1="1e0" A2="2.0" A3="+3" A4="4." A5=".5e1" A6="6"/><Delay D="2"/>'
        b"<Note>a &amp; b &#65;</Note><IPOC>7</IPOC></Rob>",
        # the ROS 2 simulator: no RSol, no ASPos, EIPos extra
        b'<Rob TYPE="KUKA"><AIPos A1="1" A2="2" A3="3" A4="4" A5="5" A6="6"/>'
        b'<EIPos E1="0.0" E2="0.0"/><Delay D="2"/><IPOC>7</IPOC></Rob>',
    ],
)
def test_tolerated_variants(datagram):
    state = parse_rob(datagram)
    assert state.ipoc == "7"
    assert state.delay == 2
    assert state.aipos_deg == (1.0, 2.0, 3.0, 4.0, 5.0, 6.0)


ENTITY_BOMB = (
    b'<?xml version="1.0"?><!DOCTYPE lolz [<!ENTITY lol "lol">'
    b'<!ENTITY lol2 "&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;">]>'
    b'<Rob Type="KUKA"><RIst X="&lol2;" Y="0" Z="0" A="0" B="0" C="0"/><IPOC>1</IPOC></Rob>'
)
EXTERNAL_ENTITY = (
    b'<!DOCTYPE r [<!ENTITY x SYSTEM "file:///etc/passwd">]><Rob><IPOC>&x;</IPOC></Rob>'
)


@pytest.mark.parametrize(
    ("datagram", "reason"),
    [
        (b"", "no tag"),
        (b"garbage", "text outside"),
        (b"\xff\xfe<Rob/>", "UTF-8"),
        (ENTITY_BOMB, "no tag"),
        (EXTERNAL_ENTITY, "no tag"),
        (b'<Rob Type="KUKA"><IPOC>&x;</IPOC></Rob>', "undefined entity"),
        (b"<Rob><!-- hi --><IPOC>1</IPOC></Rob>", "no tag"),
        (b"<Rob><IPOC><![CDATA[1]]></IPOC></Rob>", "no tag"),
        (b"<Sen><IPOC>1</IPOC></Sen>", "not <Rob>"),
        (b'<Rob Type="KUKA"></Rob>', "no <IPOC>"),
        (b"<Rob><IPOC></IPOC></Rob>", "IPOC is missing"),
        (b"<Rob><IPOC>-1</IPOC></Rob>", "unsigned"),
        (b"<Rob><IPOC>12a</IPOC></Rob>", "unsigned"),
        (b"<Rob><IPOC>1</IPOC><IPOC>2</IPOC></Rob>", "twice"),
        (b"<Rob><IPOC>1</IPOC>", "no tag"),
        (b"<Rob><IPOC>1</IPOC></Rob><Rob/>", "after </Rob>"),
        (b"<Rob><IPOC>1</IPOC></Rob>trailing", "text outside"),
        (b"<Rob><IPOC>1</IPOC></Bob>", "closes <Rob>"),
        (b"<Rob><A><B></A></B><IPOC>1</IPOC></Rob>", "closes <B>"),
        (b'<Rob><RIst X="1" Y="2" Z="3" A="4" B="5"/><IPOC>1</IPOC></Rob>', "RIst C is missing"),
        (b'<Rob><RIst X="nan" Y="0" Z="0" A="0" B="0" C="0"/><IPOC>1</IPOC></Rob>', "not a number"),
        (b'<Rob><RIst X="inf" Y="0" Z="0" A="0" B="0" C="0"/><IPOC>1</IPOC></Rob>', "not a number"),
        (b'<Rob><RIst X="1e999" Y="0" Z="0" A="0" B="0" C="0"/><IPOC>1</IPOC></Rob>', "range"),
        (b'<Rob><RIst X="1_0" Y="0" Z="0" A="0" B="0" C="0"/><IPOC>1</IPOC></Rob>', "number"),
        (b'<Rob><RIst X="0x1" Y="0" Z="0" A="0" B="0" C="0"/><IPOC>1</IPOC></Rob>', "number"),
        (b'<Rob><Delay D="-3"/><IPOC>1</IPOC></Rob>', "unsigned"),
        (b'<Rob><Delay D="1" D="2"/><IPOC>1</IPOC></Rob>', "twice"),
        (b'<Rob><Delay/><Delay D="1"/><IPOC>1</IPOC></Rob>', "Delay D is missing"),
        (b'<Rob><Delay D="1"/><Delay D="1"/><IPOC>1</IPOC></Rob>', "twice"),
        (b'<Rob><X a="&amp;"/><IPOC>1</IPOC></Rob>', "malformed attributes"),
        (b"<Rob><X a=1/><IPOC>1</IPOC></Rob>", "malformed attributes"),
        (b"<Rob>" + b"<a>" * 9 + b"</a>" * 9 + b"<IPOC>1</IPOC></Rob>", "deeper"),
        (b"<Rob><IPOC>1</IPOC></Rob>" + b" " * MAX_ROB_BYTES, "more than"),
    ],
)
def test_refused_with_a_protocol_error(datagram, reason):
    with pytest.raises(ProtocolError, match=re.escape(reason)) as caught:
        parse_rob(datagram)
    assert caught.value.device == "robot"
    assert caught.value.data == datagram[:80]


@pytest.mark.parametrize("datagram", [CONTROLLER_ROB, SIMULATOR_ROB, EXAMPLE_ROB])
def test_every_fragment_is_refused(datagram):
    for end in range(len(datagram.rstrip())):
        with pytest.raises(ProtocolError):
            parse_rob(datagram[:end])


@settings(max_examples=400, deadline=None)
@given(st.binary(max_size=600))
def test_fuzz_arbitrary_bytes_only_protocol_errors(data):
    with contextlib.suppress(ProtocolError):
        parse_rob(data)


_SPLICE = st.sampled_from(
    [b"<", b">", b"/", b'"', b"'", b"&", b"=", b" ", b"<IPOC>", b"</Rob>", b"<!DOCTYPE", b"\x00"]
)


@settings(max_examples=600, deadline=None)
@given(
    st.sampled_from([CONTROLLER_ROB, SIMULATOR_ROB, EXAMPLE_ROB]),
    st.lists(st.tuples(st.integers(0, 1000), st.integers(0, 8), _SPLICE), max_size=4),
)
def test_fuzz_mutated_datagrams_parse_or_raise_protocol_error(datagram, edits):
    data = bytearray(datagram)
    for at, cut, splice in edits:
        at %= len(data) + 1
        data[at : at + cut] = splice
    try:
        state = parse_rob(bytes(data))
    except ProtocolError:
        return
    assert state.ipoc.isdigit()
    for values in (state.rist_mm_deg, state.rsol_mm_deg, state.aipos_deg, state.aspos_deg):
        assert values is None or all(math.isfinite(v) for v in values)


_FINITE = st.floats(-1e9, 1e9, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(st.lists(_FINITE, min_size=6, max_size=6), st.sampled_from(['"{}"', "'{}'", '" {} "']))
def test_the_usual_shape_and_any_other_read_the_same(values, quote):
    usual = " ".join(f'A{i + 1}="{v!r}"' for i, v in enumerate(values))
    other = " ".join(
        f"A{i + 1}={quote.format(repr(v))}" for i, v in reversed(list(enumerate(values)))
    )
    for attrs in (usual, other):
        state = parse_rob(f"<Rob><AIPos {attrs}/><IPOC>1</IPOC></Rob>".encode())
        assert state.aipos_deg == tuple(values)


def test_reply_with_axis_tags_stop_external_and_text():
    sen = SenFormat(
        sen_type="KROSHU",
        correction_tag="AK",
        correction_names=AXES,
        external_tag="EK",
        text='a<b & "c">',
    )
    reply = sen.build("543265442", (194.80565, -1, 0, 0, 0, 1e-9), external=(1000,) * 6, stop=True)
    assert reply == (
        b'<Sen Type="KROSHU"><EStr>a&lt;b &amp; &quot;c&quot;&gt;</EStr>'
        b'<AK A1="194.805650" A2="-1.000000" A3="0.000000" A4="0.000000" A5="0.000000"'
        b' A6="0.000000"/><EK E1="1000.000000" E2="1000.000000" E3="1000.000000"'
        b' E4="1000.000000" E5="1000.000000" E6="1000.000000"/><Stop>1</Stop>'
        b"<IPOC>543265442</IPOC></Sen>"
    )


def test_the_fake_controller_reads_our_reply():
    reply = SenFormat().build("0000000042", (0.5, -0.25, 0.0, 0.0, 0.0, 0.0))
    answer = parse_sen(reply, "RKorr", "Stop", "EStr", max_bytes=1024)
    assert answer.ipoc_text == "0000000042"
    assert answer.sen_type == "ImFree"
    assert answer.correction == {"X": 0.5, "Y": -0.25, "Z": 0.0, "A": 0.0, "B": 0.0, "C": 0.0}
    assert not answer.stop
    assert answer.text == "dlod"


@settings(max_examples=300, deadline=None)
@given(st.lists(st.floats(-1e9, 1e9), min_size=6, max_size=6), st.integers(1, 6))
def test_numbers_are_fixed_point_and_replies_fit(values, decimals):
    sen = SenFormat(external_tag="EK", text="x" * 80, decimals=decimals)
    reply = sen.build("9" * 20, values, external=values, stop=True)
    assert len(reply) <= MAX_SEN_BYTES
    numbers = re.findall(rb'="([^"]*)"', reply)[1:]
    assert all(re.fullmatch(rb"-?[0-9]+\.[0-9]{%d}" % decimals, n) for n in numbers)
    assert all(n != b"-0." + b"0" * decimals for n in numbers)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, 1.1e9])
def test_non_finite_values_are_never_written(bad):
    with pytest.raises(SafetyLimitError, match=r"RKorr\.Y"):
        SenFormat().build("1", (0.0, bad, 0.0, 0.0, 0.0, 0.0))
    with pytest.raises(SafetyLimitError):
        fixed_point(bad, 6)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"sen_type": "Im Free"}, "Sen Type"),
        ({"correction_tag": "RKorr.X"}, "XML name"),
        ({"stop_tag": "<Stop>"}, "XML name"),
        ({"text": "caf\u00e9"}, "printable ASCII"),
        ({"text": "x" * 81}, "longer"),
        ({"decimals": 7}, "decimals"),
    ],
)
def test_reply_format_refuses_what_the_controller_could_not_read(kwargs, message):
    with pytest.raises(ValueError, match=message):
        SenFormat(**kwargs)


def test_reply_refuses_a_bad_ipoc_or_vector():
    with pytest.raises(ValueError, match="IPOC"):
        SenFormat().build(" 1", (0.0,) * 6)
    with pytest.raises(ValueError, match="6 values"):
        SenFormat().build("1", (0.0,) * 5)
