from vrdemo.progress import rate_text


def test_rates_read_per_second_or_seconds_per_unit():
    assert rate_text(1793.4, "steps") == "1,793 steps/s"
    assert rate_text(0.35, "tests") == "2.9 s/test"  # not "0 tests/s"
