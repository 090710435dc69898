# CI smoke test: the paper's scenario for 3 s, judged by the paper's own claims.
# docs/ci.md explains each line; tests/test_ci.py runs the smoke step's command.
name: smoke
on: [push, pull_request]
jobs:
  smoke:
    runs-on: ubuntu-latest
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
      - name: install
        run: python -m venv .venv && .venv/bin/pip install -q -e . -c fptfc_mj/lock.txt
      - name: smoke
        run: >-
          .venv/bin/fptfc-mj run scenarios/paper.yaml --horizon 3 --out renders/smoke
          --no-video --no-figures --no-report --quiet
          --expect 'complete == true'
          --expect 'overall.convergence_time_estimated <= 2'
          --expect 'overall.envelope_violations_estimated == 0'
          --junit renders/smoke-junit.xml
      - name: report
        if: always()
        uses: actions/upload-artifact@v4
        with:
          name: smoke
          path: |
            renders/smoke/
            renders/smoke-junit.xml
