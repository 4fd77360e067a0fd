"""What a refused command must show: exit status 2 and one error line."""

from __future__ import annotations


def refused(result, *fragments: str) -> str:
    """Assert ``result`` (a ``run_cli`` result) was refused with exit status 2 in one
    ``lanesim: error:`` line holding every fragment; return that line."""
    assert result.status == 2, (result.out, result.err)
    line = result.error_line()
    for fragment in fragments:
        assert fragment in line, line
    return line
