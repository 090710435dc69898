# Drift: every week, the test suite on the newest versions pyproject.toml's ranges allow (not
# the lock's), so a dependency's release breaks this job before it breaks a user. docs/ci.md
# says what to do when it fails; .ci/latest is the whole job.
name: drift
on:
  schedule:
    - cron: "17 5 * * 1"   # Mondays, 05:17 UTC
  workflow_dispatch:
jobs:
  latest:
    runs-on: ubuntu-latest
    timeout-minutes: 60
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
      - name: X server for the viewer tests, a Chromium for view --web's browser test
        # the runner image ships Google Chrome; Ubuntu's own chromium package is a snap
        run: |
          sudo apt-get update -qq && sudo apt-get install -y -qq xvfb
          command -v chromium || sudo ln -s "$(command -v google-chrome)" /usr/local/bin/chromium
      - name: suite on the newest versions
        run: bash .ci/latest
