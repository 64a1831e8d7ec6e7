#!/usr/bin/env bash
# Headless Chromium for tests/test_browser.py: Debian's package, installed where it is missing.
# Never fails the caller: without Chromium the browser tests are skipped and say why.
command -v chromium >/dev/null 2>&1 && exit 0
if command -v apt-get >/dev/null 2>&1; then
    (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium) >/dev/null 2>&1 \
        || echo "ci_install_chromium: could not install chromium (browser tests will be skipped)" >&2
else
    echo "ci_install_chromium: no apt-get here (browser tests will be skipped)" >&2
fi
exit 0
