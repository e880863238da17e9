"""Without Chromium the browser tests skip on a developer's machine and fail in CI (CI=true)."""

from __future__ import annotations

import pytest

from tests.browser.conftest import _unavailable


def test_a_missing_browser_fails_under_ci(monkeypatch):
    monkeypatch.setenv("CI", "true")
    with pytest.raises(pytest.fail.Exception, match="browser tests must run in CI: no chromium"):
        _unavailable("no chromium")


def test_a_missing_browser_skips_with_the_reason_elsewhere(monkeypatch):
    monkeypatch.delenv("CI", raising=False)
    with pytest.raises(pytest.skip.Exception, match="no chromium"):
        _unavailable("no chromium")
