"""Helpers shared by the command-line tests."""

PREFIX = "linear-engine: error: "


def assert_one_error_line(err, *words):
    """``err`` is one ``linear-engine: error:`` line holding every word, no traceback."""
    assert "Traceback" not in err
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(PREFIX), err
    for w in words:
        assert w in lines[0], (w, err)
