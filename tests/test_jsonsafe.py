"""The one strict JSON decoder: finite numbers, bounded nesting, errors with their place."""

import pytest

from vrdemo import jsonsafe


@pytest.mark.parametrize(
    "text, reason",
    [
        (b'{"spread": [-1e999, 1e999]}', "infinity"),
        (b"[NaN]", "NaN is not a number"),
        (b"[Infinity]", "Infinity is not a number"),
        (b"[1, -Infinity]", "Infinity is not a number"),
        (b"[" * 50_000, "nested more than 64 levels deep"),
        (b"[" * 65 + b"]" * 65, "nested more than 64 levels deep"),
        (b'{"a": 1,}', ""),
        (b"\xff\xfe", ""),
    ],
)
def test_refuses_what_is_not_strict_json(text, reason):
    with pytest.raises(jsonsafe.JSONInputError, match=reason):
        jsonsafe.loads(text)


def test_reads_deep_enough_documents_and_brackets_inside_strings():
    assert jsonsafe.loads(b"[" * 64 + b"]" * 64) is not None
    assert jsonsafe.loads(b'{"s": "' + b"[" * 500 + b'"}') == {"s": "[" * 500}
    assert jsonsafe.loads('{"x": "\\\\", "y": [[1]]}') == {"x": "\\", "y": [[1]]}


def test_the_depth_error_names_its_line():
    document = b'{\n"a": [\n' + b"[" * 70 + b"]" * 70 + b"]}"
    with pytest.raises(jsonsafe.JSONInputError) as error:
        jsonsafe.loads(document)
    assert error.value.line == 3


def test_nesting_depth_ignores_escaped_quotes():
    assert jsonsafe.nesting_depth(b'{"x": "\\"[[[", "y": [[]]}') == 3
    assert jsonsafe.nesting_depth(b"") == 0


@pytest.mark.parametrize(
    "value, is_number", [(1, True), (2.5, True), (True, False), (float("inf"), False), ("1", False)]
)
def test_a_boolean_is_not_a_number(value, is_number):
    assert jsonsafe.number(value) is is_number
    assert jsonsafe.integer(value) is (is_number and isinstance(value, int))
