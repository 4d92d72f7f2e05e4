#!/usr/bin/env bash
# The web-console test drives Debian's headless Chromium (no browser download works here).
# Install it from Debian's packages when it is missing and we are root; otherwise say so.
set -u
if [ -x /usr/bin/chromium ]; then exit 0; fi
if [ "$(id -u)" = "0" ] && command -v apt-get >/dev/null; then
  echo "installing Debian's chromium for the web-console test ..."
  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium) >/dev/null 2>&1 \
    || echo "warning: could not install chromium; the browser test skips (fails with CI=true)" >&2
else
  echo "warning: /usr/bin/chromium missing; install Debian's chromium to run the browser test (it fails with CI=true)" >&2
fi
exit 0
