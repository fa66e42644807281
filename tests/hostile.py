"""What a hostile page or a broken client sends a local web server: random JSON values for
property tests, and requests naming a Host of the sender's choosing (DNS rebinding)."""

from __future__ import annotations

import http.client

from hypothesis import strategies as st


def json_values(max_leaves: int = 12) -> st.SearchStrategy:
    """Any JSON-ish value, the ones strict JSON refuses included: NaN, infinities (json.dumps
    writes them), integers beyond 64 bits, booleans where numbers belong."""
    return st.recursive(
        st.none()
        | st.booleans()
        | st.integers(min_value=-(2**70), max_value=2**70)
        | st.floats(allow_nan=True, allow_infinity=True)
        | st.text(max_size=20),
        lambda children: (
            st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=8), children, max_size=4)
        ),
        max_leaves=max_leaves,
    )


def get_with_host(port: int, path: str, host: str, headers: dict | None = None) -> int:
    """The status of GET `path` on 127.0.0.1:`port` with the given Host header."""
    connection = http.client.HTTPConnection("127.0.0.1", port, timeout=60)
    try:
        connection.putrequest("GET", path, skip_host=True)
        connection.putheader("Host", host)
        for name, value in (headers or {}).items():
            connection.putheader(name, value)
        connection.endheaders()
        return connection.getresponse().status
    finally:
        connection.close()
